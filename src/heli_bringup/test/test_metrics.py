"""metrics.py on synthetic signals whose answers are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_bringup import metrics as M

DT = 0.001


def _first_order(t, A, tau, offset=0.0):
    return (A - offset) * (1.0 - np.exp(-t / tau))


def _second_order(t, A, zeta, wn):
    wd = wn * math.sqrt(1 - zeta**2)
    return A * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)))


def test_first_order_step_settling_is_tau_ln20_and_no_overshoot():
    t = np.arange(0, 20, DT)
    tau, A = 0.5, 10.0
    r = np.where(t >= 2.0, A, 0.0)
    y = np.where(t >= 2.0, _first_order(t - 2.0, A, tau), 0.0)
    steps = M.step_metrics("roll", t, r, y, ss_window=1.0)
    assert len(steps) == 2
    s = steps[1]
    assert s.t_start == pytest.approx(2.0, abs=DT)
    assert s.step == A and s.ref_before == 0.0
    assert s.ess == pytest.approx(0.0, abs=1e-9)
    assert s.overshoot == pytest.approx(0.0, abs=1e-9)
    assert s.settling_time == pytest.approx(tau * math.log(20.0), abs=2 * DT)  # |A e^{-t/tau}| = 0.05 A


def test_second_order_overshoot_matches_closed_form():
    t = np.arange(0, 30, DT)
    zeta, wn, A = 0.3, 4.0, -5.0  # a negative step: overshoot counted in the step direction
    r = np.where(t >= 1.0, A, 0.0)
    y = np.where(t >= 1.0, _second_order(t - 1.0, A, zeta, wn), 0.0)
    s = M.step_metrics("pitch", t, r, y)[1]
    mp = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert s.overshoot == pytest.approx(abs(A) * mp, rel=1e-4)
    assert s.overshoot_pct == pytest.approx(100 * mp, rel=1e-4)
    # settling: brute force over the analytic response on a 10x finer grid
    tf = np.arange(0, 29, DT / 10)
    yf = _second_order(tf, A, zeta, wn)
    out = np.flatnonzero(np.abs(yf - A) > 0.05 * abs(A))
    assert s.settling_time == pytest.approx(tf[out[-1]], abs=2 * DT)


def test_steady_state_error_of_an_offset_response_and_segments_per_reference_change():
    t = np.arange(0, 30, DT)
    r = np.select([t < 5, t < 15, t < 25], [0.0, 20.0, -10.0], 0.0)
    y = np.zeros_like(t)
    y[(t >= 5) & (t < 15)] = _first_order(t[(t >= 5) & (t < 15)] - 5, 20.0, 0.3, offset=0.4)
    seg3 = (t >= 15) & (t < 25)
    y[seg3] = y[seg3.argmax() - 1] + _first_order(t[seg3] - 15, -10.0 - 19.6, 0.3, offset=-0.25)
    seg4 = t >= 25
    y[seg4] = y[seg4.argmax() - 1] * np.exp(-(t[seg4] - 25) / 0.3)
    steps = M.step_metrics("yaw", t, r, y, ss_window=1.0)
    assert [s.ref for s in steps] == [0.0, 20.0, -10.0, 0.0]
    assert [round(s.t_start, 3) for s in steps] == [0.0, 5.0, 15.0, 25.0]
    assert steps[1].ess == pytest.approx(0.4, abs=1e-6)
    assert steps[2].ess == pytest.approx(-0.25, abs=1e-6)
    assert steps[2].step == -30.0
    assert steps[3].ess == pytest.approx(0.0, abs=1e-4)
    assert all(s.steady for s in steps)


def test_never_settling_output_has_nan_settling_time_and_small_steps_none():
    t = np.arange(0, 10, 0.01)
    r = np.where(t >= 1, 1.0, 0.0)
    y = np.where(t >= 1, 1.0 + 0.5 * np.sin(2 * np.pi * t), 0.0)  # oscillates forever
    s = M.step_metrics("roll", t, r, y)[1]
    assert math.isnan(s.settling_time)
    first = M.step_metrics("roll", t, r, y)[0]
    assert first.step == 0.0 and math.isnan(first.overshoot) and math.isnan(first.settling_time)
    assert first.as_dict()["overshoot"] is None


def test_error_stats():
    e = np.array([3.0, -4.0, np.nan])
    s = M.error_stats(e)
    assert s.n == 2 and s.max == 4.0 and s.rms == pytest.approx(math.sqrt(12.5))


def test_latency_gaps_unanswered_and_late_commands():
    period = 20_000_000
    samples = np.arange(100, dtype=np.int64) * period
    keep = np.ones(100, bool)
    keep[[10, 50, 51]] = False  # 3 samples never published
    s_st = samples[keep]
    s_log = 1_000_000_000 + np.arange(100, dtype=np.int64)[keep] * 5_000_000
    lat_ns = (np.arange(s_st.size) % 7 + 1) * 100_000  # 0.1 .. 0.7 ms
    c_st = s_st.copy()
    c_log = s_log + lat_ns
    c_log[20] = s_log[21] + 1  # answer recorded after the next sample
    drop = np.ones(c_st.size, bool)
    drop[30] = False  # one sample never answered
    lat = M.latencies(c_st[drop], c_log[drop], s_st, s_log)
    expected = (c_log - s_log)[drop] * 1e-9
    np.testing.assert_allclose(np.sort(lat), np.sort(expected))
    assert M.stamp_gaps(s_st, period) == 3
    assert M.unanswered(s_st, c_st[drop]) == 1
    assert M.late_commands(c_st[drop], c_log[drop], s_st, s_log) == 1


def test_match_stamps():
    ia, ib = M.match_stamps(np.array([5, 1, 7, 3]), np.array([3, 4, 5, 6]))
    assert list(ia) == [0, 3] and list(ib) == [2, 0]


def test_axis_steps_effort_and_yaw_wrap():
    """axis_steps (the closed loop's and the review's one definition): rad in, deg out, yaw
    unwrapped onto the reference, control effort of the driven input per segment."""
    from heli_bringup.metrics import axis_steps, control_effort

    t = np.arange(0, 10, 0.02)
    r = np.where(t >= 2.0, np.pi - 0.01, 0.0)  # step to near +pi
    y = np.where(t >= 2.5, -np.pi + 0.01, 0.0)  # arrives at the same heading, wrapped to -pi side: error 0.02 rad
    u = np.where(t >= 2.0, 0.5, 0.0)
    s = axis_steps("yaw", t, r, y, u)
    step = next(m for m in s if np.isfinite(m.overshoot))
    assert step.ess == pytest.approx(np.degrees(-0.02), abs=1e-9)  # not 360 deg off
    assert step.settled and step.meets(1.2) and not step.meets(1.0)
    assert step.effort_rms == pytest.approx(0.5) and step.effort_tv == pytest.approx(0.0)
    assert s[0].effort_tv == pytest.approx(0.0) and s[0].effort_rms == 0.0
    rms, tv = control_effort(np.array([0.0, 1.0, np.nan, -1.0]))
    assert rms == pytest.approx(np.sqrt(2 / 3)) and tv == pytest.approx(3.0)


def test_compare_table_matches_steps_by_axis_and_time():
    from heli_bringup.metrics import axis_steps, compare_table

    t = np.arange(0, 10, 0.02)
    r = np.where(t >= 2.0, 0.1, 0.0)
    fast = [s.as_dict() for s in axis_steps("roll", t, r, np.where(t >= 2.1, 0.1, 0.0))]
    slow = [s.as_dict() for s in axis_steps("roll", t, r, np.where(t >= 2.0, 0.1 * (1 - np.exp(-(t - 2.0) / 6.0)), 0.0))]
    md = compare_table({"a": fast, "b": slow})
    rows = [ln for ln in md.splitlines() if ln.startswith("| roll")]
    assert len(rows) == 1 and "| 2.0 |" in rows[0]  # the zero-size first segment is not a step
    assert "- a: 1 steps, all settled with abs(e_ss) < 0.5 deg: yes" in md
    assert "- b: 1 steps, all settled with abs(e_ss) < 0.5 deg: NO (roll 2.0 s: e_ss +" in md  # still 5 % off at the end: e_ss > 0.5 deg
    assert "effort RMS / TV (U)" in md


def test_the_longest_stamp_gap_is_named_with_its_length_and_place():
    period = 20_000_000
    st = np.concatenate([np.arange(0, 50) * period, np.arange(100, 150) * period])  # 50 samples missing after 0.98 s
    gap = M.longest_stamp_gap(st, period)  # the step 0.98 s -> 2.00 s between the stamps on either side
    assert gap is not None and abs(gap[0] - 1.02) < 1e-9 and abs(gap[1] - 2.0) < 1e-9
    assert M.longest_stamp_gap(np.arange(0, 100) * period, period) is None  # nothing missing


def test_a_steps_window_ends_at_the_next_reference_change_of_any_axis():
    """Issue 24 (session 9): a step response is the answer to one input change. Pitch steps at 2 s and
    settles slowly (tau 1 s); roll steps at 5 s. With ``ends`` (every axis' changes) pitch's window
    is [2, 5): y_ss is the mean of [4, 5) and settling is measured there; without, the segment to the end."""
    t = np.arange(0, 15, DT)
    r = np.where(t >= 2.0, 10.0, 0.0)
    y = np.where(t >= 2.0, _first_order(t - 2.0, 10.0, 1.0), 0.0)
    roll_r = np.where(t >= 5.0, 4.0, 0.0)
    changes = M.reference_changes(t, np.column_stack([roll_r, r]), 1e-6, ("roll", "pitch"))
    assert [(round(c[0], 3), c[1]) for c in changes] == [(2.0, ("pitch",)), (5.0, ("roll",))]
    whole = M.step_metrics("pitch", t, r, y)[1]
    win = M.step_metrics("pitch", t, r, y, ends=M.change_times(changes))[1]
    assert whole.t_end == pytest.approx(t[-1]) and win.t_end == pytest.approx(5.0, abs=DT)
    sel = (t >= 4.0 - DT / 2) & (t < 5.0 - DT / 2)
    assert win.y_ss == pytest.approx(float(np.mean(y[sel])), abs=1e-3)  # the window's last second
    assert win.ess == pytest.approx(10.0 * float(np.mean(np.exp(-(t[sel] - 2.0)))), abs=1e-3)  # not yet converged: 0.8 deg
    assert abs(whole.ess) < 1e-3
    # into 5 % of y_ss: 10 (1 - e^-s) >= 0.95 y_ss -> later than nothing, earlier than the whole run's tau ln 20
    assert win.settling_time < whole.settling_time == pytest.approx(math.log(20.0), abs=2 * DT)
    # a step shorter than ss_window before the next change is not steady
    short = M.step_metrics("pitch", t, r, y, ends=np.array([2.5]))[1]
    assert not short.steady and math.isnan(short.settling_time)


def test_coupling_peaks_per_step_of_another_axis_while_this_one_holds():
    t = np.arange(0, 20, DT)
    yaw_r = np.where(t >= 2.0, 20.0, 0.0)
    roll_r = np.where(t >= 10.0, 5.0, 0.0)
    # roll kicked by the yaw step at 2 s (peak 1.5 deg at 3 s), then its own step at 10 s
    roll_y = np.where(t < 10.0, 1.5 * np.exp(-((t - 3.0) ** 2)) * (t >= 2.0), 5.0)
    changes = M.reference_changes(t, np.column_stack([roll_r, yaw_r]), 1e-6, ("roll", "yaw"))
    (c,) = M.coupling_peaks("roll", t, roll_r, roll_y, changes)
    assert (c.axis, c.cause, c.ref) == ("roll", "yaw", 0.0)
    assert c.t_start == pytest.approx(2.0, abs=DT) and c.t_end == pytest.approx(10.0, abs=DT)
    assert c.peak_dev == pytest.approx(1.5, abs=1e-6) and c.t_peak == pytest.approx(3.0, abs=DT)
    # yaw holds 20 deg while roll steps at 10 s: its deviation there (to the run's end) is its own error
    yaw_y = yaw_r - 0.25 * (t >= 12.0)
    (cy,) = M.coupling_peaks("yaw", t, yaw_r, yaw_y, changes)
    assert (cy.cause, cy.ref, cy.t_start) == ("roll", 20.0, pytest.approx(10.0, abs=DT))
    assert cy.peak_dev == pytest.approx(0.25)
    # in radians through axis_coupling (deg out)
    (cr,) = M.axis_coupling("roll", t, np.radians(roll_r), np.radians(roll_y), M.attitude_changes(
        t, np.radians(np.column_stack([roll_r, yaw_r])), ("roll", "yaw")))
    assert cr.peak_dev == pytest.approx(1.5, abs=1e-6)
