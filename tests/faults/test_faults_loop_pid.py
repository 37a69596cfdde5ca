"""Faults of issue 11 at pid_node (items 3, 4, 6): a real pid_node process, /clock and attitude
from the test's own probe. Future stamps, backward time jumps, ~/reset, parameters that used
to kill it, and /diagnostics that tells the truth."""

from __future__ import annotations

import contextlib
import math

import pytest
from loop_driver import OK, TS, WARN, AttitudeDriver, S, level
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from harness import Timeout, wait_for
from heli_model_sim.model_params import load_model_params
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import topics
from heli_msgs_py.timeutil import stamp_to_ns

pytestmark = pytest.mark.node

NODE = "/heli/pid"


def start_pid(procs, *params: str):
    args = ["-p", "use_sim_time:=true", "-p", "diagnostics_period:=0.1"]
    for p in params:
        args += ["-p", p]
    return procs.node("heli_controller", "pid_node", *args)


def test_future_attitude_stamp_does_not_stop_pid(procs, probe):
    """Item 3: one attitude stamped 1000 s ahead used to make every later one out_of_order."""
    node = start_pid(procs)
    loop = AttitudeDriver(probe)
    loop.ready()
    stray = loop.t + 1000 * S
    loop.attitude(stray)
    for _ in range(10):
        loop.sample()  # every later sample is answered (main 5c779a6: none, all out_of_order)
    st = loop.wait_diag(lambda st: diag.values_of(st).get("future_stamp") == "1", 10.0, "future_stamp counted")
    assert diag.values_of(st)["out_of_order"] == "0"
    assert stray not in loop.answered()
    # while it rejected, /diagnostics was not OK
    warn = loop.wait_diag(lambda st: "rejecting" in st.message, 10.0, "WARN while rejecting", tick=False)
    assert level(warn) == WARN and "future_stamp" in warn.message
    # a window without rejections while attitudes flow: OK again (the samples keep coming, since a
    # window with no attitude at all is WARN "waiting", not OK)
    def ok_while_running():
        loop.sample()
        return next((st for st in reversed(loop.statuses()) if level(st) == OK and st.message == "running"), None)

    ok = wait_for(ok_while_running, 10.0, "OK running while attitudes flow", poll=0.0)
    assert ok is not None
    assert node.alive()


def test_backward_time_jump_restarts_pid_within_one_second(procs, probe):
    """Item 4 at pid_node: sim time goes back to 0 (plant restart): PIDs and stamps restart."""
    node = start_pid(procs, "roll.i:=40.0")
    loop = AttitudeDriver(probe)
    states = probe.collect(JointState, topics.PID_STATE)
    loop.ready()
    for _ in range(20):
        loop.sample(roll=0.05)  # the integrator winds up on a roll error

    def roll_i(stamp_ns: int) -> float:
        def find():
            with probe.lock:
                return next((m for m in states if stamp_to_ns(m.header.stamp) == stamp_ns), None)

        m = wait_for(find, 10.0, "pid_state")
        return m.position[list(m.name).index("roll.i")]

    assert abs(roll_i(loop.t)) > 0.1
    jumps = loop.count("time_jump")
    # the plant restarts: /clock 0, then samples from 0 again, as the plant publishes them
    loop.tick(0)
    t_first = None
    while t_first is None and loop.t <= 1 * S:
        loop.attitude(loop.t)
        with contextlib.suppress(Timeout):
            t_first = wait_for(lambda t=loop.t: loop.answer(t) and t, 2.0, "a command after the jump")
        loop.tick(loop.t + TS)
    assert t_first is not None, "no command within 1 s of sim time after the backward jump"
    print(f"\npid_node: first command after the jump to 0 s answers the sample at {t_first * 1e-9:.3f} s of sim time")
    for _ in range(5):
        loop.sample()
    st = loop.wait_diag(lambda st: int(diag.values_of(st).get("time_jump", 0)) > jumps, 10.0, "time_jump counted")
    assert int(diag.values_of(st)["out_of_order"]) == 0
    assert "last_reason.time_jump" in diag.values_of(st) and "-1" in diag.values_of(st)["last_reason.time_jump"]
    assert roll_i(t_first) == 0.0  # the PIDs restarted from zero: no integral carried over the restart
    assert node.alive()


