"""Issue 11 item 9, SIGKILL of the recorder (main 5c779a6: the MCAP has no summary/footer and
``mcap.reader.make_reader`` refuses it). After the kill launch_rig calls
``bagio.finish_after_recorder``, which rewrites the summary and footer in place: the standard
reader then reads exactly what was flushed before the kill."""

from __future__ import annotations

import signal

import pytest
from mcap.reader import make_reader
from recorder_probe import IMU, RecorderDiag, health, start_recorder
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import Imu

from harness import wait_for
from heli_bringup import bagio
from heli_msgs_py import convert

pytestmark = pytest.mark.node


def _imu(k: int) -> Imu:
    return convert.imu_msg(k * 20_000_000, [0.0, 0.0, 0.1], [0.0, 0.0, 9.81], "imu_link")


def test_sigkill_bag_is_repaired_and_read_by_the_standard_reader(procs, probe, tmp_path):
    bag = tmp_path / "bag"
    diag = RecorderDiag(probe)
    rec = start_recorder(procs, bag)
    pub = probe.publisher(Imu, IMU)
    wait_for(lambda: diag.latest() and pub.get_subscription_count() >= 1, 30.0, "the recorder up and matched")
    n_flushed, n_more = 200, 100
    for k in range(n_flushed):
        pub.publish(_imu(k))
    wait_for(lambda: health(bag)["flushed"].get(IMU) == n_flushed, 30.0, f"all {n_flushed} samples flushed")
    # no more flushes from now on (flush_period acts live): what comes next dies with the process
    [res] = probe.set_parameters("/heli/recorder", {"flush_period": 60.0})
    assert res.successful, res.reason
    for k in range(n_flushed, n_flushed + n_more):
        pub.publish(_imu(k))
    wait_for(lambda: diag.counts().get(IMU, 0) == n_flushed + n_more, 30.0, "the unflushed samples received")
    rec.signal(signal.SIGKILL)
    rec.wait(10.0)
    assert not bagio.has_metadata(bag)
    mcap = bagio.mcap_files(bag)[0]
    with open(mcap, "rb") as f, pytest.raises(Exception):  # noqa: B017 - the standard reader refuses the killed bag
        list(make_reader(f).iter_messages())

    note = bagio.finish_after_recorder(bag)
    assert "was not closed by the recorder: repaired" in note, note
    with open(mcap, "rb") as f:
        got = [m for _s, ch, m in make_reader(f).iter_messages() if ch.topic == IMU]
    assert len(got) == n_flushed == health(bag)["flushed"][IMU]
    assert [bagio.header_stamp_ns(m.data) for m in got] == [k * 20_000_000 for k in range(n_flushed)]
    with Reader(bag) as r:  # and through the rewritten metadata.yaml
        assert {c.topic: c.msgcount for c in r.connections}[IMU] == n_flushed
