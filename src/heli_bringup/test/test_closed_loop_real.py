"""The offline closed loop's real-graph options (issue 24): command delay, the estimator in the loop."""

from __future__ import annotations

import numpy as np

from heli_bringup import closed_loop as CL
from heli_controller.config import tuned_params
from heli_controller.profiles import StepProfile

TS = 0.02


def _step_at(k0: int) -> StepProfile:
    return StepProfile(((k0 * TS, 0.1, 0.0, 0.0),), 1.0)


def test_delay_one_sample_command_of_k_acts_from_k_plus_1():
    """With delay_s = Ts the reference step seen at sample k0 cannot move the rig before sample k0 + 2
    (its command acts over [t_k0+1, t_k0+2]); without it, at k0 + 1 already (the lockstep graph)."""
    k0 = 10
    v = tuned_params()
    quiet = StepProfile((), 1.0)
    for delay, first in ((0.0, k0 + 1), (TS, k0 + 2)):
        a = CL.simulate(v, _step_at(k0), t_end=0.5, delay_s=delay)
        b = CL.simulate(v, quiet, t_end=0.5, delay_s=delay)
        moved = np.flatnonzero(np.abs(a.rpy[:, 0] - b.rpy[:, 0]) > 1e-12)
        assert moved[0] == first, (delay, moved[:3])


def test_default_closed_loop_unchanged_by_zero_delay_option():
    """delay_s = 0 without sensors is the idealised loop, saturation at the actuator limits aside
    (the fig. 4.13 gains of pid_tuned.yaml stay inside them)."""
    v = tuned_params()
    a = CL.simulate(v, t_end=15.0)
    b = CL.simulate(v, t_end=15.0, delay_s=0.0, limits=None)
    np.testing.assert_allclose(a.rpy, b.rpy, atol=1e-12)
    assert a.seen is not None and np.array_equal(a.seen, a.rpy)


def test_estimator_in_the_loop_sees_a_noisy_estimate_close_to_truth():
    run = CL.simulate(tuned_params(), t_end=14.0, sensors=CL.Sensors(seed=3))
    hold = run.t < 2.0
    assert np.all(run.rpy[hold] == 0.0)  # the gimbal held while the estimator aligns
    err = np.degrees(run.seen[~hold] - run.rpy[~hold])
    assert 0.005 < np.sqrt(np.mean(err**2)) < 2.0  # noise and vibration: not the truth, but close to it
    assert not np.array_equal(run.rates, np.zeros_like(run.rates))  # measured gyro rates fed
    quiet = CL.simulate(tuned_params(), t_end=14.0, sensors=CL.Sensors(seed=3, vibration=False, noise=False))
    e0 = np.degrees(quiet.seen[~hold] - quiet.rpy[~hold])
    assert np.sqrt(np.mean(e0**2)) < np.sqrt(np.mean(err**2))
