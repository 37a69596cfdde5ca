"""``estimator.type: cekf``: the thesis' CEKF (heli_estimator.cekf, errata 1-6) as an Estimator.

Alignment: the window's mean rate is the gyro bias, its mean specific force and field the TRIAD
references. Then gyro propagation (eq. 2.8a) and a TRIAD correction (eq. 2.9, gain 2.19c-d),
beyond the thesis gated by |a|, |m| and the dip, with a vibration EMA of (|a| - g)^2 added to the
accelerometer noise and a slow integral gyro-bias estimate. Config block ``cekf.*`` (:class:`CekfConfig`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from heli_estimator.base import ConfigBlock, EstimatorBase, Vec3, check_pairs, check_values
from heli_estimator.cekf import CEKF, eye_plus_ones
from heli_estimator.triad import TriadError

PAIR_RANGE = (-1e3, 1e3)  # [a, b] per element (config/thesis.yaml, annex III: R0 = eye*50 + ones)
PAIR_RANGES: dict[str, tuple[float, float]] = {
    "p0": PAIR_RANGE,  # quaternion units^2
    "q0": PAIR_RANGE,
    "r0": PAIR_RANGE,
    "eta_u": (-100.0, 100.0),  # (rad/s)^2
    "eta_accel": (-100.0, 100.0),  # (m/s^2)^2
    "eta_mag": (-1e-8, 1e-8),  # T^2 (100 uT std)
}
GATE_RANGES: dict[str, tuple[float, float]] = {
    "accel_gate": (1e-3, 10.0),  # | |a|/g - 1 |
    "accel_soft": (0.0, 10.0),
    "mag_norm_gate": (0.0, 10.0),
    "mag_dip_gate": (0.0, math.pi),  # rad
    "accel_noise_tau": (0.0, 1000.0),  # s
    "heading_std": (1e-6, 10.0),  # rad
}
PAIR_DESCR = {
    "p0": "P after alignment: eye(4)*a + ones(4)*b, quaternion units^2",
    "q0": "Q0 per prediction: eye(4)*a + ones(4)*b",
    "r0": "R0: eye(5)*a + ones(5)*b",
    "eta_u": "gyro covariance eye(3)*a + ones(3)*b, (rad/s)^2",
    "eta_accel": "accel covariance, (m/s^2)^2",
    "eta_mag": "mag covariance, T^2",
}


@dataclass
class CekfConfig(ConfigBlock):
    """Parameters ``cekf.<field>`` of cekf_node. Matrices are ``eye(n)*a + ones(n)*b`` given as ``[a, b]``;
    quaternion covariances in quaternion units^2 (a small angle theta is a quaternion change theta/2)."""

    p0: tuple[float, float] = (1e-6, 0.0)  # P after alignment
    q0: tuple[float, float] = (2e-9, 0.0)  # Q0 added every prediction
    r0: tuple[float, float] = (1e-6, 0.0)  # R0 (5x5)
    eta_u: tuple[float, float] = (4.4e-5, 0.0)  # gyro covariance, (rad/s)^2
    eta_accel: tuple[float, float] = (3.2e-3, 0.0)  # accel covariance, (m/s^2)^2 (2 x the SEN-10724 per-sample variance, tuned)
    eta_mag: tuple[float, float] = (7e-14, 0.0)  # mag covariance, T^2 (tuned)
    gates: bool = True  # beyond the thesis: gate / de-weight the TRIAD correction
    accel_gate: float = 0.25  # | |a|/g - 1 | above this: no correction
    accel_soft: float = 0.0  # R *= 1 + (| |a|/g - 1 | / accel_soft)^2 (0: off; the vibration EMA below works better)
    mag_norm_gate: float = 0.05  # | |m|/|m_ref| - 1 | above this: gravity-only
    mag_dip_gate: float = 0.035  # rad, |dip - dip_ref| above this: gravity-only
    accel_noise_tau: float = 1.0  # s, EMA of (|a| - g)^2: vibration variance added to eta_accel (0: off)
    heading_std: float = 1.0  # rad, heading std of the gravity-only comparison
    use_s: bool = True  # correlated gain in the gravity-only correction
    gyro_bias_online: bool = True  # beyond the thesis: integral gyro-bias estimate (tracks the bias walk)
    gyro_bias_gain: float = 0.0015  # fraction of the correction rate fed to the bias per sample
    gyro_bias_max: float = 0.05  # rad/s, clamp of the online bias

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        **PAIR_RANGES, **GATE_RANGES,
        "gyro_bias_gain": (0.0, 0.5),  # per sample
        "gyro_bias_max": (1e-6, 10.0),  # rad/s
    }
    LIVE: ClassVar[frozenset[str]] = frozenset(
        {"q0", "r0", "eta_u", "eta_accel", "eta_mag", "gates", "accel_gate", "accel_soft", "mag_norm_gate", "mag_dip_gate",
         "accel_noise_tau", "heading_std", "use_s", "gyro_bias_online", "gyro_bias_gain", "gyro_bias_max"}
    )
    DESCR: ClassVar[dict[str, str]] = PAIR_DESCR

    def _check(self) -> str | None:
        reason = check_pairs(self, {"p0": 4, "q0": 4, "r0": 5, "eta_u": 3, "eta_accel": 3, "eta_mag": 3})
        reason = reason or check_values(self, positive=("accel_gate", "heading_std", "gyro_bias_max"),
                                        nonneg=("accel_soft", "accel_noise_tau", "mag_norm_gate", "mag_dip_gate", "gyro_bias_gain"))
        if reason:
            return reason
        if self.gyro_bias_gain >= 1.0:
            return "gyro_bias_gain must be < 1"
        return None


class CekfBase(EstimatorBase):
    """The estimators on the CEKF (``self.filter``: cekf, triad_only, gyro_only): their alignment end.
    The config block has ``p0``; :meth:`_load` sets the filter's other matrices."""

    def _reset_filter(self) -> None:
        self.filter: CEKF | None = None

    def _finish_alignment(self) -> None:
        """The window's mean rate is the gyro bias (rad/s), its mean specific force and field the
        references; the CEKF starts at their TRIAD (enu) or the identity (rig), P = p0."""
        n = max(self._n, 1)
        self.bias = (self._sum[0] / n).tolist()
        g = self._sum[1] / n
        m = self._sum[2] / self._nm if self._nm > 0 else None
        _, _, m = self._references(g, m)
        assert self.triad is not None
        x0 = (1.0, 0.0, 0.0, 0.0) if self.common.reference_frame == "rig" else tuple(self.triad.update(g, m))
        flt = CEKF(self.triad, eye_plus_ones(4, *self.config.p0), np.eye(4), np.eye(5), np.eye(3), np.eye(3), np.eye(3), x0=x0)
        self.filter = flt
        self._load()
        self.q = flt.x.copy()
        self.P = flt.P.copy()
        self.aligned = True


