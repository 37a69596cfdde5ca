"""recorder_health without ROS: sequence-number loss counting (one writer, interleaved
writers, a restarted writer), the levels and reasons, the sidecar record."""

from __future__ import annotations

import json
import random

from heli_bringup import recorder_health as H


def test_consecutive_sequence_numbers_lose_nothing():
    t = H.SeqTracker()
    assert sum(t.see(s) for s in range(1, 1001)) == 0 and t.lost == 0 and t.samples == 1000


def test_gaps_count_the_missing_samples():
    t = H.SeqTracker()
    seqs = [s for s in range(1, 1001) if not 300 <= s < 716]  # 416 consecutive samples missing (issue 11)
    assert sum(t.see(s) for s in seqs) == 416 == t.lost


def test_a_gap_taken_after_its_writer_left_is_a_loss():
    """A stalled recorder takes the writer's resent last samples after the writer has exited
    (0 matched): the gap before them is still a loss; with several writers it proves nothing."""
    t = H.SeqTracker()
    for s in range(1, 635):
        t.see(s)
    gap = t.see(1991)
    assert gap == 1356 and H.gap_is_loss(0) and H.gap_is_loss(1)
    assert not H.gap_is_loss(2)


def test_a_late_joined_writer_is_not_a_loss():
    t = H.SeqTracker()
    assert t.see(57) == 0 and t.see(58) == 0  # the first sample the recorder got was the writer's 57th


def test_a_restarted_writer_starts_a_new_stream():
    t = H.SeqTracker()
    for s in range(1, 501):
        t.see(s)
    for s in range(1, 801):  # the plant restarted: its new writer counts from 1 again, past the old one
        t.see(s)
    assert t.lost == 0


def test_interleaved_writers_count_each_ones_losses():
    rng = random.Random(3)
    a = [s for s in range(1, 2001) if s not in {100, 101, 1500}]  # 3 lost
    b = [s for s in range(1, 1201) if not 600 <= s < 610]  # 10 lost
    merged, ia, ib = [], 0, 0
    while ia < len(a) or ib < len(b):
        if ib >= len(b) or (ia < len(a) and rng.random() < 0.6):
            merged.append(a[ia])
            ia += 1
        else:
            merged.append(b[ib])
            ib += 1
    t = H.SeqTracker()
    for s in merged:
        t.see(s)
    assert t.lost == 13


def test_unnumbered_samples_are_ignored():
    t = H.SeqTracker()
    assert t.see(None) == 0 and t.see(0) == 0 and t.see(2**64 - 1) == 0 and t.samples == 0


def test_levels_and_reasons():
    h = H.Health(single_writer={"/heli/imu/data_raw"})
    imu = h.topic("/heli/imu/data_raw", "sensor_msgs/msg/Imu")
    assert h.level() == H.OK and h.problems() == []
    imu.foreign["std_msgs/msg/String"] = 1
    assert h.level() == H.WARN and "std_msgs/msg/String x1" in h.problems()[0][1]
    imu.dds_lost = 3
    imu.seq_lost = 5
    assert imu.lost == 5 and h.lost_total == 5
    assert h.level() == H.ERROR and h.problems()[0] == (H.ERROR, "5 samples lost before the bag: /heli/imu/data_raw 5")
    imu.max_writers = 2
    assert any("another graph" in r for _, r in h.problems())
    h.topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray").max_writers = 4  # many writers by design
    assert h.multi_source() == {"/heli/imu/data_raw": 2}
    h.write_error = "disk full (ENOSPC: No space left on device) writing x.mcap"
    assert h.problems()[0][1].startswith("bag write failed, recording stopped: disk full")
    rec = h.as_dict()
    assert rec["level"] == "ERROR" and rec["lost_total"] == 5 and rec["topics"]["/heli/imu/data_raw"]["max_writers"] == 2
    json.dumps(rec)


def test_sidecar_is_rewritten_in_place_and_read_back(tmp_path):
    side = H.Sidecar(tmp_path, size=4096)
    assert (tmp_path / H.SIDECAR).stat().st_size == 4096
    side.write({"level": "OK", "problems": ["x" * 2000]})
    side.write({"level": "ERROR", "lost_total": 7})  # shorter, over the longer one's bytes
    assert H.read(tmp_path) == {"level": "ERROR", "lost_total": 7}
    big = {"problems": ["y" * 6000]}
    side.write(big)  # grows the file when the record needs it
    assert H.read(tmp_path) == big
    side.close()


def test_read_falls_back_to_metadata_custom_data(tmp_path):
    import yaml

    meta = {"rosbag2_bagfile_information": {"custom_data": {H.CUSTOM_DATA_KEY: json.dumps({"level": "WARN"})}}}
    (tmp_path / "metadata.yaml").write_text(yaml.safe_dump(meta))
    assert H.read(tmp_path) == {"level": "WARN"}
    assert H.read(tmp_path / "nothing") is None


def test_a_reception_gap_is_named_with_its_length_warn_if_nothing_lost_else_in_the_error() -> None:
    h = H.Health(single_writer={"/heli/imu/data_raw"})
    t = h.topic("/heli/imu/data_raw", "sensor_msgs/msg/Imu")
    for k in range(10):
        t.on_receive(1_000_000_000 + k * 20_000_000)
    assert h.problems() == []  # 20 ms apart: no gap to report
    t.on_receive(1_180_000_000 + 1_250_000_000)  # 1.25 s after the last one, nothing lost (resent)
    (level, text), = h.problems()
    assert level == H.WARN and "reception gap of 1.25 s on /heli/imu/data_raw" in text and "nothing lost" in text
    t.seq_lost = 60
    t.on_receive(1_180_000_000 + 1_250_000_000 + 2_500_000_000, lost=60)  # 2.5 s later, 60 missing
    (level, text), = h.problems()
    assert level == H.ERROR and "60 samples lost" in text and "reception gap of 2.50 s" in text and "60 samples lost in it" in text
    assert h.as_dict()["longest_gap"]["s"] == 2.5 and h.as_dict()["longest_gap"]["count"] == 2  # two gaps >= 0.5 s
    assert "2 gaps of that topic" in text


def test_a_slow_topic_of_several_writers_has_no_gap_to_report() -> None:
    h = H.Health(single_writer={"/heli/imu/data_raw"})
    t = h.topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
    t.on_receive(1_000_000_000)
    t.on_receive(5_000_000_000)
    assert h.problems() == [] and h.longest_gap() is None
