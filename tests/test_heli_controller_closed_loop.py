"""Closed loop on the plant core (no ROS): the PID controller of pid_node (controller.type pid)
on HeliModel, tracking the fig. 4.13 profile (reconstruction, profiles.py). Angles FLU. The
criteria are heli_bringup.metrics' (thesis 2.7: e_ss = ref - mean output over the last second,
overshoot and 5 % settling about that steady state), the review's.

Run with -s to see the tables (same as `python -m heli_bringup.closed_loop [--tuned]`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_bringup.closed_loop import SS_LIMIT_DEG, coupling, simulate, slowest_mode, step_metrics, table
from heli_controller.config import TABLE_4_6, driver_of, load_params, tuned_params
from heli_controller.profiles import FIG_4_13
from heli_model_sim.model_params import load_model_params


@pytest.fixture(scope="module")
def tuned_run():
    return simulate(tuned_params())


@pytest.fixture(scope="module")
def table_run():
    return simulate(load_params())


def test_tuned_gains_track_fig_4_13(tuned_run):
    ms = step_metrics(tuned_run)
    print("\nconfig/pid.yaml + config/pid_tuned.yaml on HeliModel, fig. 4.13:\n" + table(ms))
    assert len(ms) == sum(len(FIG_4_13.step_times(i)) for i in range(3)) == 9
    assert np.all(np.isfinite(tuned_run.rpy))
    for m in ms:
        assert m.settled, f"{m.axis} step at {m.t_start} s not settled in 5 % (segment {m.t_start}-{m.t_end} s)"
        assert abs(m.ess) < SS_LIMIT_DEG, f"{m.axis} step at {m.t_start} s: steady-state error {m.ess:.3f} deg"
        assert m.effort_rms > 0.0 and m.effort_tv > 0.0  # the driven input moved
    # the yaw step at t = 10 s disturbs roll (tail rotor thrust), and the roll PID corrects it
    ts, peak, final = coupling(tuned_run)
    print(f"yaw step at {ts:.0f} s -> roll: peak {peak:.4f} deg, last second {final:.4f} deg")
    assert ts == 10.0
    assert peak > 0.0 and final < 0.5 * peak and final < SS_LIMIT_DEG
    # U_col held at hover; inputs within the driver limits
    assert np.all(tuned_run.u[:, 0] == load_model_params().hover_collective)
    assert np.max(np.abs(tuned_run.u[:, 1:])) <= 1.0


def test_table_4_6_gains_diagnosis(table_run):
    """Table 4.6 on the same plant: roll meets the criterion; pitch and yaw do not, for the
    reasons asserted here (README.md, 'Closed loop')."""
    values = load_params()
    assert all((values[f"{a}.p"], values[f"{a}.i"], values[f"{a}.d"]) == TABLE_4_6[a] for a in TABLE_4_6)
    ms = step_metrics(table_run)
    print("\nconfig/pid.yaml (table 4.6) on HeliModel, fig. 4.13:\n" + table(ms))
    roll = [m for m in ms if m.axis == "roll"]
    assert all(m.meets(SS_LIMIT_DEG) for m in roll)
    # pitch, Ki = 0.01: the holding command away from level is carried by the P term alone
    # (integral < 10 % of the P term at the end of each non-zero pitch step) -> a P-only offset
    t = table_run.t
    for m in ms:
        if m.axis == "pitch" and m.ref != 0.0:
            k = np.searchsorted(t, m.t_end) - 1
            p_term, i_term, _ = table_run.terms[k, 1]
            assert abs(i_term) < 0.1 * abs(p_term), (m.t_start, p_term, i_term)
            drv = driver_of(values)
            u_hold = table_run.u[k, 2]
            assert abs(m.ess) == pytest.approx(abs(u_hold / drv.longitudinal.gain) / values["pitch.p"] / (math.pi / 180), rel=0.25)
    worst = {a: max(abs(m.ess) for m in ms if m.axis == a) for a in ("pitch", "yaw")}
    assert worst["pitch"] > SS_LIMIT_DEG and worst["yaw"] > SS_LIMIT_DEG
    print(f"worst steady-state error with table 4.6: {worst}")


def test_table_4_6_yaw_mode_cannot_be_moved_by_driver_scaling():
    """Yaw plant of the heading-hold model: psi'' = k U - a psi'. Whatever the driver scaling k,
    the slowest closed-loop pole with (20, 10, 50) stays at Re >= -0.2 1/s (the PID zeros
    -0.2 +- 0.4j), i.e. 5 % settling >= 3 / 0.2 = 15 s, longer than the 10 s between steps;
    with Kd = 10 (pid_tuned.yaml) the limit is the double zero at -1."""
    kp, ki, kd = TABLE_4_6["yaw"]
    modes = [slowest_mode(kp, ki, kd, k, a=0.52) for k in np.logspace(-3, 3, 61)]
    assert max(m.real for m in modes) > -0.201
    assert min(m.real for m in modes) > -0.201
    assert np.roots([kd, kp, ki]) == pytest.approx([-0.2 + 0.4j, -0.2 - 0.4j])
    tuned = tuned_params()
    best = min(slowest_mode(tuned["yaw.p"], tuned["yaw.i"], tuned["yaw.d"], k, a=0.52).real for k in np.logspace(-3, 3, 61))
    assert best < -0.9
