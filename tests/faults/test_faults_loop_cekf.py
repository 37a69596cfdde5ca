"""Faults of issue 11 at cekf_node (items 3, 4, 6): a real cekf_node process (and pid_node behind
it), /clock and imu/mag from the test's own probe. Future stamps, backward time jumps,
parameters that used to kill it, and /diagnostics that tells the truth."""

from __future__ import annotations

import contextlib

import pytest
from loop_driver import OK, TS, WARN, ImuDriver, S, level
from sensor_msgs.msg import Imu, JointState

from harness import Timeout, wait_for
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import topics
from heli_msgs_py.timeutil import stamp_to_ns

pytestmark = pytest.mark.node

NODE = "/heli/cekf"
ALIGN = 5


def start_cekf(procs, *params: str):
    args = ["-p", "use_sim_time:=true", "-p", f"alignment_samples:={ALIGN}", "-p", "diagnostics_period:=0.1", "-p", "mag_wait:=0.05"]
    for p in params:
        args += ["-p", p]
    return procs.node("heli_estimator", "cekf_node", *args)


def test_future_imu_stamp_does_not_stop_cekf(procs, probe):
    """Item 3 at the estimator: one imu/mag sample stamped 1000 s ahead is rejected and counted."""
    node = start_cekf(procs)
    loop = ImuDriver(probe)
    loop.ready()
    stray = loop.t + 1000 * S
    loop.send(stray)
    for _ in range(10):
        loop.sample()
    st = loop.wait_diag(lambda st: diag.values_of(st).get("future_stamp") == "1", 10.0, "future_stamp counted")
    v = diag.values_of(st)
    assert v["mag_future_stamp"] == "1" and v["out_of_order"] == "0"
    assert stray not in loop.answered()
    warn = loop.wait_diag(lambda st: "input faults" in st.message, 10.0, "WARN while rejecting", tick=False)
    assert level(warn) == WARN and "future_stamp" in warn.message
    for _ in range(ALIGN + 2):
        loop.sample()
    ok = loop.wait_diag(lambda st: level(st) == OK, 10.0, "OK again after a window without faults")
    assert ok.message in ("running", "aligning")
    assert node.alive()


def test_future_imu_stamp_through_cekf_does_not_stop_pid(procs, probe):
    """Item 3 through the estimator: on main 5c779a6 the stray's attitude stopped pid_node for good."""
    start_cekf(procs)
    procs.node("heli_controller", "pid_node", "-p", "use_sim_time:=true")
    cmds = probe.collect(JointState, topics.ACTUATOR_CMD)
    loop = ImuDriver(probe)
    loop.ready()
    wait_for(lambda: probe.node.count_publishers(topics.absolute(topics.ACTUATOR_CMD)) > 0, 20.0, "pid_node up")

    def cmd_for(t: int):
        with probe.lock:
            return next((m for m in cmds if stamp_to_ns(m.header.stamp) == t), None)

    def warm():
        loop.sample()
        return cmd_for(loop.t)

    wait_for(warm, 20.0, "a command through cekf and pid")
    loop.send(loop.t + 1000 * S)
    for _ in range(10):
        loop.sample()
        t = loop.t
        wait_for(lambda t=t: cmd_for(t), 10.0, f"actuator_cmd for the sample at {t * 1e-9:.3f} s")


