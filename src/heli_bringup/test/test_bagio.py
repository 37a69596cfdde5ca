"""bagio without ROS: a bag cut like after a SIGKILL (torn tail, no summary/footer, no
metadata.yaml) is repaired in place and then read by the standard mcap reader and by
rosbags with every flushed message; a bag that hits a file size limit (RLIMIT_FSIZE ->
EFBIG, as a full disk gives ENOSPC) fails with one clear reason and keeps what was flushed."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from heli_bringup import bagio

TS = bagio.typestore()
Ty = TS.types
V3S = "geometry_msgs/msg/Vector3Stamped"


def _msg(k: int) -> bytes:
    h = Ty["std_msgs/msg/Header"](stamp=Ty["builtin_interfaces/msg/Time"](sec=k // 50, nanosec=(k % 50) * 20_000_000), frame_id="")
    return bagio.serialize(Ty[V3S](header=h, vector=Ty["geometry_msgs/msg/Vector3"](x=float(k), y=0.0, z=0.0)), V3S)


def write_flushed(path, n: int = 1000, flush_every: int = 100):
    """A bag with topic /heli/a from the start and /heli/b added mid-way, flushed every
    ``flush_every`` messages of /heli/a; returns the writer (not closed)."""
    bw = bagio.BagWriter(path, sync=False, reserve_bytes=0)
    bw.add_topic("/heli/a", V3S, [bagio.QosSpec()])
    for k in range(n):
        bw.write("/heli/a", 10**9 + k * 1000, _msg(k), 10**9 + k * 1000 - 7)
        if k == n // 2:
            bw.add_topic("/heli/b", V3S, [bagio.QosSpec(reliability=2)])
        if k > n // 2:
            bw.write("/heli/b", 10**9 + k * 1000 + 1, _msg(k))
        if k % flush_every == flush_every - 1:
            bw.flush()
    return bw


def _read_standard(mcap_file) -> dict[str, list[int]]:
    """Every message through mcap's make_reader + the ROS 2 decoder: topic -> vector.x values."""
    out: dict[str, list[int]] = {}
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append(round(decoded.vector.x))
    return out


