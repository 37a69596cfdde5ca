"""Simulated SEN-10724 with the board of config/sen10724_sim.yaml (thesis tables 4.3-4.5,
eq. 4.3): statistics over 10^4 samples, at rest on the model, through the one raw->SI path."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from heli_model_sim.model import HeliModel, load_model_params
from heli_model_sim.model_params import default_config_file, default_sensor_file
from heli_msgs_py.sen10724 import GYRO_SI_PER_COUNT, MAG_SI_PER_COUNT
from heli_msgs_py.sen10724_sim import SimulatedSen10724, load_sensor_config, si_covariances
from heli_msgs_py.units import G0

N = 10_000
P = load_model_params()
BOARD, NOISE = load_sensor_config(default_sensor_file())
with open(default_config_file("sen10724_sim.yaml"), encoding="utf-8") as _f:
    RAW_YAML = yaml.safe_load(_f)


def rest_samples(noise=NOISE, rpy=(0.0, 0.0, 0.0), noise_enabled=True, seed=1):
    m = HeliModel(P, rotors_on=False)
    m.reset(rpy=rpy)
    s = SimulatedSen10724(BOARD, noise, seed=seed, noise_enabled=noise_enabled)
    ones = np.ones((N, 1))
    raw = s.sample_batch(0.02, ones * m.rates, ones * m.specific_force, ones * m.magnetic_field)
    return m, raw, BOARD.raw_to_si(raw)


def test_board_is_the_thesis_calibration() -> None:
    b = RAW_YAML["board"]
    assert b["accel"]["bias"] == [-5.5, -39.0, -9.5] and b["accel"]["scale"] == [0.0034, 0.003, 0.0038]  # table 4.3
    assert b["gyro"]["bias"] == pytest.approx([-22.07, 44.913, -4.195])  # table 4.4
    assert b["mag"]["bias"] == pytest.approx([77.3798, 161.385, -144.782])  # table 4.5
    assert np.allclose(BOARD.mag.matrix / MAG_SI_PER_COUNT, np.reshape(b["mag"]["matrix"], (3, 3)))  # eq. 4.3


def test_calibrated_accel_reads_1g_up_at_rest() -> None:
    _, raw, (_, accel, _) = rest_samples()
    mean = accel.mean(axis=0)
    assert np.allclose(mean, [0.0, 0.0, G0], atol=0.005)  # body FLU: +z up (REP-145)
    # raw counts reflect the board's scale and bias: az = g / (0.0038 g/count) + bias
    assert raw[:, 2].mean() == pytest.approx(1 / 0.0038 - 9.5, abs=0.05)
    assert np.allclose(raw[:, 0:2].mean(axis=0), [-5.5, -39.0], atol=0.05)  # 0 g on x, y: the bias counts


def test_gyro_reads_the_bias_at_rest() -> None:
    noise = dataclasses.replace(NOISE, gyro_bias=(0.01, -0.02, 0.005), gyro_bias_walk=0.0)
    _, raw, (gyro, _, _) = rest_samples(noise)
    residual = np.array(noise.gyro_bias)
    # raw counts: table 4.4 bias + the extra (uncalibrated) bias in counts
    assert np.allclose(raw[:, 3:6].mean(axis=0), np.array(RAW_YAML["board"]["gyro"]["bias"]) + residual / GYRO_SI_PER_COUNT, atol=0.1)
    # calibrated with the board truth: only the residual bias remains
    assert np.allclose(gyro.mean(axis=0), residual, atol=3 * NOISE.gyro_std / np.sqrt(N) + 2e-4)


def test_mag_reads_earth_field_through_soft_iron_model() -> None:
    m, raw, (_, _, mag) = rest_samples(rpy=(0.4, -0.2, 0.9))
    ms = np.reshape(RAW_YAML["board"]["mag"]["matrix"], (3, 3))
    b = np.array(RAW_YAML["board"]["mag"]["bias"])
    expected_raw = np.linalg.solve(ms * MAG_SI_PER_COUNT, m.magnetic_field) + b  # eq. 4.3 inverted
    assert np.allclose(raw[:, 6:9].mean(axis=0), expected_raw, atol=0.05)
    assert np.allclose(mag.mean(axis=0), m.magnetic_field, atol=1e-8)  # T
    # without the soft-iron correction the field would be off by > 10 %
    naive = (raw[:, 6:9].mean(axis=0) - b) * MAG_SI_PER_COUNT
    assert np.linalg.norm(naive - m.magnetic_field) > 0.1 * np.linalg.norm(m.magnetic_field)


def test_noise_statistics_match_configuration_within_10_percent() -> None:
    _, _, si = rest_samples()
    expected = [np.sqrt(c) for c in si_covariances(NOISE, BOARD)]  # white noise + quantisation
    for got, exp, name in zip(si, expected, ("gyro", "accel", "mag"), strict=True):
        std = got.std(axis=0)
        assert np.all(np.abs(std / exp - 1) < 0.10), f"{name}: std {std} vs {exp}"


def test_noise_off_is_exact_within_quantisation_and_seed_reproducible() -> None:
    m, _, (_gyro, accel, _mag) = rest_samples(noise_enabled=False)
    assert np.all(np.abs(accel - m.specific_force) <= 0.6 * np.abs(np.diag(BOARD.accel.full)))
    _, raw_a, _ = rest_samples(seed=7)
    _, raw_b, _ = rest_samples(seed=7)
    _, raw_c, _ = rest_samples(seed=8)
    assert np.array_equal(raw_a, raw_b) and not np.array_equal(raw_a, raw_c)