def test_backward_time_jump_resets_cekf_and_it_resumes_within_one_second(procs, probe):
    """Item 4 at the estimator: sim time back to 0 -> estimator reset (re-aligning), attitude again."""
    node = start_cekf(procs)
    loop = ImuDriver(probe)
    loop.ready()
    for _ in range(ALIGN + 5):
        loop.sample()
    loop.wait_diag(lambda st: diag.values_of(st).get("aligning") == "False", 10.0, "aligned")
    loop.tick(0)  # the plant restarts
    t_first = None
    while t_first is None and loop.t <= 1 * S:
        loop.send(loop.t)
        with contextlib.suppress(Timeout):
            t_first = wait_for(lambda t=loop.t: loop.answer(t) is not None and t, 2.0, "an attitude after the jump")
        loop.tick(loop.t + TS)
    assert t_first is not None, "no attitude within 1 s of sim time after the backward jump"
    print(f"\ncekf_node: first attitude after the jump to 0 s answers the sample at {t_first * 1e-9:.3f} s of sim time")
    loop.wait_diag(lambda st: int(diag.values_of(st).get("time_jump", 0)) >= 1, 10.0, "time_jump counted")
    # the status of the period the jump fell in (the first that counts it), not the latest: the wait for an
    # attitude above can outlast that period on a busy host, and the later periods' level is the alignment's
    st = next(st for st in loop.statuses() if int(diag.values_of(st).get("time_jump", 0)) >= 1)
    v = diag.values_of(st)
    assert v["aligning"] == "True"  # a new alignment, from the restarted plant's first samples
    assert "jumped -" in v["last_reason.time_jump"]
    assert level(st) == WARN
    for _ in range(ALIGN + 3):
        loop.sample()
    loop.wait_diag(lambda st: diag.values_of(st).get("aligning") == "False", 10.0, "aligned again")
    assert node.alive()


@pytest.mark.parametrize(
    ("param", "reason"),
    [
        ("mag_wait:=1e308", "mag_wait"),
        ("diagnostics_period:=1e308", "diagnostics_period"),
        ("frame_id:=''", "frame_id: must not be empty"),
        ("stamp_window:=.inf", "stamp_window"),
        ("alignment_samples:=-1", "alignment_samples"),
        ("estimator.type:=kalman", "estimator.type"),
        ("cekf.q0:=[-1.0, 0.0]", "cekf.q0"),
        ("mode:=cekf", "'mode' was renamed (issue 13: one config block per estimator): use 'estimator.type'"),
        ("gyro_std:=0.01", "use 'eskf.gyro_std'"),
    ],
)
def test_killer_parameters_are_rejected_at_startup(procs, param, reason):
    """Item 6: mag_wait 1e308 used to kill cekf_node (OverflowError); now one line and exit 2."""
    p = procs.node("heli_estimator", "cekf_node", "-p", param)
    rc = p.wait(30.0)
    lines = [ln for ln in p.log().splitlines() if ln.strip()]
    assert rc == 2, p.log()
    assert len(lines) == 1 and reason in lines[0], lines


def test_parameters_live_and_diagnostics_without_input(procs, probe):
    """Item 6 at run time and item 3 of the brief: /diagnostics with no input at all is WARN,
    diagnostics_period and frame_id act live, bad values are rejected with a reason."""
    node = start_cekf(procs, "diagnostics_period:=2.0")
    loop = ImuDriver(probe)
    imu = probe.collect(Imu, topics.IMU_DATA)
    first = loop.wait_diag(lambda st: True, 20.0, "/diagnostics without any input", tick=False)
    assert level(first) == WARN and "waiting" in first.message
    n0 = len(loop.statuses())
    assert probe.set_parameters(NODE, {"diagnostics_period": 0.1})[0].successful
    wait_for(lambda: len(loop.statuses()) >= n0 + 5, 1.9, "5 statuses within 1.9 s after diagnostics_period 2 -> 0.1")
    for change in [{"mag_wait": 1e308}, {"diagnostics_period": 1e308}, {"frame_id": ""}, {"frame_id": "x" * 100_000},
                   {"frame_id": "imu link"}, {"cekf.eta_mag": [1.0, 0.0]}, {"stamp_window": 0.0}]:
        res = probe.set_parameters(NODE, change)[0]
        assert not res.successful and next(iter(change)) in res.reason, (change, res.reason)
        assert len(res.reason.splitlines()) == 1
    assert probe.set_parameters(NODE, {"frame_id": "imu_link2", "mag_wait": 0.02})[0].successful
    loop.ready()
    loop.sample()
    t = loop.t

    def imu_of(t: int):
        with probe.lock:
            return next((m for m in imu if stamp_to_ns(m.header.stamp) == t), None)

    assert wait_for(lambda: imu_of(t), 10.0, "imu/data of the sample").header.frame_id == "imu_link2"
    assert node.alive()
