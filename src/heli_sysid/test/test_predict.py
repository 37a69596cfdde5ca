"""The held-out metric discriminates: the true model replays a run within its noise, a wrong one does not."""

from __future__ import annotations

import numpy as np
import pytest

from heli_controller.excitation import Excitation
from heli_model_sim.model import load_model_params
from heli_msgs_py.quaternion import from_rotvec, multiply
from heli_sysid import parameters as P
from heli_sysid.predict import OFFSET_MAX, replay, rms_deg
from heli_sysid.recording import Recording, closed_loop, steps

pytestmark = pytest.mark.slow  # replays of minutes of 50 Hz batch model: 40-70 s each under load

ALL = ("collective", "lateral", "longitudinal", "pedal")


def test_true_model_follows_a_wrong_one_drifts():
    truth = load_model_params()
    rec = closed_loop(truth, Excitation("doublet", channels=ALL, pulse=0.4), duration=25.0, seed=5, reference=steps)
    wrong = P.with_values(truth, {"b_lat": 0.75 * truth.b_lat, "a_lon": 1.25 * truth.a_lon,
                                  "inertia_cg.0": 1.3 * truth.inertia_cg[0], "inertia_cg.2": 0.75 * truth.inertia_cg[2]})
    good, bad = rms_deg(rec, truth), rms_deg(rec, wrong)
    assert np.all(good < 1.0), good
    assert np.all(bad > 2.0 * good) and bad.max() > 2.0, (good, bad)


def test_replay_from_perfect_measurements_is_exact():
    """Fed the true attitude and rates, the true model replays the run to within its integration error: the
    window starts (attitude, rates, flapping from the 1.5 s of recorded commands and rates before) are right."""
    truth = load_model_params()
    rec = closed_loop(truth, Excitation("3211", channels=ALL), duration=25.0, seed=2, reference=steps)
    perfect = Recording(rec.t, rec.u, rec.truth_w, rec.truth_q, rec.truth_q, rec.truth_w)
    assert np.all(rms_deg(perfect, truth) < 0.1), rms_deg(perfect, truth)


def test_replay_reinitialises_every_10_s_only():
    rec = closed_loop(load_model_params(), Excitation("doublet", channels=ALL), duration=25.0, seed=6)
    idx, q, w, start, off = replay(rec, load_model_params())
    assert idx[0] == round(3.0 / 0.02) and np.all(np.diff(idx) == 1)  # the whole run after the skip, in order
    assert np.flatnonzero(start).tolist() == [0, 500, 1000] and len(idx) == len(rec) - 150
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0) and np.isfinite(w).all()
    assert off.shape == (3, 2) and np.all(np.abs(off) <= OFFSET_MAX + 1e-12)


def test_known_measurement_offset_is_removed():
    """A constant roll/pitch bias on the measured attitude (body axes, as the vibrating board's estimator has)
    is estimated per window and removed: the true model's score vs ground truth stays small, while the same
    metric without the offsets is pulled degrees off by the weak injection toward the biased attitude."""
    truth = load_model_params()
    rec = closed_loop(truth, Excitation("doublet", channels=ALL, pulse=0.4), duration=25.0, seed=5, reference=steps)
    bias = np.radians([0.8, -0.6, 0.0])  # FLU body rotation vector
    biased = Recording(rec.t, rec.u, rec.gyro, multiply(rec.attitude, from_rotvec(bias)), rec.truth_q, rec.truth_w)
    with_offsets, without = rms_deg(biased, truth), rms_deg(biased, truth, offsets=False)
    assert np.all(with_offsets[:2] < 0.5), with_offsets
    assert np.all(without[:2] > 2.0 * with_offsets[:2]) and without[:2].max() > 1.0, (with_offsets, without)
    _, _, _, _, off = replay(biased, truth)
    # the offsets are in z-down body axes (roll same sign, pitch flipped); within 0.25 deg of the bias
    assert np.all(np.abs(np.degrees(off) - np.degrees([bias[0], -bias[1]])) < 0.25), np.degrees(off)
