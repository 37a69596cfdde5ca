"""Simulated SparkFun SEN-10724 (ADXL345 + ITG-3200 + HMC5843) producing raw int16 counts.

The board's imperfections are a :class:`~heli_msgs_py.sen10724.Sen10724Calibration`
("truth": bias, scale / soft-iron matrix, hard-iron bias, board->body axis map);
raw counts are its exact inverse applied to the true SI signals plus noise and the
drifting gyro bias, then quantised and clipped to int16. Converting the counts back
with the same calibration (what interface_node and plant_node do, through
``Sen10724Calibration.raw_to_si``) returns the truth within noise and quantisation.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from heli_msgs_py.sen10724 import INT16_MAX, INT16_MIN, Sen10724Calibration


@dataclass
class SensorNoise:
    """White noise (1-sigma per sample, SI) and gyro bias random walk."""

    accel_std: float = 0.04  # m/s^2 (ADXL345: ~1 LSB rms at 256 LSB/g, 50 Hz)
    gyro_std: float = 0.0066  # rad/s (ITG-3200: 0.38 deg/s rms total noise)
    mag_std: float = 3.0e-7  # T (HMC5843: ~0.4 LSB at 1300 LSB/Ga ~ 3 mGa)
    gyro_bias_walk: float = 1.0e-5  # rad/s/sqrt(s), slow bias drift
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s, initial bias beyond the calibrated one

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SensorNoise:
        """From a YAML mapping with the field names above (unknown keys rejected)."""
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown sensor noise key(s) {sorted(unknown)}")
        kw = dict(d)
        if "gyro_bias" in kw:
            kw["gyro_bias"] = tuple(float(x) for x in kw["gyro_bias"])
        for k, v in kw.items():
            if k != "gyro_bias" and (not np.isfinite(float(v)) or float(v) < 0):
                raise ValueError(f"sensor noise {k} must be finite and >= 0, got {v}")
        return cls(**kw)


class SimulatedSen10724:
    """Raw-count generator. ``sample()`` per step, or ``sample_batch()`` for a trajectory."""

    def __init__(self, board: Sen10724Calibration, noise: SensorNoise | None = None, seed: int = 0, noise_enabled: bool = True) -> None:
        self.board = board
        self.noise = noise or SensorNoise()
        self.noise_enabled = noise_enabled
        self.seed = seed
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Restart the RNG and the gyro bias drift."""
        self.rng = np.random.default_rng(self.seed if seed is None else seed)
        self.gyro_bias = np.array(self.noise.gyro_bias, dtype=float)
        self._affine = self.board.si_to_raw_affine()  # the board truth, inverted once
        n = self.noise
        self._std9 = np.repeat([n.gyro_std, n.accel_std, n.mag_std], 3)

    def _quantise(self, raw: np.ndarray) -> np.ndarray:
        return np.clip(np.rint(raw), INT16_MIN, INT16_MAX).astype(np.int64)

    def sample(self, dt: float, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray) -> np.ndarray:
        """One raw sample (9,) int counts from true body rates (rad/s), specific force
        (m/s^2) and field (T), FLU body axes; ``dt`` (s) since the previous sample drives
        the gyro bias random walk."""
        # true [gyro + bias, accel, mag]; noise drawn in one call, same stream as the batch
        # form's per-sensor draws: gyro, accel, mag white noise, then the bias walk
        gam = np.concatenate((np.asarray(gyro, dtype=float) + self.gyro_bias, np.asarray(accel, dtype=float), np.asarray(mag, dtype=float)))
        if self.noise_enabled:
            z = self.rng.standard_normal(12)
            gam += z[:9] * self._std9
            self.gyro_bias = self.gyro_bias + z[9:] * (self.noise.gyro_bias_walk * np.sqrt(max(dt, 0.0)))
        a_mat, b = self._affine
        si = np.concatenate((gam[3:6], gam[0:3], gam[6:9]))  # RAW_FIELDS order: accel, gyro, mag
        return self._quantise(a_mat @ si + b)

    def sample_batch(self, dt: float, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray) -> np.ndarray:
        """Raw samples (N, 9) for N true samples at a fixed period ``dt`` (vectorised)."""
        g = np.asarray(gyro, dtype=float)
        a = np.asarray(accel, dtype=float)
        m = np.asarray(mag, dtype=float)
        n_s = g.shape[0]
        if self.noise_enabled:
            n = self.noise
            walk = self.rng.normal(0.0, n.gyro_bias_walk * np.sqrt(dt), (n_s, 3))
            bias = self.gyro_bias + np.vstack([np.zeros(3), np.cumsum(walk, axis=0)[:-1]])
            self.gyro_bias = bias[-1] + walk[-1]
            g = g + bias + self.rng.normal(0.0, n.gyro_std, (n_s, 3))
            a = a + self.rng.normal(0.0, n.accel_std, (n_s, 3))
            m = m + self.rng.normal(0.0, n.mag_std, (n_s, 3))
        else:
            g = g + self.gyro_bias
        return self._quantise(self.board.si_to_raw(g, a, m))


def load_sensor_config(path: str | None = None) -> tuple[Sen10724Calibration, SensorNoise]:
    """Board truth and noise of the simulated board from ``config/sen10724_sim.yaml`` (or ``path``).

    The file has two mappings: ``board`` (Sen10724Calibration.from_dict form: the board's
    true bias / scale / soft-iron / axis map) and ``noise`` (SensorNoise fields).
    """
    import yaml

    from heli_model_sim.model_params import default_config_file

    p = path or default_config_file("sen10724_sim.yaml")
    with open(p, encoding="utf-8") as f:
        data = yaml.safe_load(f) or {}
    unknown = set(data) - {"board", "noise"}
    if unknown:
        raise ValueError(f"{p}: unknown section(s) {sorted(unknown)}; expected board, noise")
    return Sen10724Calibration.from_dict(data.get("board") or {}), SensorNoise.from_dict(data.get("noise") or {})


def si_covariances(noise: SensorNoise, cal: Sen10724Calibration) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Diagonal covariances (gyro, accel, mag) in SI of the calibrated outputs: white noise
    variance plus the quantisation variance (1 count^2 / 12) mapped through ``cal``."""

    def quant(sc: Any) -> np.ndarray:
        full = sc.full
        return (full**2).sum(axis=1) / 12.0

    return (
        noise.gyro_std**2 + quant(cal.gyro),
        noise.accel_std**2 + quant(cal.accel),
        noise.mag_std**2 + quant(cal.mag),
    )
