"""The estimator used by cekf_node and the batch API: alignment, input checks, gates, modes.

Pure Python/numpy (no rclpy). One :class:`AttitudeEstimator` per stream of samples;
``step(t, gyro, accel, mag)`` runs one sample (mag may be None: missing) and returns
the attitude quaternion (wxyz, body FLU -> reference). Every sample gives an output,
also during alignment (identity in the rig frame, large covariance).

Modes: ``eskf`` (default: error-state filter with gyro-bias states, lever-arm
compensation, adaptive accelerometer noise, heading-only magnetometer with disturbance
detection; heli_estimator.eskf), ``cekf`` (the thesis' CEKF with errata, heli_estimator.cekf),
``gyro_only``, ``triad_only``.
"""

from __future__ import annotations

import contextlib
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from heli_estimator.cekf import CEKF, eye_plus_ones, rotate_to_body
from heli_estimator.eskf import ESKF
from heli_estimator.triad import VARIANTS, Triad, TriadError

MODES = ("eskf", "cekf", "gyro_only", "triad_only")
FRAMES = ("rig", "enu")
MAG_UPDATES = ("heading", "vector")


@dataclass
class EstimatorConfig:
    """All tuning of the estimator; field names are the ROS parameter names.

    Matrices use the annex III form ``eye(n)*a + ones(n)*b`` given as ``[a, b]``.
    Quaternion covariances are in quaternion units^2 (a small angle theta is a
    quaternion change theta/2).
    """

    mode: str = "eskf"
    triad_variant: str = "symmetric"  # symmetric (eq. 2.9) | black
    reference_frame: str = "rig"  # rig: initial attitude = identity (thesis) | enu
    alignment_samples: int = 1000  # static window: gyro bias + TRIAD references
    magnetic_declination: float = 0.0  # rad, east of true north (enu only)
    mag_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # T, subtracted from imu/mag
    p0: tuple[float, float] = (1e-6, 0.0)  # P after alignment
    p_align: float = 1.0  # P published during alignment ("large covariance")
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
    dt_nominal: float = 0.02  # s, used when stamps give no usable dt
    dt_max: float = 0.2  # s, a larger stamp gap is replaced by dt_nominal (counted)
    # --- eskf mode (heli_estimator.eskf); gates, mag_norm_gate, mag_dip_gate, gyro_bias_max shared
    imu_position: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, IMU offset from the pivot, body FLU (plant: imu_position)
    lever_arm_compensation: bool = True  # remove w' x r + w x (w x r) from the specific force
    lever_arm_wdot: bool = True  # include the w' x r term (gyro derivative)
    lever_arm_std: float = 0.05  # m, prior std of online lever-arm states around imu_position (0: r fixed, 6 states)
    gyro_delay: float = 0.005  # s, the gyro sample is the rate this long before its stamp (interval mean dt/2; plant 0)
    gyro_delay_std: float = 0.005  # s, prior std of an online gyro-delay state around gyro_delay (0: fixed)
    accel_delay: float = 0.0  # s, the accelerometer sample lags its stamp by this much (its output filter)
    gyro_std: float = 0.0066  # rad/s per sample (ITG-3200)
    gyro_scale_std: float = 0.01  # relative gyro scale uncertainty (rate-proportional angle noise)
    gyro_scale_state_std: float = 0.0  # prior std of per-axis gyro scale-error states (0: no states; worse on the tuning seeds)
    gyro_bias_walk: float = 1e-4  # rad/s/sqrt(s), bias random walk of the bias states
    gyro_bias_std0: float = 0.01  # rad/s, prior bias std when the alignment window cannot give the bias
    attitude_std0: float = 0.002  # rad, floor of the initial attitude std (plus the window's noise)
    accel_std: float = 0.04  # m/s^2 per axis, floor of the accelerometer noise
    accel_adapt_tau: float = 1.0  # s, EMA of the innovation^2 for the adaptive accel noise (0: fixed noise)
    accel_chi2: float = 16.3  # chi-square gate of the accel innovation (3 dof; 0: off)
    mag_std: float = 3e-7  # T per axis
    mag_update: str = "heading"  # heading (rotation about the vertical only) | vector (ablation)
    mag_chi2: float = 10.8  # chi-square gate of the heading innovation (1 dof; 0: off)
    mag_trust_delay: float = 0.5  # s of an undisturbed field (norm, dip) before the heading is corrected again
    mag_reject_timeout: float = 10.0  # s of innovation-only rejections with an undisturbed field: accept again

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> EstimatorConfig:
        """From a mapping of field names (unknown keys rejected), values checked."""
        names = {f.name for f in fields(cls)}
        bad = set(d) - names
        if bad:
            raise ValueError(f"unknown estimator parameter(s) {sorted(bad)}")
        kw = {}
        for k, v in d.items():
            if isinstance(v, (list, tuple)):
                v = tuple(float(x) for x in v)
            kw[k] = v
        cfg = cls(**kw)
        reason = cfg.check()
        if reason:
            raise ValueError(reason)
        return cfg

    def to_dict(self) -> dict[str, Any]:
        """Field -> value (lists for tuples), the ROS parameter form."""
        return {f.name: (list(getattr(self, f.name)) if isinstance(getattr(self, f.name), tuple) else getattr(self, f.name)) for f in fields(self)}  # noqa: E501

    def check(self) -> str | None:
        """A reason if the configuration is unusable, else None."""
        if self.mode not in MODES:
            return f"mode must be one of {MODES}, got {self.mode!r}"
        if self.triad_variant not in VARIANTS:
            return f"triad_variant must be one of {VARIANTS}"
        if self.mag_update not in MAG_UPDATES:
            return f"mag_update must be one of {MAG_UPDATES}"
        if self.reference_frame not in FRAMES:
            return f"reference_frame must be one of {FRAMES}"
        if self.alignment_samples < 0:
            return "alignment_samples must be >= 0"
        for name in ("p0", "q0", "r0", "eta_u", "eta_accel", "eta_mag"):
            v = getattr(self, name)
            if len(v) != 2:
                return f"{name} must be [a, b] (eye*a + ones*b)"
            a, b = v
            n = 5 if name == "r0" else (4 if name in ("p0", "q0") else 3)
            if not (math.isfinite(a) and math.isfinite(b)) or a <= 0.0 or a + n * b <= 0.0:
                return f"{name} = eye*a + ones*b must be positive definite (a > 0, a + {n}*b > 0), got {[a, b]}"
        for name in ("p_align", "accel_gate", "heading_std", "dt_nominal", "dt_max", "gyro_bias_max"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                return f"{name} must be finite and > 0, got {v}"
        for name in ("accel_soft", "accel_noise_tau", "mag_norm_gate", "mag_dip_gate", "gyro_bias_gain", "magnetic_declination"):
            v = getattr(self, name)
            if not math.isfinite(v) or (name != "magnetic_declination" and v < 0.0):
                return f"{name} must be finite and >= 0, got {v}"
        if self.gyro_bias_gain >= 1.0:
            return "gyro_bias_gain must be < 1"
        for name in ("gyro_std", "accel_std", "mag_std"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                return f"{name} must be finite and > 0, got {v}"
        for name in ("lever_arm_std", "gyro_delay", "gyro_delay_std", "accel_delay", "gyro_scale_std", "gyro_scale_state_std",
                     "gyro_bias_walk",
                     "gyro_bias_std0", "attitude_std0",
                     "accel_adapt_tau", "accel_chi2", "mag_chi2", "mag_trust_delay", "mag_reject_timeout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                return f"{name} must be finite and >= 0, got {v}"
        if len(self.imu_position) != 3 or not all(math.isfinite(x) for x in self.imu_position):
            return "imu_position must be 3 finite values (m)"
        if len(self.mag_bias) != 3 or not all(math.isfinite(x) for x in self.mag_bias):
            return "mag_bias must be 3 finite values (T)"
        return None


# Fields that can change while running without re-aligning (the rest need a reset).
LIVE_FIELDS = frozenset(
    {"mode", "q0", "r0", "eta_u", "eta_accel", "eta_mag", "gates", "accel_gate", "accel_soft", "mag_norm_gate",
     "mag_dip_gate", "accel_noise_tau", "heading_std", "use_s", "gyro_bias_online", "gyro_bias_gain", "gyro_bias_max", "dt_nominal",
     "dt_max", "mag_bias", "p_align", "gyro_std", "gyro_scale_std", "gyro_bias_walk", "accel_std", "accel_adapt_tau",
     "accel_chi2", "mag_std", "mag_update", "mag_chi2", "mag_trust_delay", "mag_reject_timeout", "accel_delay",
     "lever_arm_compensation", "lever_arm_wdot"}
)


def _finite3(v: Sequence[float] | None) -> tuple[float, float, float] | None:
    if v is None or len(v) != 3:
        return None
    a, b, c = v
    s = a + b + c
    if s - s != 0.0:  # NaN or inf in any component (or a sum overflowing to inf)
        return None
    if type(a) is float and type(b) is float and type(c) is float:
        return a, b, c
    return float(a), float(b), float(c)


class StepInfo:
    """What happened on the last sample.

    ``correction``: full | gravity_only | heading_only (eskf) | none | aligning; ``triad_q``: the
    TRIAD (or gravity-only) quaternion of the sample
    (the imu/rpy/raw debug output; in eskf mode computed only when read).
    """

    __slots__ = ("_lazy", "_triad_q", "correction", "event", "weight")

    def __init__(self, correction: str = "none") -> None:
        self.correction = correction
        self.weight = 1.0
        self.event = ""  # last input fault / gate event of this sample
        self._triad_q: np.ndarray | None = None
        self._lazy: tuple[Triad, tuple[float, float, float], tuple[float, float, float]] | None = None

    def clear(self) -> None:
        self.correction, self.weight, self.event, self._triad_q, self._lazy = "none", 1.0, "", None, None

    @property
    def triad_q(self) -> np.ndarray | None:
        if self._lazy is not None:
            tr, a, m = self._lazy
            self._lazy = None
            with contextlib.suppress(TriadError):
                self._triad_q = tr.update(a, m)
        return self._triad_q

    @triad_q.setter
    def triad_q(self, q: np.ndarray | None) -> None:
        self._triad_q, self._lazy = q, None

    def set_triad_lazy(self, tr: Triad, a: tuple[float, float, float], m: tuple[float, float, float]) -> None:
        self._triad_q, self._lazy = None, (tr, a, m)


class AttitudeEstimator:
    """Alignment + CEKF / gyro-only / TRIAD-only, with input checks and TRIAD gates."""

    def __init__(self, config: EstimatorConfig | None = None) -> None:
        self.config = config or EstimatorConfig()
        reason = self.config.check()
        if reason:
            raise ValueError(reason)
        self.counters: Counter[str] = Counter()
        self.last_reason: dict[str, str] = {}
        self.reset()

    # ---------------------------------------------------------------- setup
    def reset(self) -> None:
        """Forget everything and start a new alignment."""
        self.aligned = False
        self._sum = [np.zeros(3), np.zeros(3), np.zeros(3)]
        self._sum_na = [0.0, 0.0]  # sum |a|, sum |a|^2 (vibration variance of the window)
        self._n = 0
        self._nm = 0
        self.t_prev: float | None = None
        self.bias = [0.0, 0.0, 0.0]
        self.filter: CEKF | None = None
        self.eskf: ESKF | None = None
        self.triad: Triad | None = None
        self._buf: list[tuple[float, tuple[float, float, float], tuple[float, float, float], tuple[float, float, float] | None]] = []
        self._mag_ok_time = 0.0  # s the field has looked undisturbed (norm, dip)
        self._mag_rej_time = 0.0  # s of consecutive innovation rejections
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.P = np.eye(4) * self.config.p_align
        self.info = StepInfo(correction="aligning")
        self.samples = 0
        self.vib_var = 0.0  # (m/s^2)^2, EMA of (|a| - g)^2

    def reconfigure(self, changes: Mapping[str, Any]) -> bool:
        """Apply parameter changes; returns True if a re-alignment was needed (and started)."""
        kw = {k: (tuple(float(x) for x in v) if isinstance(v, (list, tuple)) else v) for k, v in changes.items()}
        new = replace(self.config, **kw)
        reason = new.check()
        if reason:
            raise ValueError(reason)
        old_mode = self.config.mode
        self.config = new
        if set(kw) - LIVE_FIELDS or (old_mode != new.mode and "eskf" in (old_mode, new.mode)):
            self.reset()
            return True
        if self.filter is not None:
            self._load_matrices(self.filter)
        if self.eskf is not None:
            self._load_eskf(self.eskf)
        return False

    def _load_eskf(self, f: ESKF) -> None:
        c = self.config
        f._q_dt = -1.0  # noise changed: rebuild the cached part of Q
        f.gyro_var = c.gyro_std**2
        f.gyro_scale_var = c.gyro_scale_std**2
        f.bias_walk_var = c.gyro_bias_walk**2 if c.gyro_bias_online else 0.0
        f.accel_var = c.accel_std**2
        f.accel_tau = c.accel_adapt_tau
        if c.accel_adapt_tau <= 0.0:
            f.accel_R = [f.accel_var] * 3
        f.accel_chi2 = c.accel_chi2 if c.gates else 0.0
        f.mag_var = c.mag_std**2
        f.accel_delay = c.accel_delay
        f.bias_max = c.gyro_bias_max
        f.use_lever = c.lever_arm_compensation
        f.use_wdot = c.lever_arm_wdot
        f.mag_vector = c.mag_update == "vector"
        f.field_gates = (c.mag_norm_gate, c.mag_dip_gate) if c.gates else None

    def _load_matrices(self, flt: CEKF) -> None:
        c = self.config
        flt.q0 = eye_plus_ones(4, *c.q0)
        flt.r0 = eye_plus_ones(5, *c.r0)
        flt.eta_u = eye_plus_ones(3, *c.eta_u)
        flt.eta_a = eye_plus_ones(3, *c.eta_accel)
        flt.eta_s[:3, :3] = flt.eta_a
        flt.eta_s[3:, 3:] = eye_plus_ones(3, *c.eta_mag)
        flt.heading_var = c.heading_std**2
        self._eta_a_diag = float(flt.eta_s[0, 0])
        flt.use_s = c.use_s

    def _count(self, event: str, reason: str = "") -> None:
        self.counters[event] += 1
        if reason:
            self.last_reason[event] = reason
        self.info.event = event

    def _references(self, g: np.ndarray, m: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference vectors (reference frame) from the window's mean specific force ``g`` and field ``m``.

        Sets g_norm, m_norm, dip_ref, mag_ref_ok and the TRIAD; returns (g_ref, m_ref) (unit) and
        the body field used (``m``, or a made-up one perpendicular to ``g`` without magnetometer).
        """
        c = self.config
        if m is None:  # no magnetometer during alignment: heading stays the gyro's (gravity-only forever)
            self._count("mag_reference_missing", "no valid imu/mag sample during alignment")
            m = np.cross(g, [0.0, 1.0, 0.0]) if abs(g[0]) > 0.9 * np.linalg.norm(g) else np.cross(g, [1.0, 0.0, 0.0])
            m = np.cross(m, g)
            self.mag_ref_ok = False
        else:
            self.mag_ref_ok = True
        self.g_norm = float(np.linalg.norm(g))
        self.m_norm = float(np.linalg.norm(m))
        gu, mu = g / self.g_norm, m / self.m_norm
        self.dip_ref = math.asin(max(-1.0, min(1.0, -float(gu @ mu))))  # down positive
        if c.reference_frame == "rig":
            g_ref, m_ref = gu, mu
        else:
            cd, d = math.cos(self.dip_ref), c.magnetic_declination
            g_ref = np.array([0.0, 0.0, 1.0])
            m_ref = np.array([cd * math.sin(d), cd * math.cos(d), -math.sin(self.dip_ref)])
        self.triad = Triad(g_ref, m_ref, c.triad_variant)
        return g_ref, m_ref, m

    def _finish_alignment(self) -> None:
        c = self.config
        if c.mode == "eskf":
            self._start_eskf()
            return
        n = max(self._n, 1)
        self.bias = (self._sum[0] / n).tolist()
        g = self._sum[1] / n
        m = self._sum[2] / self._nm if self._nm > 0 else None
        mean_na = self._sum_na[0] / n
        self.vib_var = max(0.0, self._sum_na[1] / n - mean_na * mean_na) if c.accel_noise_tau > 0.0 else 0.0
        _, _, m = self._references(g, m)
        assert self.triad is not None
        x0 = (1.0, 0.0, 0.0, 0.0) if c.reference_frame == "rig" else tuple(self.triad.update(g, m))
        flt = CEKF(self.triad, eye_plus_ones(4, *c.p0), np.eye(4), np.eye(5), np.eye(3), np.eye(3), np.eye(3), x0=x0)
        self._load_matrices(flt)
        self.filter = flt
        self.q = flt.x.copy()
        self.P = flt.P.copy()
        self.aligned = True

    def _static_prefix(self) -> int:
        """Length of the window's static start: until the 10-sample mean of the gyro leaves the mean of
        the first 10 samples by 5 standard errors (their own spread: vibration is not motion), minus 10."""
        G = np.array([b[1] for b in self._buf])
        n = len(G)
        if n < 20:
            return n
        sd = np.maximum(G[:10].std(axis=0), self.config.gyro_std)
        mu = G[:10].mean(axis=0)
        c = np.cumsum(G, axis=0)
        m10 = (c[10:] - c[:-10]) / 10.0  # mean of samples k-9..k, k = 10..n-1
        out = np.any(np.abs(m10 - mu) > 5.0 * sd / math.sqrt(10.0), axis=1)
        if not np.any(out):
            return n
        return max(int(np.argmax(out)) + 10 - 10, 0)

    def _start_eskf(self) -> None:
        """ESKF from the alignment window (static start: bias and references), then the rest of the window replayed."""
        c = self.config
        buf = self._buf
        ns = self._static_prefix()
        static = ns >= 10
        if not static:
            self._count("alignment_not_static", f"gyro moved after {ns} samples of the window: bias prior instead of its mean")
        use = buf[: max(ns, 1)]
        G = np.array([s[1] for s in use])
        A = np.array([s[2] for s in use])
        Ms = [s[3] for s in use if s[3] is not None]
        g = A.mean(axis=0)
        m = np.mean(Ms, axis=0) if Ms else None
        g_ref, m_ref, m = self._references(g, m)
        black = Triad(g_ref, m_ref, "black")  # gravity exact, the field only for the heading
        q0 = (1.0, 0.0, 0.0, 0.0) if c.reference_frame == "rig" else tuple(black.update(g, m))
        n = len(use)
        if static:  # the static start's mean rate is the bias, to its standard error (+ the walk over it)
            b0 = G.mean(axis=0).tolist()
            var_b = c.gyro_std**2 / n + c.gyro_bias_walk**2 * n * c.dt_nominal
        else:
            b0 = [0.0, 0.0, 0.0]
            var_b = c.gyro_bias_std0**2
        var_att = c.attitude_std0**2 + max(float(np.sum(A.var(axis=0))), 3.0 * c.accel_std**2) / (n * self.g_norm**2)
        lever = c.lever_arm_std > 0.0 and c.lever_arm_compensation
        delay = c.gyro_delay_std > 0.0
        scale = c.gyro_scale_state_std > 0.0
        nst = 6 + (3 if lever else 0) + (3 if scale else 0) + (1 if delay else 0)
        P0 = np.zeros((nst, nst))
        P0[0:3, 0:3] = np.eye(3) * var_att
        P0[3:6, 3:6] = np.eye(3) * (var_b if c.gyro_bias_online else 0.0)
        if lever:
            P0[6:9, 6:9] = np.eye(3) * c.lever_arm_std**2
        if scale:
            i = 9 if lever else 6
            P0[i:i + 3, i:i + 3] = np.eye(3) * c.gyro_scale_state_std**2
        if delay:
            P0[-1, -1] = c.gyro_delay_std**2
        f = ESKF(q0, b0, P0, g_ref, m_ref, self.g_norm, c.imu_position, c.gyro_delay, lever, delay, scale)
        f.m_norm, f.dip_ref = self.m_norm, self.dip_ref
        self._load_eskf(f)
        self.eskf = f
        self.bias = f.b  # the same list: the node's diagnostics see the filter's bias
        self._mag_ok_time = c.mag_trust_delay  # the alignment field is the reference: trusted
        self._mag_rej_time = 0.0
        self.q = np.array(f.q)
        self._P = None
        self.aligned = True
        for dt, gs, a_s, m_s in buf[max(ns, 1):]:  # the moving rest of the window, through the filter
            self._eskf_step(gs, a_s, m_s, dt)
        self._buf = []

    def _eskf_step(self, g: tuple[float, float, float], a: tuple[float, float, float] | None,
                   m: tuple[float, float, float] | None, dt: float) -> np.ndarray:
        c = self.config
        f = self.eskf
        assert f is not None
        f.predict(g, dt)
        if m is not None and not self.mag_ref_ok:
            m = None
        gate = c.mag_chi2 if c.gates and self._mag_rej_time < c.mag_reject_timeout else 0.0
        try:
            res_a, res_m = f.correct(a, m, dt, gate, self._mag_ok_time >= c.mag_trust_delay)
        except np.linalg.LinAlgError as e:
            self._count("correction_failed", str(e))
            res_a = res_m = ""
        cnt = self.counters
        info = self.info
        if res_a == "ok":  # same names as the cekf mode's corrections
            if res_m == "ok":
                info.correction = "full"
                cnt["full"] += 1
            else:
                info.correction = "gravity_only"
                cnt["gravity_only"] += 1
        elif res_m == "ok":
            info.correction = "heading_only"
            cnt["heading_only"] += 1
        if res_a == "rejected":
            self._count("accel_rejected", f"innovation chi2 {f.chi2_accel:.1f} > {c.accel_chi2}")
        if res_m:
            if res_m == "gated":
                self._mag_ok_time = 0.0
                en, ed = f.field_err
                self._count("mag_gated", f"|m| {100 * en:.1f} % from the reference, dip off by {math.degrees(ed):.2f} deg")
            else:
                self._mag_ok_time += dt
                if res_m == "ok":
                    if gate == 0.0 and c.gates:
                        self._count("mag_reject_timeout",
                                    f"field undisturbed, innovation rejected for {self._mag_rej_time:.1f} s: accepted")
                    self._mag_rej_time = 0.0
                elif res_m == "rejected":
                    self._mag_rej_time += dt
                    self._count("mag_rejected", f"heading innovation chi2 {f.chi2_mag:.1f} > {gate}")
                else:
                    cnt["mag_settling"] += 1
        if a is not None and m is not None:
            info._lazy = (self.triad, a, m)  # type: ignore[assignment]
        self.q = np.array(f.q)
        self._P = None  # computed when read (the output covariance, not needed by the filter)
        return self.q

    @property
    def P(self) -> np.ndarray:
        """4x4 covariance of the published quaternion (quaternion units^2)."""
        if self._P is None:
            assert self.eskf is not None
            self._P = self.eskf.quaternion_covariance()
        return self._P

    @P.setter
    def P(self, value: np.ndarray) -> None:
        self._P = value

    # ---------------------------------------------------------------- one sample
    def step(self, t: float, gyro: Sequence[float], accel: Sequence[float] | None, mag: Sequence[float] | None) -> np.ndarray:
        """Process one sample at time ``t`` (s); returns the attitude quaternion (wxyz)."""
        c = self.config
        info = self.info
        info.correction, info.weight, info.event, info._triad_q, info._lazy = "none", 1.0, "", None, None
        self.samples += 1
        g = _finite3(gyro)
        a = _finite3(accel)
        if a is not None and a[0] * a[0] + a[1] * a[1] + a[2] * a[2] < 1e-12:
            a = None
            self._count("accel_invalid", "zero-norm accelerometer vector")
        elif a is None:
            self._count("accel_invalid", "missing or non-finite accelerometer vector")
        m = None
        if mag is None:
            self._count("mag_missing", "no imu/mag sample with this stamp")
        else:
            m = _finite3(mag)
            if m is None:
                self._count("mag_invalid", "non-finite magnetometer vector")
            else:
                b = c.mag_bias
                if b[0] or b[1] or b[2]:
                    m = (m[0] - b[0], m[1] - b[1], m[2] - b[2])
                if m[0] * m[0] + m[1] * m[1] + m[2] * m[2] < 1e-24:
                    m = None
                    self._count("mag_invalid", "zero-norm magnetometer vector")
        if g is None:
            self._count("gyro_invalid", "missing or non-finite gyro vector: sample skipped")
            return self.q
        dt = c.dt_nominal if self.t_prev is None else t - self.t_prev
        if not (0.0 < dt <= c.dt_max):
            if self.t_prev is not None:
                self._count("dt_invalid", f"stamp step {dt:.6g} s outside (0, {c.dt_max}]: used dt_nominal")
            dt = c.dt_nominal
        self.t_prev = t

        if not self.aligned:
            if a is not None and c.mode == "eskf":
                self._n += 1
                self._buf.append((dt, g, a, m))
                if c.reference_frame == "enu":  # running means for the output while aligning
                    self._sum[1] += a
                    if m is not None:
                        self._nm += 1
                        self._sum[2] += m
                elif m is not None:
                    self._nm += 1
            elif a is not None:
                self._n += 1
                self._sum[0] += g
                self._sum[1] += a
                na2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
                self._sum_na[0] += math.sqrt(na2)
                self._sum_na[1] += na2
                if m is not None:
                    self._nm += 1
                    self._sum[2] += m
            self.info.correction = "aligning"
            if self._n >= max(c.alignment_samples, 1):
                self._finish_alignment()
            elif c.reference_frame == "enu" and self._nm > 0 and self._n > 0:
                with contextlib.suppress(TriadError):  # current best in ENU: TRIAD of the running means
                    self.q = _enu_triad(self._sum[1] / self._n, self._sum[2] / self._nm, c)
            return self.q

        if c.mode == "eskf":
            return self._eskf_step(g, a, m, dt)
        b = self.bias
        u = (g[0] - b[0], g[1] - b[1], g[2] - b[2])
        flt = self.filter
        assert flt is not None and self.triad is not None
        if c.mode == "triad_only":
            return self._triad_only(a, m)
        flt.predict(u, dt)
        if c.mode == "cekf" and a is not None:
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
        elif c.mode == "gyro_only" and a is not None and m is not None:
            with contextlib.suppress(TriadError):
                self.info.triad_q = self.triad.update(a, m)
        self.q = flt.x
        self.P = flt.P
        return self.q

    def _gate(self, a: tuple[float, float, float], m: tuple[float, float, float] | None) -> tuple[float, tuple[float, float, float] | None]:
        """R weight (0: reject) and the magnetometer vector to use (None: gravity-only)."""
        c = self.config
        na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        weight = 1.0
        sig_tilt = 0.0
        if c.accel_noise_tau > 0.0:  # vibration: (|a| - g)^2 estimates the per-axis accel noise variance
            k = min(1.0, c.dt_nominal / c.accel_noise_tau)
            d = na - self.g_norm
            self.vib_var += k * (d * d - self.vib_var)
            flt = self.filter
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

    def _triad_only(self, a: tuple[float, float, float] | None, m: tuple[float, float, float] | None) -> np.ndarray:
        flt = self.filter
        assert flt is not None
        if a is None:
            return self.q
        try:
            weight, m_use = self._gate(a, m) if self.config.gates else (1.0, m)
            if weight <= 0.0:
                return self.q
            flt.x = self.q
            flt.Fu = np.zeros((4, 3))
            y, R, _, kind = flt.comparison(a, m_use, max(weight, 1.0))
        except TriadError as e:
            self._count("triad_failed", str(e))
            return self.q
        self.q = y[:4] / np.linalg.norm(y[:4])
        self.P = R[:4, :4]
        self.info.correction = kind
        self.info.triad_q = self.q
        self.counters[kind] += 1
        return self.q


def _enu_triad(g: np.ndarray, m: np.ndarray, c: EstimatorConfig) -> np.ndarray:
    gu, mu = g / np.linalg.norm(g), m / np.linalg.norm(m)
    dip = math.asin(max(-1.0, min(1.0, -float(gu @ mu))))
    cd, d = math.cos(dip), c.magnetic_declination
    tr = Triad([0.0, 0.0, 1.0], [cd * math.sin(d), cd * math.cos(d), -math.sin(dip)], c.triad_variant)
    return tr.update(g, m)


def orientation_covariance(q: np.ndarray, P: np.ndarray) -> np.ndarray:
    """3x3 small-angle covariance (rad^2, body axes) of P: theta = 2 vec(q^-1 dq)."""
    w, x, y, z = q
    # d theta / d q = 2 * rows 1..3 of the left-product matrix of conj(q)
    J = 2.0 * np.array([[-x, w, z, -y], [-y, -z, w, x], [-z, y, -x, w]])
    C = J @ P @ J.T
    return 0.5 * (C + C.T)


__all__ = ["FRAMES", "LIVE_FIELDS", "MODES", "AttitudeEstimator", "EstimatorConfig", "StepInfo", "orientation_covariance", "rotate_to_body"]


NODE_ONLY_PARAMS = frozenset({"mag_wait", "diagnostics_period", "frame_id"})


def load_profile(path: str) -> EstimatorConfig:
    """EstimatorConfig from a ``/**: ros__parameters:`` YAML file (node-only keys ignored)."""
    import yaml

    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f) or {}
    block = next(iter(data.values())) if data else {}
    values = dict(block.get("ros__parameters", {}))
    return EstimatorConfig.from_dict({k: v for k, v in values.items() if k not in NODE_ONLY_PARAMS})