class CekfEstimator(CekfBase):
    """The CEKF (``self.filter``) with the gates of :meth:`_gate`; also the base of ``triad_only``."""

    type_name: ClassVar[str] = "cekf"

    @classmethod
    def default_config(cls) -> CekfConfig:
        return CekfConfig()

    def _reset_filter(self) -> None:
        super()._reset_filter()
        self._sum_na = [0.0, 0.0]  # sum |a|, sum |a|^2 (vibration variance of the window)
        self.vib_var = 0.0  # (m/s^2)^2, EMA of (|a| - g)^2

    def _align_sample(self, g: Vec3, a: Vec3, m: Vec3 | None, dt: float) -> None:
        super()._align_sample(g, a, m, dt)
        na2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
        self._sum_na[0] += math.sqrt(na2)
        self._sum_na[1] += na2

    def _finish_alignment(self) -> None:
        n = max(self._n, 1)
        mean_na = self._sum_na[0] / n
        self.vib_var = max(0.0, self._sum_na[1] / n - mean_na * mean_na) if self.config.accel_noise_tau > 0.0 else 0.0
        super()._finish_alignment()

    def _load(self) -> None:
        flt = self.filter
        if flt is None:
            return
        c = self.config
        flt.q0 = eye_plus_ones(4, *c.q0)
        flt.eta_u = eye_plus_ones(3, *c.eta_u)
        flt.use_s = c.use_s
        self._load_comparison(flt)

    def _load_comparison(self, flt: CEKF) -> None:
        """The TRIAD comparison's noise: R0, eta_s = diag(eta_accel, eta_mag), the gravity-only heading."""
        c = self.config
        flt.r0 = eye_plus_ones(5, *c.r0)
        flt.eta_a = eye_plus_ones(3, *c.eta_accel)
        flt.eta_s[:3, :3] = flt.eta_a
        flt.eta_s[3:, 3:] = eye_plus_ones(3, *c.eta_mag)
        flt.heading_var = c.heading_std**2
        self._eta_a_diag = float(flt.eta_s[0, 0])

    def _update(self, g: Vec3, a: Vec3 | None, m: Vec3 | None, dt: float) -> None:
        c = self.config
        b = self.bias
        u = (g[0] - b[0], g[1] - b[1], g[2] - b[2])
        flt = self.filter
        assert flt is not None
        flt.predict(u, dt)
        if a is not None:
            weight, m_use = self._gate(a, m)
            if weight > 0.0:
                try:
                    kind = flt.correct(a, m_use, weight)
                    self.info.correction, self.info.weight = kind, weight
                    self.info.triad_q = flt.last_y
                    self.counters[kind] += 1
                    if c.gyro_bias_online:
                        self._bias_update(flt, dt)
                except (TriadError, np.linalg.LinAlgError) as e:
                    self._count("correction_failed", str(e))
        self.q = flt.x
        self.P = flt.P

    def _gate(self, a: Vec3, m: Vec3 | None) -> tuple[float, Vec3 | None]:
        """R weight (0: reject) and the magnetometer vector to use (None: gravity-only)."""
        c = self.config
        na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        weight = 1.0
        sig_tilt = 0.0
        if c.accel_noise_tau > 0.0:  # vibration: (|a| - g)^2 estimates the per-axis accel noise variance
            k = min(1.0, self.common.dt_nominal / c.accel_noise_tau)
            d = na - self.g_norm
            self.vib_var += k * (d * d - self.vib_var)
            flt = self.filter
            assert flt is not None
            flt.eta_s[0, 0] = flt.eta_s[1, 1] = flt.eta_s[2, 2] = self._eta_a_diag + self.vib_var
            sig_tilt = math.sqrt(self.vib_var) / self.g_norm
        if c.gates:
            ea = abs(na / self.g_norm - 1.0)
            if ea > c.accel_gate:
                self._count("accel_gated", f"|a| = {na:.4g} m/s^2 is {100 * ea:.1f} % from the reference")
                return 0.0, None
            if c.accel_soft > 0.0:
                weight = 1.0 + (ea / c.accel_soft) ** 2
                if weight > 1.5:
                    self.counters["accel_deweighted"] += 1
        if m is None:
            return weight, None
        if not self.mag_ref_ok:
            return weight, None
        nm = math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
        cos_am = (a[0] * m[0] + a[1] * m[1] + a[2] * m[2]) / (na * nm)
        if abs(cos_am) > 0.999:
            self._count("mag_parallel", "magnetometer vector parallel to the accelerometer vector")
            return weight, None
        if c.gates:
            em = abs(nm / self.m_norm - 1.0)
            edip = abs(math.asin(max(-1.0, min(1.0, -cos_am))) - self.dip_ref)
            if em > c.mag_norm_gate or edip > c.mag_dip_gate + 3.0 * sig_tilt:
                self._count("mag_gated", f"|m| {100 * em:.1f} % from the reference, dip off by {math.degrees(edip):.2f} deg")
                return weight, None
        return weight, m

    def _bias_update(self, flt: CEKF, dt: float) -> None:
        """Integral bias from the body-frame correction angle dtheta = 2 vec(x_pred^-1 x)."""
        p0, p1, p2, p3 = flt.x_pred.tolist()
        x0, x1, x2, x3 = flt.x.tolist()
        s = 1.0 if p0 * x0 + p1 * x1 + p2 * x2 + p3 * x3 >= 0.0 else -1.0
        # vector part of conj(p) * x
        v = (
            p0 * x1 - p1 * x0 - p2 * x3 + p3 * x2,
            p0 * x2 + p1 * x3 - p2 * x0 - p3 * x1,
            p0 * x3 - p1 * x2 + p2 * x1 - p3 * x0,
        )
        k = self.config.gyro_bias_gain * 2.0 * s / dt
        lim = self.config.gyro_bias_max
        b = self.bias
        for i in range(3):
            b[i] = min(lim, max(-lim, b[i] - k * v[i]))
