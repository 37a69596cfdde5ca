"""Gimbal pot calibration from one recorded sweep (issue 23; ``calibrate joints``), pure numpy/scipy.

The sweep: the operator moves the gimbal through its travel and holds it still at poses along the
way (~1 s each), pitch and roll both varied, yaw turned between some of them. Input per sample:
calibrated IMU signals in board axes (gyro rad/s, accelerometer m/s^2, magnetometer T) and the pots'
raw counts (heli_msgs_py.joints.ADC_JOINTS order). Fits:

1. rest poses (:func:`rest_poses`): runs of samples with the gyro and every pot still;
2. pitch and roll pots (polynomial counts -> rad, ``order``) and the board's mounting rotation
   ``R_mount = Rz(a) Ry(b)`` by least squares of the gravity direction the accelerometer sees at
   each rest pose against ``(R_gimbal(pitch, roll) R_mount)^T up``. A rotation of the board about
   the last joint's axis is that pot's offset (heli_msgs_py.joints): it is fitted there;
3. yaw pot (needs the default chain yaw,pitch,roll): gain and nonlinearity from the gyro's yaw rate
   (fork axes, Euler-rate kinematics with the calibrated pitch/roll; gyro bias = its mean at rest)
   integrated between consecutive rest poses; offset from the tilt-compensated magnetometer heading
   at rest against ``field_heading_rad``, the heading of the horizontal earth field in the rig frame
   (0: the rig's x axis points to magnetic north).

Residuals (deg) per stage are reported; the pitch/roll residual RMS is each pot's accuracy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from heli_msgs_py.joints import ADC_JOINTS, ADC_MAX, DEFAULT_CHAIN, PotCalibration, gimbal_matrix, rpy_matrix, short
from heli_msgs_py.units import wrap_angle


class JointCalibrationError(ValueError):
    """The sweep cannot give the calibration (too few rest poses, no pitch/roll pots, ...)."""


@dataclass
class Sweep:
    """One recorded sweep (N samples): board-axis IMU signals and raw pot counts."""

    t: np.ndarray  # (N,) s
    gyro: np.ndarray  # (N, 3) rad/s
    accel: np.ndarray  # (N, 3) m/s^2
    mag: np.ndarray  # (N, 3) T
    adc: np.ndarray  # (N, n) counts, ADC_JOINTS order (n = 2: pitch, roll; 3: and yaw)


@dataclass
class JointCalibrationResult:
    """Fitted pots, the mounting rotation and the residuals (deg)."""

    pots: dict[str, PotCalibration]
    mount_rpy: tuple[float, float, float]  # rad, ZYX (roll always 0: folded into the roll pot)
    gravity_residual_deg: np.ndarray  # per rest pose: angle between measured and fitted gravity
    yaw_gyro_residual_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per pose step
    yaw_mag_residual_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per rest pose
    n_poses: int = 0

    def report(self) -> list[str]:
        """Human-readable lines of the fit."""
        def rms(x: np.ndarray) -> str:
            return f"{math.sqrt(float(np.mean(x**2))):.3f}" if x.size else "-"

        out = [f"rest poses: {self.n_poses}",
               f"gravity residual: rms {rms(self.gravity_residual_deg)} deg, max {np.max(np.abs(self.gravity_residual_deg)):.3f} deg"]
        if self.yaw_gyro_residual_deg.size:
            out.append(f"yaw vs integrated gyro: rms {rms(self.yaw_gyro_residual_deg)} deg over {self.yaw_gyro_residual_deg.size} steps")
            out.append(f"yaw vs magnetometer heading: rms {rms(self.yaw_mag_residual_deg)} deg")
        for n, p in self.pots.items():
            out.append(f"{short(n)}: offset {math.degrees(p.offset_rad):+.3f} deg, gain {p.gain_rad_per_count * 1e3:.4f} mrad/count, "
                       f"coeffs {[round(c, 6) for c in p.coeffs]}, accuracy {math.degrees(p.accuracy_rad):.3f} deg")
        out.append("mount (board in the upper fork, ZYX): roll 0 (in the roll pot), pitch "
                   f"{math.degrees(self.mount_rpy[1]):+.3f} deg, yaw {math.degrees(self.mount_rpy[2]):+.3f} deg")
        return out

    def params(self) -> dict[str, object]:
        """interface_node parameters (``joints.*``) of the result."""
        out: dict[str, object] = {"joints.mount_rpy": [float(x) for x in self.mount_rpy]}
        for n, p in self.pots.items():
            out[f"joints.{n}.coeffs"] = [float(c) for c in p.coeffs]
            out[f"joints.{n}.accuracy_deg"] = float(math.degrees(p.accuracy_rad)) if math.isfinite(p.accuracy_rad) else 0.0
        return out


def rest_poses(s: Sweep, min_s: float = 0.6, gyro_still: float = 0.03, count_span: int = 3, trim_s: float = 0.1) -> list[slice]:
    """Runs of at least ``min_s`` with |gyro| < ``gyro_still`` rad/s (bias removed by the median) and
    each pot within ``count_span`` counts of the run's median; ``trim_s`` cut at both ends."""
    n = len(s.t)
    dt = float(np.median(np.diff(s.t))) if n > 1 else 0.02
    w = max(3, round(0.2 / dt))
    g = np.linalg.norm(s.gyro - np.median(s.gyro, axis=0), axis=1)
    kern = np.ones(w) / w
    still = np.convolve(g, kern, mode="same") < gyro_still
    out: list[slice] = []
    i = 0
    trim = round(trim_s / dt)
    while i < n:
        if not still[i]:
            i += 1
            continue
        j = i
        while j < n and still[j]:
            j += 1
        a, b = i + trim, j - trim
        if (b - a) * dt >= min_s:
            med = np.median(s.adc[a:b], axis=0)
            ok = np.all(np.abs(s.adc[a:b] - med) <= count_span, axis=1)
            # keep the longest stretch of the run where every pot stays put
            best, k = (0, 0), a
            while k < b:
                if not ok[k - a]:
                    k += 1
                    continue
                m = k
                while m < b and ok[m - a]:
                    m += 1
                if m - k > best[1] - best[0]:
                    best = (k, m)
                k = m
            if (best[1] - best[0]) * dt >= min_s:
                out.append(slice(best[0], best[1]))
        i = j
    return out


