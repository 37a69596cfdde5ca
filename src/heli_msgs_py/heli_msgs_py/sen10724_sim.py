"""Simulated SparkFun SEN-10724 (ADXL345 + ITG-3200 + HMC5843) producing raw int16 counts.

The board's imperfections are a :class:`~heli_msgs_py.sen10724.Sen10724Calibration`
("truth": bias, scale / soft-iron matrix, hard-iron bias, board->body axis map);
raw counts are its exact inverse applied to the true SI signals plus noise and the
drifting gyro bias, then quantised and clipped to int16. Converting the counts back
with the same calibration (what interface_node and plant_node do, through
``Sen10724Calibration.raw_to_si``) returns the truth within noise and quantisation.

It lives here, next to the calibration it inverts, so that the plant (heli_model_sim's
plant_node) and the interface's stand-ins (the fake I2C bus of interface_node, the firmware
emulator) share one board without the interface depending on the simulator. The board truth and
noise file of the simulated rig, ``sen10724_sim.yaml``, stays in heli_model_sim (the plant loads
it; :func:`heli_model_sim.model_params.default_sensor_file`); the interface's stand-ins use their
own calibration and the :class:`SensorNoise` defaults, so they need no file.

Rotor vibration (:class:`VibrationModel`, section ``vibration`` of sen10724_sim.yaml): while
the rotor turns (``rotor_speed`` passed per sample, rad/s), tones at multiples of the rotor
speed and a broadband part are added to the board's signals. A tone has a linear part at the
board (m/s^2) and an angular part of the airframe about the pivot (rad/s^2): the gyro sees
its rate ``alpha / (2 pi f)``, the accelerometer ``alpha x r`` at the board's offset ``r``
from the pivot (``imu_position``). Each sensor's own output filter (ADXL345 bandwidth =
ODR/2, ITG-3200 DLPF) scales and delays a tone as a first-order low-pass; the tone is then
sampled at the read rate, so tones above half of it alias. Vibration draws its own random
numbers (phases, broadband), so the noise stream is the same with and without it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from heli_msgs_py.sen10724 import INT16_MAX, INT16_MIN, Sen10724Calibration


@dataclass(frozen=True)
class Tone:
    """One rotor tone: frequency ``order`` x the rotor speed."""

    order: float  # multiple of the main rotor speed (1: 1P imbalance, 2: blade passage of a 2-blade rotor)
    accel: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s^2 amplitude at the board, body FLU axes
    angular: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s^2 amplitude of the airframe about the pivot
    rotating: bool = False  # x and y in quadrature (an imbalance rotating in the rotor plane), else in phase


@dataclass(frozen=True)
class VibrationModel:
    """Rotor vibration at the board (see the module docstring)."""

    tones: tuple[Tone, ...] = ()
    accel_broadband_std: float = 0.0  # m/s^2 per axis per sample, while the rotor turns
    gyro_broadband_std: float = 0.0  # rad/s per axis per sample
    accel_bandwidth_hz: float = 50.0  # ADXL345 output filter: ODR/2 (BW_RATE default 0x0A: ODR 100 Hz)
    gyro_bandwidth_hz: float = 42.0  # ITG-3200 DLPF_CFG 3 (erratum 14)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> VibrationModel:
        """From the YAML mapping (unknown keys rejected, values checked)."""
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown vibration key(s) {sorted(unknown)}")
        tones = []
        for t in d.get("tones") or []:
            bad = set(t) - set(Tone.__dataclass_fields__)
            if bad:
                raise ValueError(f"unknown vibration tone key(s) {sorted(bad)}")
            tone = Tone(float(t["order"]), _vec3(t.get("accel", (0, 0, 0)), "accel"), _vec3(t.get("angular", (0, 0, 0)), "angular"),
                        bool(t.get("rotating", False)))
            if not (math.isfinite(tone.order) and tone.order > 0.0):
                raise ValueError(f"vibration tone order must be > 0, got {tone.order}")
            tones.append(tone)
        kw = {k: float(v) for k, v in d.items() if k != "tones"}
        for k, v in kw.items():
            if not math.isfinite(v) or v < 0.0 or (k.endswith("bandwidth_hz") and v == 0.0):
                raise ValueError(f"vibration {k} must be finite and {'> 0' if k.endswith('hz') else '>= 0'}, got {v}")
        return cls(tuple(tones), **kw)


def _vec3(v: Any, name: str) -> tuple[float, float, float]:
    a = tuple(float(x) for x in v)
    if len(a) != 3 or not all(math.isfinite(x) for x in a):
        raise ValueError(f"vibration {name} must be 3 finite numbers, got {v!r}")
    return a  # type: ignore[return-value]


def _low_pass(f: float, fc: float) -> tuple[float, float]:
    """Gain and phase lag (rad) of a first-order low-pass at ``f`` (Hz), corner ``fc``."""
    x = f / fc
    return 1.0 / math.sqrt(1.0 + x * x), math.atan(x)


@dataclass
class SensorNoise:
    """White noise (1-sigma per sample, SI) and gyro bias random walk."""

    accel_std: float = 0.04  # m/s^2 (ADXL345: ~1 LSB rms at 256 LSB/g, 50 Hz)
    gyro_std: float = 0.0066  # rad/s (ITG-3200: 0.38 deg/s rms total noise)
    mag_std: float = 3.0e-7  # T (HMC5843: ~0.4 LSB at 1300 LSB/Ga ~ 3 mGa)
    gyro_bias_walk: float = 1.0e-5  # rad/s/sqrt(s), slow bias drift
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s, initial bias beyond the calibrated one
    vibration: VibrationModel = field(default_factory=VibrationModel)  # rotor vibration (none by default)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SensorNoise:
        """From a YAML mapping with the field names above (unknown keys rejected)."""
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown sensor noise key(s) {sorted(unknown)}")
        kw = dict(d)
        if "gyro_bias" in kw:
            kw["gyro_bias"] = tuple(float(x) for x in kw["gyro_bias"])
        if "vibration" in kw:
            kw["vibration"] = VibrationModel.from_dict(kw["vibration"] or {})
        for k, v in kw.items():
            if k not in ("gyro_bias", "vibration") and (not np.isfinite(float(v)) or float(v) < 0):
                raise ValueError(f"sensor noise {k} must be finite and >= 0, got {v}")
        return cls(**kw)


class SimulatedSen10724:
    """Raw-count generator. ``sample()`` per step, or ``sample_batch()`` for a trajectory."""

    def __init__(self, board: Sen10724Calibration, noise: SensorNoise | None = None, seed: int = 0, noise_enabled: bool = True,
                 imu_position: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        self.board = board
        self.noise = noise or SensorNoise()
        self.noise_enabled = noise_enabled
        self.seed = seed
        self.imu_position = np.asarray(imu_position, dtype=float)  # m, board from the pivot, body FLU (angular vibration)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Restart the RNG and the gyro bias drift."""
        self.rng = np.random.default_rng(self.seed if seed is None else seed)
        self.vib_rng = np.random.default_rng([self.seed if seed is None else seed, 10724])  # vibration's own stream
        tones = self.noise.vibration.tones
        self.tone_phase = self.vib_rng.uniform(0.0, 2.0 * np.pi, len(tones))  # rad
        vib = self.noise.vibration
        self._vib_on = bool(tones) or vib.accel_broadband_std > 0.0 or vib.gyro_broadband_std > 0.0
        self.gyro_bias = np.array(self.noise.gyro_bias, dtype=float)
        self._affine = self.board.si_to_raw_affine()  # the board truth, inverted once
        n = self.noise
        self._std9 = np.repeat([n.gyro_std, n.accel_std, n.mag_std], 3)

    def _quantise(self, raw: np.ndarray) -> np.ndarray:
        return np.clip(np.rint(raw), INT16_MIN, INT16_MAX).astype(np.int64)

    def vibration(self, dt: float, rotor_speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gyro (rad/s) and accelerometer (m/s^2) vibration (N, 3) for N samples ``dt`` apart at
        rotor speeds ``rotor_speed`` (N,) rad/s (0: rotor stopped, nothing). Advances the tone phases."""
        w = np.asarray(rotor_speed, dtype=float).reshape(-1)
        n = w.size
        vg, va = np.zeros((n, 3)), np.zeros((n, 3))
        vib = self.noise.vibration
        if not self.noise_enabled or not np.any(w > 0.0):
            return vg, va
        on = (w > 0.0)[:, None]
        r = self.imu_position
        for i, tone in enumerate(vib.tones):
            wt = tone.order * w  # rad/s
            ph = self.tone_phase[i] + np.cumsum(wt * dt)  # phase at each sample
            self.tone_phase[i] = ph[-1] % (2.0 * np.pi)
            f = float(np.max(wt)) / (2.0 * np.pi)
            ga, la = _low_pass(f, vib.accel_bandwidth_hz)
            gg, lg = _low_pass(f, vib.gyro_bandwidth_hz)

            def wave(amp: Sequence[float], lag: float, shift: float = 0.0, tone: Tone = tone, ph: np.ndarray = ph) -> np.ndarray:
                s = np.sin(ph - lag + shift)
                c = np.cos(ph - lag + shift) if tone.rotating else s
                return np.stack([amp[0] * s, amp[1] * c, amp[2] * s], axis=1)

            alpha = np.asarray(tone.angular)
            va += ga * (wave(tone.accel, la) + np.cross(wave(alpha, la), r))
            if np.any(alpha):  # rate of alpha sin(phi): -alpha/(2 pi f) cos(phi) = alpha/(2 pi f) sin(phi - pi/2)
                vg += gg * wave(alpha / np.maximum(np.max(wt), 1e-9), lg, -0.5 * np.pi)
        if vib.accel_broadband_std > 0.0:
            va += self.vib_rng.normal(0.0, vib.accel_broadband_std, (n, 3))
        if vib.gyro_broadband_std > 0.0:
            vg += self.vib_rng.normal(0.0, vib.gyro_broadband_std, (n, 3))
        return vg * on, va * on

    def _vibration_one(self, dt: float, rotor_speed: float) -> list[float]:
        """:meth:`vibration` for one sample, in floats (the plant's per-sample path): [gyro 3, accel 3]."""
        vib = self.noise.vibration
        rx, ry, rz = self.imu_position.tolist()
        out = [0.0] * 6
        for i, tone in enumerate(vib.tones):
            wt = tone.order * rotor_speed
            ph = (self.tone_phase[i] + wt * dt) % (2.0 * math.pi)
            self.tone_phase[i] = ph
            f = wt / (2.0 * math.pi)
            ga, la = _low_pass(f, vib.accel_bandwidth_hz)
            gg, lg = _low_pass(f, vib.gyro_bandwidth_hz)
            s, c = math.sin(ph - la), math.cos(ph - la)
            w = (s, c if tone.rotating else s, s)
            ax, ay, az = tone.accel
            bx, by, bz = tone.angular
            px, py, pz = bx * w[0], by * w[1], bz * w[2]  # alpha (rad/s^2), then alpha x r
            out[3] += ga * (ax * w[0] + py * rz - pz * ry)
            out[4] += ga * (ay * w[1] + pz * rx - px * rz)
            out[5] += ga * (az * w[2] + px * ry - py * rx)
            if bx or by or bz:  # rate: alpha/(2 pi f) sin(phi - pi/2)
                s, c = math.sin(ph - lg - 0.5 * math.pi), math.cos(ph - lg - 0.5 * math.pi)
                k = gg / wt
                out[0] += k * bx * s
                out[1] += k * by * (c if tone.rotating else s)
                out[2] += k * bz * s
        if vib.accel_broadband_std > 0.0 or vib.gyro_broadband_std > 0.0:
            z = self.vib_rng.standard_normal(6)
            for j in range(3):
                out[j] += vib.gyro_broadband_std * z[j]
                out[3 + j] += vib.accel_broadband_std * z[3 + j]
        return out

    def sample(self, dt: float, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray, rotor_speed: float | None = None) -> np.ndarray:
        """One raw sample (9,) int counts from true body rates (rad/s), specific force
        (m/s^2) and field (T), FLU body axes; ``dt`` (s) since the previous sample drives
        the gyro bias random walk; ``rotor_speed`` (rad/s, None/0: stopped) the vibration."""
        # true [gyro + bias, accel, mag]; noise drawn in one call, same stream as the batch
        # form's per-sensor draws: gyro, accel, mag white noise, then the bias walk
        gam = np.concatenate((np.asarray(gyro, dtype=float) + self.gyro_bias, np.asarray(accel, dtype=float), np.asarray(mag, dtype=float)))
        if rotor_speed and self._vib_on and self.noise_enabled:
            gam[0:6] += self._vibration_one(dt, float(rotor_speed))
        if self.noise_enabled:
            z = self.rng.standard_normal(12)
            gam += z[:9] * self._std9
            self.gyro_bias = self.gyro_bias + z[9:] * (self.noise.gyro_bias_walk * np.sqrt(max(dt, 0.0)))
        a_mat, b = self._affine
        si = np.concatenate((gam[3:6], gam[0:3], gam[6:9]))  # RAW_FIELDS order: accel, gyro, mag
        return self._quantise(a_mat @ si + b)

    def sample_batch(self, dt: float, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray,
                     rotor_speed: float | np.ndarray | None = None) -> np.ndarray:
        """Raw samples (N, 9) for N true samples at a fixed period ``dt`` (vectorised);
        ``rotor_speed`` rad/s (scalar or (N,), None: stopped) drives the vibration."""
        g = np.asarray(gyro, dtype=float)
        a = np.asarray(accel, dtype=float)
        m = np.asarray(mag, dtype=float)
        n_s = g.shape[0]
        if rotor_speed is not None:
            vg, va = self.vibration(dt, np.broadcast_to(np.asarray(rotor_speed, dtype=float), (n_s,)))
            g = g + vg
            a = a + va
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


def load_sensor_config(path: str | os.PathLike) -> tuple[Sen10724Calibration, SensorNoise]:
    """Board truth and noise of a simulated board from the YAML file ``path`` (the plant's is
    heli_model_sim's ``config/sen10724_sim.yaml``, ``default_sensor_file()`` there).

    The file has the mappings ``board`` (Sen10724Calibration.from_dict form: the board's
    true bias / scale / soft-iron / axis map), ``noise`` (SensorNoise fields) and ``vibration``
    (VibrationModel, put into ``noise.vibration``).
    """
    from heli_msgs_py.yaml_file import load_mapping, one_line

    p = path
    data = load_mapping(p)  # YamlFileError (a ValueError) names the file
    unknown = set(data) - {"board", "noise", "vibration"}
    if unknown:
        raise ValueError(f"{p}: unknown section(s) {sorted(map(str, unknown))[:5]}; expected board, noise, vibration")
    try:
        noise = SensorNoise.from_dict(data.get("noise") or {})
        if data.get("vibration"):
            noise = replace(noise, vibration=VibrationModel.from_dict(data["vibration"]))
        return Sen10724Calibration.from_dict(data.get("board") or {}), noise
    except (TypeError, ValueError, AttributeError) as e:
        raise ValueError(f"{p}: {one_line(e)}") from None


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
