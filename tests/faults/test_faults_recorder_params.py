"""Issue 11 item 6 at the recorder: numeric parameters have finite, published ranges; the
topic list is bounded (main 5c779a6 accepted 100 000 entries) and made of valid names;
diagnostics_period, flush_period (tested with a SIGKILL in test_faults_recorder_sigkill.py)
and topics act live; queue_depth is read-only (main: accepted and ignored)."""

from __future__ import annotations

import pytest
from geometry_msgs.msg import QuaternionStamped
from rcl_interfaces.srv import DescribeParameters
from recorder_probe import IMU, RecorderDiag, start_recorder
from sensor_msgs.msg import Imu

from harness import wait_for
from heli_bringup import recorder_node
from heli_msgs_py import convert
from heli_msgs_py import params as P

pytestmark = pytest.mark.node

NODE = "/heli/recorder"


def test_every_numeric_parameter_has_a_finite_range():
    assert P.missing_ranges(recorder_node.SPECS) == []


def test_ranges_published_bad_values_rejected_live_changes_act(procs, probe, tmp_path):
    diag = RecorderDiag(probe)
    start_recorder(procs, tmp_path / "bag", "diagnostics_period:=1.0")
    wait_for(diag.latest, 30.0, "the recorder's first /diagnostics")
    req = DescribeParameters.Request(names=["flush_period", "queue_depth", "planned_duration"])
    d = {x.name: x for x in probe.call(DescribeParameters, f"{NODE}/describe_parameters", req).descriptors}
    fr = d["flush_period"].floating_point_range[0]
    assert (fr.from_value, fr.to_value) == (0.05, 60.0)
    ir = d["queue_depth"].integer_range[0]
    assert (ir.from_value, ir.to_value) == (1, 100_000) and d["queue_depth"].read_only
    assert d["planned_duration"].floating_point_range[0].to_value == 1.0e6

    def rejected(**kv) -> str:
        [r] = probe.set_parameters(NODE, kv)
        assert not r.successful, kv
        return r.reason

    assert "at most 256 topics" in rejected(topics=[f"t{i}" for i in range(100_000)])
    assert "invalid topic name '/heli//x'" in rejected(topics=["imu/data_raw", "/heli//x"])
    assert "flush_period out of range Min: 0.05, Max: 60.0" in rejected(flush_period=1e308)  # the published range
    assert "diagnostics_period out of range" in rejected(diagnostics_period=float("nan"))
    assert "read-only" in rejected(queue_depth=10).replace("read only", "read-only").lower()

    # diagnostics_period acts at once: 10 statuses in well under the 10 s the old period needs
    [r] = probe.set_parameters(NODE, {"diagnostics_period": 0.1})
    assert r.successful, r.reason
    n0 = len(diag.statuses())
    wait_for(lambda: len(diag.statuses()) >= n0 + 10, 5.0, "10 statuses at the new 0.1 s period")

    # topics acts at once: only imu/data_raw recorded from now on
    [r] = probe.set_parameters(NODE, {"topics": ["imu/data_raw"]})
    assert r.successful, r.reason
    imu = probe.publisher(Imu, IMU)
    att = probe.publisher(QuaternionStamped, "/heli/attitude")
    wait_for(lambda: imu.get_subscription_count() >= 1, 10.0, "the recorder on imu/data_raw")

    def both(k: int = 0) -> bool:
        imu.publish(convert.imu_msg(k, [0.0] * 3, [0.0, 0.0, 9.81], "imu_link"))
        att.publish(convert.quaternion_stamped(k, [1.0, 0.0, 0.0, 0.0], "rig"))
        return diag.counts().get(IMU, 0) >= 20

    wait_for(both, 20.0, "20 imu samples recorded", poll=0.02)
    assert diag.counts().get("/heli/attitude", 0) == 0 and att.get_subscription_count() == 0


@pytest.mark.parametrize("arg, reason", [("flush_period:=0.0", "parameter flush_period: must be in [0.05, 60]"),
                                         ("queue_depth:=0", "parameter queue_depth: must be in [1, 100000]"),
                                         ("topics:=['/a b']", "parameter topics: invalid topic name '/a b'")])
def test_bad_start_up_value_is_one_clear_line(procs, tmp_path, arg, reason):
    rec = start_recorder(procs, tmp_path / "bag", arg)
    assert rec.wait(30.0) == 2
    assert reason in rec.log() and "Traceback" not in rec.log(), rec.log()
