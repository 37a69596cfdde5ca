"""``estimator.type: eskf`` (default, issue 14): the error-state filter of heli_estimator.eskf as an Estimator.

Gyro-bias, lever-arm and gyro-delay states, adaptive accelerometer noise, chi-square gates,
heading-only magnetometer with disturbance detection (norm, dip, innovation). The alignment window
is cut at its static start (bias and references from it), the rest replayed through the filter.
Config block ``eskf.*`` (:class:`EskfConfig`); README.md "eskf: the filter".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from heli_estimator import joint_aiding
from heli_estimator.base import ConfigBlock, EstimatorBase, Vec3, check_values
from heli_estimator.eskf import ESKF
from heli_estimator.triad import Triad
from heli_msgs_py import quaternion as quat

MAG_UPDATES = ("heading", "vector")


@dataclass
class EskfConfig(ConfigBlock):
    """Parameters ``eskf.<field>`` of cekf_node."""

    gates: bool = True  # chi-square innovation gates and the field norm / dip gates
    mag_norm_gate: float = 0.05  # | |m|/|m_ref| - 1 | above this: no heading correction
    mag_dip_gate: float = 0.035  # rad, |dip - dip_ref| above this (+ 3 tilt sigma): no heading correction
    gyro_bias_online: bool = True  # gyro-bias states (False: the alignment's bias, fixed)
    gyro_bias_max: float = 0.05  # rad/s, clamp of the bias states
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
    mag_dip: float = 0.0  # rad, the earth field's inclination (NED: down positive), with mag_dip_std > 0 and not mag_dip_from_window
    mag_dip_from_window: bool = True  # with mag_dip_std > 0: the dip row against the alignment window's dip, not mag_dip
    mag_dip_norm_scale: float = 3.0  # rad: the dip row's std + this x the field's relative norm error (in quadrature)
    mag_dip_std: float = 0.01  # rad, noise of the dip row (0: the dip is learnt in the alignment, never corrects the tilt)
    # the window's dip row acts only where its evidence is good (issue 27): a quiet window, a vibrating
    # accelerometer, a board at rest (0: that gate off)
    mag_dip_window_std_max: float = 0.005  # rad: no window dip row if the window's dip standard error is above this
    mag_dip_min_accel_std: float = 0.2  # m/s^2: only while the adaptive accel noise (rms over the axes) is above this
    mag_dip_still_rate: float = 0.1  # rad/s: only while the 0.2 s mean bias-corrected rate is below this
    mag_dip_still_time: float = 1.0  # s: ... and has been for this long
    mag_trust_delay: float = 0.5  # s of an undisturbed field (norm, dip) before the heading is corrected again
    mag_reject_timeout: float = 10.0  # s of innovation-only rejections with an undisturbed field: accept again
    accel_noise_from_window: bool = False  # the adaptive accel noise starts at the window's variance (else the first innovation^2)
    level_reference: bool = False  # rig frame: z along gravity (initial tilt measured, then averaged), not the window's mean vertical

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "mag_norm_gate": (0.0, 10.0),
        "mag_dip_gate": (0.0, math.pi),  # rad
        "gyro_bias_max": (1e-6, 10.0),  # rad/s
        "imu_position": (-0.5, 0.5),  # m per axis from the pivot (the rig's stage is 15 cm across)
        "lever_arm_std": (0.0, 0.5),  # m
        "gyro_delay": (0.0, 0.1),  # s (5 samples)
        "gyro_delay_std": (0.0, 0.05),  # s
        "accel_delay": (0.0, 0.1),  # s
        "gyro_std": (1e-6, 1.0),  # rad/s per sample
        "gyro_scale_std": (0.0, 0.5),
        "gyro_scale_state_std": (0.0, 0.5),
        "gyro_bias_walk": (0.0, 0.1),  # rad/s/sqrt(s)
        "gyro_bias_std0": (0.0, 1.0),  # rad/s
        "attitude_std0": (0.0, 1.0),  # rad
        "accel_std": (1e-6, 100.0),  # m/s^2 per axis
        "accel_adapt_tau": (0.0, 1000.0),  # s
        "accel_chi2": (0.0, 1e6),
        "mag_std": (1e-12, 1e-4),  # T per axis
        "mag_chi2": (0.0, 1e6),
        "mag_dip": (-math.pi / 2, math.pi / 2),  # rad
        "mag_dip_std": (0.0, 1.0),  # rad
        "mag_dip_norm_scale": (0.0, 100.0),  # rad per relative norm error
        "mag_dip_window_std_max": (0.0, 1.0),  # rad
        "mag_dip_min_accel_std": (0.0, 100.0),  # m/s^2
        "mag_dip_still_rate": (0.0, 10.0),  # rad/s
        "mag_dip_still_time": (0.0, 60.0),  # s
        "mag_trust_delay": (0.0, 60.0),  # s
        "mag_reject_timeout": (0.0, 3600.0),  # s
    }
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"mag_update": MAG_UPDATES}
    LIVE: ClassVar[frozenset[str]] = frozenset(
        {"gates", "mag_norm_gate", "mag_dip_gate", "gyro_bias_online", "gyro_bias_max", "gyro_std", "gyro_scale_std",
         "gyro_bias_walk", "accel_std", "accel_adapt_tau", "accel_chi2", "mag_std", "mag_update", "mag_chi2",
         "mag_trust_delay", "mag_reject_timeout", "accel_delay", "lever_arm_compensation", "lever_arm_wdot"}
    )

    def _check(self) -> str | None:
        if len(self.imu_position) != 3 or not all(math.isfinite(x) for x in self.imu_position):
            return "imu_position must be 3 finite values (m)"
        return check_values(
            self, positive=("gyro_bias_max", "gyro_std", "accel_std", "mag_std"),
            nonneg=("mag_norm_gate", "mag_dip_gate", "lever_arm_std", "gyro_delay", "gyro_delay_std", "accel_delay",
                    "gyro_scale_std", "gyro_scale_state_std", "gyro_bias_walk", "gyro_bias_std0", "attitude_std0",
                    "accel_adapt_tau", "accel_chi2", "mag_chi2", "mag_dip_std", "mag_dip_norm_scale", "mag_dip_window_std_max",
                    "mag_dip_min_accel_std", "mag_dip_still_rate", "mag_dip_still_time", "mag_trust_delay",
                    "mag_reject_timeout"))


def level_references(g: np.ndarray, m: np.ndarray) -> tuple[tuple[float, float, float, float], np.ndarray, np.ndarray]:
    """The rig frame as z up along gravity, x = the initial heading (``eskf.level_reference``): the
    initial attitude is the tilt of the window's mean specific force ``g`` (yaw 0), the reference
    vertical (0, 0, 1) exactly and the reference field the window's mean ``m`` rotated by it. The filter
    then averages the window's noise away instead of keeping it as the frame's vertical (issue 27)."""
    roll = math.atan2(float(g[1]), float(g[2]))
    pitch = math.atan2(-float(g[0]), math.hypot(float(g[1]), float(g[2])))
    q0 = quat.from_euler_zyx(roll, pitch, 0.0)
    m_ref = quat.rotate(q0, np.asarray(m, dtype=float) / float(np.linalg.norm(m)))
    return tuple(float(x) for x in q0), np.array([0.0, 0.0, 1.0]), m_ref  # type: ignore[return-value]


class EskfEstimator(EstimatorBase):
    """heli_estimator.eskf.ESKF behind the Estimator role (the filter object: ``self.eskf``)."""

    joint_up: tuple[float, float, float] | None = None  # the next sample's joint tilt (heli_estimator.joint_aiding), set by the owner
    joint_std: float = joint_aiding.TILT_STD  # rad
    joint_chi2: float = joint_aiding.CHI2_GATE
    joint_ref_filter: object = None  # the filter whose reference vertical the joints set (a new alignment: again)
    joint_window: tuple = ()  # (first window sample index, sum of the joint up vectors, n) of the alignment window
    joint_rot: object = None  # the next sample's board rotation from all three joints (np 3x3, yaw pot present), set by the owner
    joint_yaw_std: float = joint_aiding.YAW_STD  # rad
    joint_yaw_chi2: float = joint_aiding.YAW_CHI2_GATE
    joint_rot_window: tuple = ()  # (sum of the window's joint board rotations, n)
    joint_rot_ref: object = None  # R_0: the filter's frame in the gimbal's base frame (None: tilt only)
    type_name: ClassVar[str] = "eskf"
    config: EskfConfig

    @classmethod
    def default_config(cls) -> EskfConfig:
        return EskfConfig()

    def _reset_filter(self) -> None:
        self.eskf: ESKF | None = None
        self.joint_window = ()  # a new alignment: its own joints (heli_estimator.joint_aiding)
        self.joint_rot_window = ()
        self._buf: list[tuple[float, Vec3, Vec3, Vec3 | None]] = []
        self._mag_ok_time = 0.0  # s the field has looked undisturbed (norm, dip)
        self._mag_rej_time = 0.0  # s of consecutive innovation rejections
        self._dip_window = False  # the window's dip row is on (eskf.mag_dip_from_window, a quiet window)

    def _load(self) -> None:
        f = self.eskf
        if f is None:
            return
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
        f.dip_norm_k = c.mag_dip_norm_scale
        if self._dip_window:  # the window's dip row acts only where its evidence is good (ESKF.dip_gate)
            f.dip_gate = (3.0 * c.mag_dip_min_accel_std**2, c.mag_dip_still_rate**2, c.mag_dip_still_time)
            f.rest_rate2 = f.dip_gate[1]

    def _align_sample(self, g: Vec3, a: Vec3, m: Vec3 | None, dt: float) -> None:
        self._n += 1
        self._buf.append((dt, g, a, m))
        if self.joint_up is not None:  # joint aiding: the window's joint vertical (heli_estimator.joint_aiding)
            joint_aiding.capture(self, self._n)
        if self.common.reference_frame == "enu":  # running means for the output while aligning
            self._sum[1] += a
            if m is not None:
                self._nm += 1
                self._sum[2] += m
        elif m is not None:
            self._nm += 1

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
        return max(int(np.argmax(out)), 0)

    def _finish_alignment(self) -> None:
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
        q0 = (1.0, 0.0, 0.0, 0.0) if self.common.reference_frame == "rig" else tuple(black.update(g, m))
        if self.common.reference_frame == "rig" and c.level_reference:
            q0, g_ref, m_ref = level_references(g, m)
            self.triad = Triad(g_ref, m_ref, self.common.triad_variant)
        n = len(use)
        if static:  # the static start's mean rate is the bias, to its standard error (+ the walk over it)
            b0 = G.mean(axis=0).tolist()
            var_b = c.gyro_std**2 / n + c.gyro_bias_walk**2 * n * self.common.dt_nominal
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
        self._dip_window = False
        if c.mag_dip_std > 0.0 and c.mag_dip_from_window:  # the window's dip as a second vertical in other poses
            # ... as good as the window's vertical and field: their standard errors (a window under vibration
            # has a dip off by its noise for good: no reference then)
            var_dip = max(float(np.sum(A.var(axis=0))), 3.0 * c.accel_std**2) / (n * self.g_norm**2)
            if Ms:
                var_dip += max(float(np.sum(np.var(Ms, axis=0))), 3.0 * c.mag_std**2) / (len(Ms) * self.m_norm**2)
            if c.mag_dip_window_std_max <= 0.0 or var_dip <= c.mag_dip_window_std_max**2:
                f.dip_var = c.mag_dip_std**2
                self._dip_window = True
        elif c.mag_dip_std > 0.0 and not c.mag_dip_from_window:  # the field's dip known: a reference of its own
            f.dip_ref = c.mag_dip
            f.dip_var = c.mag_dip_std**2
            up, e1 = np.array(f.up), np.array(f.e1)  # (the vector update's reference field too)
            f.m_ref = tuple((math.cos(c.mag_dip) * e1 - math.sin(c.mag_dip) * up).tolist())
        self.eskf = f
        self._load()
        if c.accel_noise_from_window and n >= 10 and c.accel_adapt_tau > 0.0:
            # the adaptive R starts at the window's measured vibration (per-axis variance of the static
            # start), not at the first innovation squared (one chi-square draw: often near 0 under
            # vibration, which trusts the next samples far too much)
            f.nu2 = [float(v) for v in A.var(axis=0)]
            f._nu2_init = True
            f.accel_R = [max(v, f.accel_var) for v in f.nu2]
        self.bias = f.b  # the same list: the node's diagnostics see the filter's bias
        self._mag_ok_time = c.mag_trust_delay  # the alignment field is the reference: trusted
        self._mag_rej_time = 0.0
        self.q = np.array(f.q)
        self._P = None
        self.aligned = True
        for dt, gs, a_s, m_s in buf[max(ns, 1):]:  # the moving rest of the window, through the filter
            self._update(gs, a_s, m_s, dt)
        self._buf = []

    def _update(self, g: Vec3, a: Vec3 | None, m: Vec3 | None, dt: float) -> None:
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
        if res_a == "ok":  # same names as the cekf's corrections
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
        if self.joint_up is not None and not self._buf:  # joint aiding (issue 23): a measurement handed in, not the window's replay
            joint_aiding.apply(self, self.joint_up)
            self.joint_up = None
        self.q = np.array(f.q)
        self._P = None  # computed when read (the output covariance, not needed by the filter)

    def _covariance(self) -> np.ndarray:
        assert self.eskf is not None
        return self.eskf.quaternion_covariance()