def _poly(c: np.ndarray, counts: np.ndarray) -> np.ndarray:
    return np.polynomial.polynomial.polyval(np.asarray(counts, dtype=float) / ADC_MAX - 0.5, c)


def _mount(a: float, b: float) -> np.ndarray:
    return rpy_matrix((0.0, b, a))


def calibrate_joints(s: Sweep, chain: tuple[str, str, str] = DEFAULT_CHAIN, order: int = 3, field_heading_rad: float = 0.0,
                     min_poses: int = 12) -> JointCalibrationResult:
    """Fit the pots and the mounting rotation (module docstring); JointCalibrationError if the sweep cannot."""
    if s.adc.ndim != 2 or s.adc.shape[1] < 2:
        raise JointCalibrationError("the sweep needs the pitch and roll pots (2 or 3 ADC fields)")
    if not 1 <= order <= 5:
        raise JointCalibrationError(f"order must be 1..5, got {order}")
    poses = rest_poses(s)
    if len(poses) < max(min_poses, 2 * (order + 1) // 1):
        raise JointCalibrationError(f"{len(poses)} rest poses found, need >= {max(min_poses, 2 * (order + 1))}: hold the gimbal "
                                    "still (~1 s) at more poses along the pitch and roll travel")
    up_meas = np.array([np.mean(s.accel[p], axis=0) for p in poses])
    up_meas /= np.linalg.norm(up_meas, axis=1, keepdims=True)
    cnt = np.array([np.mean(s.adc[p], axis=0) for p in poses])  # mean counts: the noise dithers below one count
    weight = np.sqrt(np.array([p.stop - p.start for p in poses], dtype=float))
    nominal = np.zeros(order + 1)
    nominal[1] = PotCalibration().coeffs[1]
    n_c = order + 1

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return x[:n_c], x[n_c:2 * n_c], x[2 * n_c:]

    def up_pred(x: np.ndarray) -> np.ndarray:
        cp, cr, m = unpack(x)
        r = gimbal_matrix({"pitch": _poly(cp, cnt[:, 0]), "roll": _poly(cr, cnt[:, 1]), "yaw": np.zeros(len(cnt))}, chain)
        rb = r @ _mount(m[0], m[1])
        return rb[:, 2, :]  # the rig's up axis in board axes

    def resid(x: np.ndarray) -> np.ndarray:
        return ((up_pred(x) - up_meas) * weight[:, None]).ravel()

    x0 = np.concatenate([nominal, nominal, [0.0, 0.0]])
    sol = least_squares(resid, x0, x_scale="jac", method="lm")
    cp, cr, m = unpack(sol.x)
    g_res = np.degrees(np.arccos(np.clip(np.sum(up_pred(sol.x) * up_meas, axis=1), -1.0, 1.0)))
    acc = math.radians(math.sqrt(float(np.mean(g_res**2))))
    pots = {ADC_JOINTS[0]: PotCalibration(tuple(float(c) for c in cp), accuracy_rad=acc),
            ADC_JOINTS[1]: PotCalibration(tuple(float(c) for c in cr), accuracy_rad=acc)}
    mount_rpy = (0.0, float(m[1]), float(m[0]))
    res = JointCalibrationResult(pots, mount_rpy, g_res, n_poses=len(poses))
    if s.adc.shape[1] >= 3:
        if tuple(chain) != DEFAULT_CHAIN:
            raise JointCalibrationError("the yaw pot's calibration needs the default chain yaw,pitch,roll")
        _fit_yaw(s, poses, res, cnt, order, field_heading_rad)
    return res


def _fit_yaw(s: Sweep, poses: list[slice], res: JointCalibrationResult, cnt: np.ndarray, order: int, field_heading: float) -> None:
    """Stage 3 of the module docstring: the yaw pot into ``res``."""
    rm = rpy_matrix(res.mount_rpy)
    bias = np.mean(np.concatenate([s.gyro[p] for p in poses]), axis=0)
    w_fork = (s.gyro - bias) @ rm.T  # fork-frame body rates
    pitch = res.pots[ADC_JOINTS[0]].to_rad(s.adc[:, 0])
    roll = res.pots[ADC_JOINTS[1]].to_rad(s.adc[:, 1])
    yaw_rate = (w_fork[:, 1] * np.sin(roll) + w_fork[:, 2] * np.cos(roll)) / np.cos(pitch)
    dt = np.diff(s.t, prepend=s.t[0])
    yaw_int = np.cumsum(yaw_rate * dt)  # rad, integrated joint yaw
    mid = [int((p.start + p.stop) // 2) for p in poses]
    u = cnt[:, 2] / ADC_MAX - 0.5
    powers = np.stack([u**k for k in range(1, order + 1)], axis=1)
    steps = [(i, i + 1) for i in range(len(poses) - 1)]
    a = np.array([powers[j] - powers[i] for i, j in steps])
    d = np.array([yaw_int[mid[j]] - yaw_int[mid[i]] for i, j in steps])
    moved = np.abs(d) > math.radians(1.0)  # steps where yaw turned: they fix the gain
    if np.count_nonzero(moved) < order:
        raise JointCalibrationError(f"yaw turned between only {np.count_nonzero(moved)} rest poses; need >= {order}")
    c_hi, *_ = np.linalg.lstsq(a, d, rcond=None)
    # offset: tilt-compensated magnetometer heading at rest
    heading = []
    for k, p in enumerate(poses):
        r_tilt = gimbal_matrix({"pitch": float(np.mean(pitch[p])), "roll": float(np.mean(roll[p])), "yaw": 0.0})
        m_lvl = r_tilt @ rm @ np.mean(s.mag[p], axis=0)  # = Rz(yaw)^T field_rig
        heading.append(wrap_angle(field_heading - math.atan2(m_lvl[1], m_lvl[0])))
        del k
    heading_a = np.asarray(heading)
    lin = powers @ c_hi
    c0 = math.atan2(float(np.mean(np.sin(heading_a - lin))), float(np.mean(np.cos(heading_a - lin))))
    coeffs = (c0, *(float(c) for c in c_hi))
    mag_res = np.degrees(wrap_angle(heading_a - (c0 + lin)))
    gyro_res = np.degrees(a @ c_hi - d)
    acc = math.radians(math.sqrt(float(np.mean(mag_res**2))))
    res.pots[ADC_JOINTS[2]] = PotCalibration(coeffs, accuracy_rad=acc)
    res.yaw_gyro_residual_deg = gyro_res
    res.yaw_mag_residual_deg = mag_res
