"""Rotor vibration of the simulated SEN-10724 (sen10724_sim.yaml ``vibration``): amplitudes, aliasing,
the angular part at the board's offset, per-sample == batch, no change without a rotor speed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from heli_model_sim.model_params import default_sensor_file
from heli_msgs_py.sen10724_sim import SimulatedSen10724, Tone, VibrationModel, load_sensor_config

BOARD, NOISE = load_sensor_config(default_sensor_file())
N = 4000
DT = 0.02
OMEGA = 230.0  # rad/s, belt_cpx.yaml main_rotor.speed (36.6 Hz)


def batch(noise, rotor_speed, imu_position=(0.0, 0.0, 0.0), seed=2, n=N):
    s = SimulatedSen10724(BOARD, noise, seed=seed, imu_position=imu_position)
    z = np.zeros((n, 3))
    raw = s.sample_batch(DT, z, z + np.array([0.0, 0.0, 9.80665]), z + np.array([0.0, 2e-5, -1e-5]), rotor_speed=rotor_speed)
    return BOARD.raw_to_si(raw)


def test_shipped_vibration_loads_and_is_off_without_a_rotor_speed() -> None:
    vib = NOISE.vibration
    assert vib.tones and vib.tones[0].order == 1.0 and vib.tones[0].rotating and vib.accel_broadband_std > 0.0
    quiet = dataclasses.replace(NOISE, vibration=VibrationModel())
    for rs in (None, 0.0):
        g1, a1, m1 = batch(NOISE, rs)
        g0, a0, m0 = batch(quiet, rs)
        assert np.array_equal(a1, a0) and np.array_equal(g1, g0) and np.array_equal(m1, m0)  # same noise stream
    _, a_on, _ = batch(NOISE, OMEGA)
    assert np.all(a_on.std(axis=0) > 5 * a0.std(axis=0))


def test_tone_amplitude_filter_gain_and_aliasing() -> None:
    """1P of 3 m/s^2 at 36.6 Hz through the 50 Hz first-order output filter, read at 50 Hz: a 13.4 Hz tone."""
    vib = VibrationModel((Tone(1.0, (3.0, 0.0, 0.0)),), accel_bandwidth_hz=50.0)
    _, a, _ = batch(dataclasses.replace(NOISE, vibration=vib), OMEGA)
    f = OMEGA / (2 * math.pi)
    gain = 1.0 / math.sqrt(1.0 + (f / 50.0) ** 2)
    x = a[:, 0] - a[:, 0].mean()
    assert x.std() == pytest.approx(3.0 * gain / math.sqrt(2.0), rel=0.03)
    spec = np.abs(np.fft.rfft(x))
    freqs = np.fft.rfftfreq(x.size, DT)
    assert freqs[np.argmax(spec)] == pytest.approx(50.0 - f, abs=0.05)  # aliased
    assert a[:, 1].std() < 0.1 and a[:, 2].std() < 0.1  # only x vibrates


def test_angular_vibration_reaches_gyro_and_the_offset_board() -> None:
    """alpha 20 rad/s^2 about x: the gyro sees alpha / (2 pi f), a board 5 cm up sees alpha x r along -y."""
    vib = VibrationModel((Tone(1.0, (0.0, 0.0, 0.0), (20.0, 0.0, 0.0)),), gyro_bandwidth_hz=1e6, accel_bandwidth_hz=1e6)
    noise = dataclasses.replace(NOISE, vibration=vib)
    g, a, _ = batch(noise, OMEGA, imu_position=(0.0, 0.0, 0.05))
    assert g[:, 0].std() == pytest.approx(20.0 / OMEGA / math.sqrt(2.0), rel=0.05)
    assert a[:, 1].std() == pytest.approx(20.0 * 0.05 / math.sqrt(2.0), rel=0.05)  # (alpha x r)_y = -alpha r_z
    assert a[:, 0].std() < 0.06 and a[:, 2].std() < 0.06
    g0, a0, _ = batch(noise, OMEGA)  # at the pivot: no linear part from the angular vibration
    assert a0[:, 1].std() < 0.06 and g0[:, 0].std() == pytest.approx(g[:, 0].std(), rel=1e-6)


def test_per_sample_equals_batch_for_the_tones() -> None:
    vib = VibrationModel((Tone(1.0, (3.0, 3.0, 0.5), (10.0, 10.0, 0.0), True), Tone(2.0, (0.3, 0.3, 2.0))))
    noise = dataclasses.replace(NOISE, vibration=vib)
    s1 = SimulatedSen10724(BOARD, noise, seed=5, imu_position=(0.01, -0.02, 0.03), noise_enabled=True)
    s2 = SimulatedSen10724(BOARD, noise, seed=5, imu_position=(0.01, -0.02, 0.03), noise_enabled=True)
    vg, va = s1.vibration(DT, np.full(300, OMEGA))
    one = np.array([s2._vibration_one(DT, OMEGA) for _ in range(300)])
    assert np.allclose(one[:, :3], vg, atol=1e-9) and np.allclose(one[:, 3:], va, atol=1e-9)
    assert s1.tone_phase == pytest.approx(s2.tone_phase, abs=1e-9)


def test_bad_vibration_config_rejected() -> None:
    for bad in ({"nope": 1}, {"tones": [{"order": 0.0}]}, {"tones": [{"order": 1.0, "accel": [1, 2]}]}, {"accel_bandwidth_hz": 0.0},
                {"accel_broadband_std": -1.0}, {"tones": [{"order": 1.0, "speed": 3}]}):
        with pytest.raises(ValueError):
            VibrationModel.from_dict(bad)