@pytest.mark.parametrize("tail", [b"", b"\x06\x40\x00\x00\x00\x00\x00\x00\x00torn chunk", b"\x07\x05"])
def test_repair_after_kill_keeps_every_flushed_message(tmp_path, tail):
    bw = write_flushed(tmp_path / "src", n=1050)  # 50 messages after the last flush: not on disk
    flushed = dict(bw.flushed_counts)
    assert flushed == {"/heli/a": 1000, "/heli/b": 999 - 1050 // 2}
    bag = tmp_path / "killed"
    bag.mkdir()
    data = bw.mcap_path.read_bytes()[: bw.flushed_offset] + tail
    (bag / "killed.mcap").write_bytes(data)
    with open(bag / "killed.mcap", "rb") as f, pytest.raises(Exception):  # noqa: B017 - what a killed bag gives today
        list(make_reader(f).iter_messages())

    [res] = bagio.repair(bag)
    assert res.status == "repaired" and res.messages == flushed and res.dropped_bytes == len(tail)
    assert res.metadata_written and bagio.has_metadata(bag)
    got = _read_standard(bag / "killed.mcap")
    assert {t: len(v) for t, v in got.items()} == flushed
    assert got["/heli/a"] == list(range(1000))  # complete, in order
    with open(bag / "killed.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == sum(flushed.values())
    assert len(summary.chunk_indexes) == 10
    # rosbags reads it through the regenerated metadata.yaml (counts, QoS, type hash)
    with Reader(bag) as r:
        assert {c.topic: c.msgcount for c in r.connections} == flushed
        assert sum(1 for _ in r.messages()) == sum(flushed.values())
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    tm = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert tm["/heli/b"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert tm["/heli/a"]["topic_metadata"]["type_description_hash"] == bagio.type_hash(V3S)
    # publish times survive (the latency figures need them)
    pubs = [p for t, _ty, _log, p, _d in bagio.iter_raw(bag) if t == "/heli/a"]
    assert pubs[:3] == [10**9 - 7, 10**9 + 1000 - 7, 10**9 + 2000 - 7]
    # a repaired bag is complete: a second repair leaves it alone
    before = (bag / "killed.mcap").read_bytes()
    [again] = bagio.repair(bag)
    assert again.status == "complete" and (bag / "killed.mcap").read_bytes() == before


def test_write_is_write_many_of_one_record(tmp_path):
    """BagWriter.write = write_many of one record: a publish time of None or 0 (no DDS source timestamp) is
    stored as the log time by both, a given one as it is; sequence numbers, counts and the time span agree."""
    bags = []
    for name, one in (("single", True), ("many", False)):
        bw = bagio.BagWriter(tmp_path / name, sync=False, reserve_bytes=0)
        bw.add_topic("/heli/a", V3S, [bagio.QosSpec()])
        recs = [(2 * 10**9, 0), (10**9, None), (3 * 10**9, 3 * 10**9 - 5)]
        if one:
            for k, (log, pub) in enumerate(recs):
                bw.write("/heli/a", log, memoryview(_msg(k)), pub)
        else:
            bw.write_many((log, pub or 0, "/heli/a", memoryview(_msg(k))) for k, (log, pub) in enumerate(recs))
        assert bw.counts == {"/heli/a": 3} and (bw.start_ns, bw.end_ns) == (10**9, 3 * 10**9)
        bw.close()
        bags.append([(log, pub, d) for _t, _ty, log, pub, d in bagio.iter_raw(tmp_path / name)])
    assert bags[0] == bags[1]
    assert [(log, pub) for log, pub, _ in bags[0]] == [(2 * 10**9, 2 * 10**9), (10**9, 10**9), (3 * 10**9, 3 * 10**9 - 5)]
    assert [d for *_, d in bags[0]] == [_msg(k) for k in range(3)]


def test_repair_of_a_bag_with_no_complete_chunk(tmp_path):
    bw = bagio.BagWriter(tmp_path / "src", sync=False, reserve_bytes=0)
    bw.add_topic("/heli/a", V3S, [bagio.QosSpec()])
    bw.write("/heli/a", 10**9, _msg(0))  # never flushed
    bag = tmp_path / "empty"
    bag.mkdir()
    (bag / "empty.mcap").write_bytes(bw.mcap_path.read_bytes()[: bw.flushed_offset])
    [res] = bagio.repair(bag)
    assert res.status == "repaired" and res.total == 0
    assert _read_standard(bag / "empty.mcap") == {}


def test_repair_leaves_a_closed_bag_untouched(tmp_path):
    bw = write_flushed(tmp_path / "closed", n=300)
    bw.close()
    before = bw.mcap_path.read_bytes()
    [res] = bagio.repair(tmp_path / "closed")
    assert res.status == "complete" and res.total == 300 + 149
    assert bw.mcap_path.read_bytes() == before
    assert bagio.finish_after_recorder(tmp_path / "closed") == ""


def test_space_reserve_is_held_while_recording_and_freed_for_the_summary(tmp_path):
    bw = bagio.BagWriter(tmp_path / "bag", sync=False, reserve_bytes=65536)
    assert bw.reserved and (tmp_path / "bag" / bagio.RESERVE).stat().st_size == 65536
    bw.add_topic("/heli/a", V3S, [bagio.QosSpec()])
    bw.write("/heli/a", 10**9, _msg(0))
    bw.close()
    assert not (tmp_path / "bag" / bagio.RESERVE).exists()
    # a killed recorder leaves it: the repair frees it before writing the summary
    bw = bagio.BagWriter(tmp_path / "killed", sync=False, reserve_bytes=65536)
    bw.add_topic("/heli/a", V3S, [bagio.QosSpec()])
    bw.write("/heli/a", 10**9, _msg(0))
    bw.flush()
    [res] = bagio.repair(tmp_path / "killed")
    assert res.total == 1 and not (tmp_path / "killed" / bagio.RESERVE).exists()


def test_a_summary_torn_by_a_full_disk_is_repaired(tmp_path):
    bw = write_flushed(tmp_path / "src", n=300)
    bw.close()
    data = bw.mcap_path.read_bytes()
    bag = tmp_path / "torn"
    bag.mkdir()
    (bag / "torn.mcap").write_bytes(data[:-60])  # DataEnd written, the footer not
    [res] = bagio.repair(bag)
    assert res.status == "repaired" and res.total == 300 + 149
    assert {t: len(v) for t, v in _read_standard(bag / "torn.mcap").items()} == {"/heli/a": 300, "/heli/b": 149}


def test_repair_rejects_a_file_that_is_not_mcap(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "x.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(bagio.BagError):
        bagio.repair(tmp_path / "x")
    assert "could not be repaired" in bagio.finish_after_recorder(tmp_path / "x")


FSIZE_SCRIPT = textwrap.dedent("""
    import json, resource, sys
    from pathlib import Path
    sys.path[:0] = {paths!r}
    from heli_bringup import bagio
    limit = int(sys.argv[2])
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    TS = bagio.typestore(); Ty = TS.types
    bw = bagio.BagWriter(Path(sys.argv[1]), sync=False)
    bw.add_topic("/heli/big", "sensor_msgs/msg/JointState", [bagio.QosSpec()])
    h = Ty["std_msgs/msg/Header"](stamp=Ty["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
    import numpy as np
    m = bagio.serialize(Ty["sensor_msgs/msg/JointState"](header=h, name=[], position=np.arange(2000.0),
                        velocity=np.zeros(0), effort=np.zeros(0)), "sensor_msgs/msg/JointState")
    err = ""
    try:
        for k in range(10_000):
            bw.write("/heli/big", 10**9 + k, m)
            if k % 20 == 19:
                bw.flush()
    except bagio.BagWriteError as e:
        err = str(e)
    try:
        bw.write("/heli/big", 1, m)
        again = ""
    except bagio.BagWriteError as e:
        again = str(e)
    print(json.dumps({{"error": err, "again": again, "flushed": bw.flushed_counts}}))
""")


@pytest.mark.node  # a child python with an RLIMIT_FSIZE
def test_write_failure_at_the_file_size_limit_keeps_the_flushed_messages(tmp_path):
    """RLIMIT_FSIZE on the writing process (EFBIG): the robust stand-in for a full disk
    (ENOSPC) without root or a file system to fill; both are the same OSError path."""
    bag = tmp_path / "full"
    limit = 1_000_000  # bytes: ~60 messages of 16 kB
    script = FSIZE_SCRIPT.format(paths=sys.path)
    p = subprocess.run([sys.executable, "-c", script, str(bag), str(limit)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["error"].startswith("file size limit reached (EFBIG: File too large) writing ") and str(bag) in out["error"]
    assert out["again"] == out["error"]  # every later write says the same, nothing is written
    n = out["flushed"]["/heli/big"]
    assert n >= 20 and n % 20 == 0
    # the file was cut back to the last flush and closed in place: a standard reader opens it
    assert (bag / "full.mcap").stat().st_size <= limit
    with open(bag / "full.mcap", "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == n


def test_header_stamp_of_cdr_messages():
    assert bagio.header_stamp_ns(_msg(51)) == 1 * 10**9 + 20_000_000
    with pytest.raises(ValueError):
        bagio.header_stamp_ns(b"\x00\x01\x00")


def test_describe_os_error_names_the_cause():
    import errno
    import os

    assert bagio.describe_os_error(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))) == \
        "disk full (ENOSPC: No space left on device)"
    assert bagio.describe_os_error(OSError(errno.EIO, os.strerror(errno.EIO))).startswith("write error (EIO")
    assert json.dumps(bagio.describe_os_error(OSError("x")))
