"""PlantCore (plant_node's stepping without ROS): saturation at the actuator limits, the
non-finite guard, exact sample times, reset to sim time 0, hold; RealtimeSchedule (realtime
pacing): late ticks caught up, a stall of the plant slipped, not burst."""

from __future__ import annotations

import math

import pytest

from heli_model_sim.model import HeliModel, load_model_params
from heli_model_sim.plant import PlantCore, RealtimeSchedule
from heli_msgs_py import actuator_limits

P = load_model_params()
LIM = actuator_limits.load()
HOVER = (P.hover_collective, 0.0, 0.0, 0.0)


def core(**kw) -> PlantCore:
    return PlantCore(HeliModel(P), LIM, 0.02, initial_command=HOVER, **kw)


def test_commands_are_saturated_at_the_actuator_limits_and_counted() -> None:
    c = core()
    assert c.set_command([1e300, -1e3, 0.5 * LIM.hi[2], 0.0]) == ("collective", "lateral")
    assert c.u == (LIM.hi[0], LIM.lo[1], 0.5 * LIM.hi[2], 0.0)
    assert c.counts["saturated_commands"] == 1 and c.counts["saturated_collective"] == 1 and c.counts["saturated_lateral"] == 1
    assert "clipped" in c.last_reason["saturated_commands"]
    assert c.set_command(HOVER) == ()
    assert c.counts["saturated_commands"] == 1  # a command inside the limits is not counted
    with pytest.raises(ValueError):
        c.set_command([math.nan, 0, 0, 0])
    assert c.u == HOVER  # a refused command changes nothing


def test_a_saturated_huge_command_equals_the_limit_command() -> None:
    a, b = core(), core()
    a.set_command([1e300, 1e300, -1e300, 1e300])
    b.set_command([LIM.hi[0], LIM.hi[1], LIM.lo[2], LIM.hi[3]])
    for _ in range(50):
        assert a.advance() and b.advance()
    assert a.model.state_zdown == b.model.state_zdown


def test_sample_times_are_exact_and_reset_puts_time_back_to_zero() -> None:
    c = core(initial_rpy=(0.1, 0.0, 0.0), hold_s=0.1)
    q0 = c.model.quaternion.copy()
    for k in range(1, 501):
        c.advance()
        assert c.k == k and c.model.time == k * 0.02  # t_k exactly, no summed drift
        if k * 0.02 <= 0.1 + 1e-9:  # every step that began inside hold_s
            assert (c.model.quaternion == q0).all()  # held still
    assert not c.holding
    c.set_command([0.3, 0.2, 0.1, 0.1])
    c.advance()
    c.reset()
    assert c.k == 0 and c.model.time == 0.0 and c.holding
    assert c.u == HOVER and (c.model.quaternion == q0).all()


def test_a_non_finite_step_is_counted_reset_and_never_returned() -> None:
    c = core(initial_rpy=(0.0, 0.2, 0.0))
    for _ in range(10):
        c.advance()
    c.model.reset(rpy=c.model.rpy, rates=(1e300, 1e300, 1e300), time=c.model.time)  # no integrator survives this spin
    c.set_command([0.5, 0.0, 0.0, 0.0])
    assert c.advance() is False
    assert c.counts["nonfinite_resets"] == 1 and "non-finite" in c.last_reason["nonfinite_resets"]
    assert c.k == 11 and c.model.time == pytest.approx(0.22)
    assert c.outputs_finite()
    assert max(abs(x) for x in c.model.rates) < 1.0  # from the initial attitude at rest
    assert c.u == HOVER  # the command in force when it failed is dropped
    assert c.advance() is True and c.counts["nonfinite_resets"] == 1


def test_realtime_schedule_catches_up_a_late_tick_and_slips_a_stall_instead_of_a_burst() -> None:
    s = RealtimeSchedule(0.02, 1.0, max_catch_up=2)
    s.start(100.0, 0)  # sample 0 published at wall 100 s
    assert s.owed(100.005, 0) == 0  # nothing due yet
    assert s.owed(100.021, 0) == 1  # on time
    assert s.owed(100.065, 1) == 2  # a tick 25 ms late: samples 2 and 3 at once, still locked to wall time
    assert s.slips == 0
    # the plant process did not run for 320 ms (session 9, load 2): 16 samples due at once. Not a burst of 16
    # stepped with one held command: one sample, and sim time slips by the stall (counted)
    assert s.owed(100.380, 3) == 1 and s.slips == 1
    assert s.slipped_s == pytest.approx(15 * 0.02)
    assert "16 samples due at once" in s.last_slip
    # the schedule goes on from there at the real-time pace, sample 4 anchored at 100.380 s
    assert s.owed(100.385, 4) == 0
    assert s.owed(100.401, 4) == 1
    assert s.owed(100.421, 5) == 1 and s.slips == 1


def test_realtime_schedule_scales_with_the_real_time_factor_and_checks_its_arguments() -> None:
    s = RealtimeSchedule(0.02, 4.0, max_catch_up=3)
    s.start(0.0, 10)
    assert s.owed(0.005, 10) == 1  # 20 ms of sim time every 5 wall ms
    assert s.owed(0.015, 11) == 2
    assert s.owed(0.100, 13) == 1 and s.slips == 1  # sample 30 due: 17 owed > 3
    for bad in ((0.0, 1.0, 2), (0.02, 0.0, 2), (0.02, 1.0, 0), (math.inf, 1.0, 2)):
        with pytest.raises(ValueError):
            RealtimeSchedule(*bad)
    # a new pace (plant_node: real_time_factor or realtime_max_catch_up set live) keeps the slip counters
    s.retime(1.0, 2)
    s.start(1.0, 14)
    assert (s.real_time_factor, s.max_catch_up) == (1.0, 2) and s.slips == 1 and s.slipped_s == pytest.approx(16 * 0.02)
    assert s.owed(1.021, 14) == 1  # 20 ms of sim time every 20 wall ms
    assert s.owed(1.200, 15) == 1 and s.slips == 2 and s.slipped_s == pytest.approx((16 + 8) * 0.02)
    for bad in ((0.0, 2), (1.0, 0), (math.inf, 2)):
        with pytest.raises(ValueError):
            s.retime(*bad)


def test_realtime_max_catch_up_counts_samples_of_sim_time_not_wall_time() -> None:
    """The same 15 wall ms of lateness: caught up at real_time_factor 1 (under a sample), a slip at 4 (3 samples owed
    > 2): the limit bounds the sim time one tick puts on /clock, which the controller's stale check sees."""
    slow, fast = RealtimeSchedule(0.02, 1.0), RealtimeSchedule(0.02, 4.0)
    assert slow.max_catch_up == fast.max_catch_up == 2  # DEFAULT_MAX_CATCH_UP
    slow.start(0.0, 0)
    fast.start(0.0, 0)
    assert fast.owed(0.0101, 0) == 2 and fast.slips == 0  # 2 samples (40 ms of sim time) in 10 wall ms: caught up
    assert slow.owed(0.0151, 0) == 1 and slow.slips == 0
    fast.start(0.0, 0)
    assert fast.owed(0.0151, 0) == 1 and fast.slips == 1 and fast.slipped_s == pytest.approx(2 * 0.02)
