"""Issue 11 item 9, foreign sources on the recorded topics: a rogue publisher of another type
on /heli/imu/data_raw (main 5c779a6: the recorder re-subscribed as that type, stopped
recording the real IMU and stored undecodable payloads under the Imu schema, review PASS);
two sources of the same sensor topic at once, as two graphs in one ROS domain (main: a bag
that mixes both, rc 0, nothing reported)."""

from __future__ import annotations

import pytest
from recorder_probe import IMU, RecorderDiag, health, level, stamps, start_recorder, stream
from rosbags.rosbag2 import Reader

from harness import wait_for
from heli_bringup import bagio, review

pytestmark = pytest.mark.node

WARN, ERROR = 1, 2


def test_rogue_publisher_of_another_type_is_ignored(procs, probe, tmp_path):
    bag = tmp_path / "bag"
    diag = RecorderDiag(probe)
    # the rogue is there first (an independent process, std_msgs/String on the Imu topic), then
    # the recorder, then the real source
    rogue = stream(procs, "rogue", "--n", "100000", "--rate", "200", "--type", "string", "--wait-subs", "0")
    wait_for(lambda: "/heli/imu/data_raw" in dict(probe.node.get_topic_names_and_types()), 30.0, "the rogue's topic")
    rec = start_recorder(procs, bag)
    wait_for(lambda: (st := diag.latest()) is not None and "ignored" in st.message, 30.0, "recorder WARN about the rogue")
    assert level(diag.latest()) == WARN and "std_msgs/msg/String x1" in diag.latest().message
    n = 300
    src = stream(procs, "source", "--n", str(n), "--rate", "200")
    wait_for(lambda: not src.alive(), 60.0, "the real source to finish", poll=0.1)
    assert rogue.alive()  # it published all along
    assert procs.stop(rec, grace=15.0) == 0, rec.log()
    assert "re-subscribing" not in rec.log()
    with Reader(bag) as r:
        [conn] = [c for c in r.connections if c.topic == IMU]
        assert conn.msgtype == "sensor_msgs/msg/Imu"
        msgs = [bagio.deserialize(d, c.msgtype) for c, _t, d in r.messages() if c.topic == IMU]
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs] == [k * 20_000_000 for k in range(n)]
    assert all(m.header.frame_id == "imu_link" and m.linear_acceleration.z == 9.80665 for m in msgs)
    h = health(bag)
    assert h["topics"][IMU]["foreign_publishers"] == {"std_msgs/msg/String": 1} and h["topics"][IMU]["lost"] == 0
    res = review.review(bag, tmp_path / "report", progress=False)
    assert res["integrity"]["undecodable"] == 0 and res["checks"]["all values finite"] is True


def test_two_sources_of_the_sensor_topic_are_an_error(procs, probe, tmp_path):
    bag = tmp_path / "bag"
    diag = RecorderDiag(probe)
    rec = start_recorder(procs, bag)
    wait_for(diag.latest, 30.0, "the recorder's first /diagnostics")
    a = stream(procs, "plant_a", "--n", "400", "--rate", "100")
    b = stream(procs, "plant_b", "--n", "400", "--rate", "100")
    wait_for(lambda: any(level(st) == ERROR and "another graph in this ROS domain" in st.message for st in diag.statuses()),
             30.0, "recorder ERROR: two writers")
    wait_for(lambda: not a.alive() and not b.alive(), 60.0, "both sources to finish", poll=0.1)
    assert procs.stop(rec, grace=15.0) == 0, rec.log()
    h = health(bag)
    assert h["topics"][IMU]["max_writers"] == 2 and h["level"] == "ERROR"
    assert h["topics"][IMU]["seq_lost"] == 0  # interleaved writers are not mistaken for a loss
    assert len(stamps(bag)) == 800  # both recorded, nothing lost
    res = review.review(bag, tmp_path / "report", progress=False)
    assert res["checks"]["no samples lost before the bag"] is False
    assert "another graph" in res["reasons"]["no samples lost before the bag"]
    assert res["checks"]["one sensor source"] is False and res["integrity"]["duplicate_samples"] == 400