def test_stray_stamp_inside_the_window_costs_at_most_three_samples(procs, probe):
    """A stamp 0.5 s ahead (inside the 1 s window) is accepted; the next samples lie behind it,
    and the third one re-anchors the stamp state (stamp_regression), the loop goes on."""
    start_pid(procs)
    loop = AttitudeDriver(probe)
    loop.ready()
    loop.attitude(loop.t + S // 2)
    wait_for(lambda: loop.answer(loop.t + S // 2), 10.0, "the stray answered (inside the window)")
    sent = []
    for _ in range(3):
        loop.t += TS
        loop.tick()
        loop.attitude(loop.t)
        sent.append(loop.t)
    wait_for(lambda: loop.answer(sent[2]), 10.0, "the third sample after the stray answered")
    assert loop.answer(sent[0]) is None and loop.answer(sent[1]) is None
    loop.sample()
    st = loop.wait_diag(lambda st: diag.values_of(st).get("stamp_regression") == "1", 10.0, "stamp_regression counted")
    assert diag.values_of(st)["out_of_order"] == "2"


def test_reset_service_brings_a_stopped_loop_back(procs, probe):
    """~/reset forgets the stamp state too: after a stray the very next sample is answered."""
    start_pid(procs, "stamp_window:=5.0")
    loop = AttitudeDriver(probe)
    loop.ready()
    stray = loop.t + 4 * S  # inside the 5 s window: accepted, later samples are behind it
    loop.attitude(stray)
    wait_for(lambda: loop.answer(stray), 10.0, "the stray answered")
    loop.t += TS
    loop.tick()
    loop.attitude(loop.t)
    behind = loop.t
    loop.wait_diag(lambda st: diag.values_of(st).get("out_of_order") == "1", 10.0, "out_of_order counted")
    assert loop.answer(behind) is None
    res = probe.call(Trigger, f"{NODE}/reset", Trigger.Request())
    assert res.success and "stamp state" in res.message
    loop.sample()  # answered at once after the reset
    st = loop.wait_diag(lambda st: diag.values_of(st).get("reset") == "1", 10.0, "reset counted")
    assert diag.values_of(st)["out_of_order"] == "1"


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"sample_period": 1e308}, "sample_period: must be in [0.001, 1]"),
        ({"diagnostics_period": 1e308}, "diagnostics_period: must be in [0.05, 60]"),
        ({"roll.i_clamp_max": -math.inf}, "roll.i_clamp_max: must be finite"),
        ({"driver.collective": 1.0e308}, "driver.collective: must be in ["),
        ({"stamp_window": math.inf}, "stamp_window: must be finite"),
        ({"stale_samples": 10**9}, "stale_samples: must be in [1, 1000]"),
    ],
)
def test_killer_parameters_are_rejected_at_startup(procs, change, reason):
    """Item 6: each used to kill pid_node or make NaN commands; now one line and exit 2."""
    (name, value), = change.items()
    p = procs.node("heli_controller", "pid_node", "-p", f"{name}:={value}")
    rc = p.wait(30.0)
    lines = [ln for ln in p.log().splitlines() if ln.strip()]
    assert rc == 2, p.log()
    assert len(lines) == 1 and reason in lines[0], lines


def test_killer_parameters_rejected_live_and_live_diagnostics_period(procs, probe):
    """Item 6 at run time: rejected with a reason, the node keeps answering; diagnostics_period
    and sample_period act live (timers re-created); /diagnostics flows with no input at all."""
    node = start_pid(procs, "diagnostics_period:=2.0")
    loop = AttitudeDriver(probe)
    # no /clock and no attitude yet: /diagnostics still comes (steady clock), and it is not OK
    first = loop.wait_diag(lambda st: True, 20.0, "/diagnostics without any input", tick=False)
    assert level(first) == WARN and "waiting" in first.message
    n0 = len(loop.statuses())
    assert probe.set_parameters(NODE, {"diagnostics_period": 0.1})[0].successful
    wait_for(lambda: len(loop.statuses()) >= n0 + 5, 1.9, "5 statuses within 1.9 s after diagnostics_period 2 -> 0.1")
    loop.ready()
    for change in [
        {"sample_period": 1e308},
        {"diagnostics_period": 1e308},
        {"roll.i_clamp_max": -math.inf},
        {"roll.i_clamp_min": -2000.0},
        {"driver.collective": 1.0e308},
        {"driver.lateral.gain": 1.0e308},
    ]:
        res = probe.set_parameters(NODE, change)[0]
        # (rclpy itself rejects a value outside the published descriptor range, with its own wording)
        assert not res.successful and next(iter(change)) in res.reason and ("range" in res.reason or "must be" in res.reason), res
        assert len(res.reason.splitlines()) == 1
    assert probe.set_parameters(NODE, {"sample_period": 0.04})[0].successful
    for _ in range(3):
        loop.sample()
    assert node.alive()
    p = probe.get_parameters(NODE, ["sample_period", "diagnostics_period", "roll.i_clamp_max", "driver.collective"])
    assert p == {"sample_period": 0.04, "diagnostics_period": 0.1, "roll.i_clamp_max": 1000.0,
                 "driver.collective": load_model_params().hover_collective}
