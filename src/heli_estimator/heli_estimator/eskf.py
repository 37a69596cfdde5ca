"""Error-state (multiplicative) Kalman filter: attitude, gyro bias, lever arm, gyro delay.

Nominal state: ``q`` (wxyz, body FLU -> reference), gyro bias ``b`` (rad/s), optionally the
IMU offset from the pivot ``r`` (m, body), per-axis gyro scale errors ``s`` and the gyro
sample's delay ``tau`` (s). Error state ``dx = [dtheta, db, (dr), (ds), (dtau)]`` (6 to 13)
with ``q_true = q * Exp(dtheta)`` (body-frame attitude error), ``b_true = b + db``, etc.
P is the covariance of ``dx``.

Time alignment: the gyro sample stamped t_k is the rate at ``t_k - tau`` (an interval mean:
tau = dt/2; an instantaneous sample: 0; the ITG-3200's DLPF: ~5 ms), the accelerometer
sample the specific force at ``t_k - accel_delay`` (its output filter). With ``w' `` the
three-point backward derivative of the raw gyro (the bias cancels), the rate over the
interval [t_k - dt, t_k] is ``w_int = w_m - b + (tau - dt/2) w'`` and at the accelerometer's
instant ``w_a = w_m - b + (tau - accel_delay) w'``, each times ``(1 + s)`` per axis.

Propagation (``phi = w_int dt``)::

    q <- q * Exp(phi)
    dtheta' = Exp(phi)^T dtheta + J_r(phi) dt (-(1+s) db + u ds + (1+s) w' dtau - n_g),  u = w_int / (1+s)
    P <- Phi P Phi^T + Q,   Q_thth = s_g^2 dt^2 I + k_s^2 diag(phi_i^2),   Q_bb = s_bw^2 dt I

(``k_s``: per-axis gyro scale uncertainty, a rate-proportional angle noise).

Accelerometer (a body pivoting about a fixed point, IMU at ``r``)::

    a_m = Exp(w_a T_a) g_b + w' x r + w_a x (w_a x r) + n_a,   g_b = g_norm R(q)^T up_ref
    H   = [[g_b]x, -C, A, C w'],   A = [w']x + [w_a]x^2,   C = d(w x (w x r))/dw = w r^T + (w.r) I - 2 r w^T

(``T_a`` = accel_delay, its small term left out of H). The noise R is the sensor's plus an
adaptive part from the innovations themselves (EMA of ``nu_i^2`` minus ``(H P H^T)_ii``,
covariance matching): vibration the accelerometer shows raises R, so it averages out instead
of tilting the estimate or feeding the bias. A chi-square test rejects outliers (the EMA
still sees them: a lasting change of the noise is followed, not locked out).

Heading (magnetometer): ``m_n = R m_b`` in the reference frame, its heading
``psi = atan2(m_n.e2, m_n.e1)`` about ``up_ref`` from the reference field's horizontal
direction ``e1``; measurement ``psi = 0``. Only the rotation about the vertical is
corrected: ``H = [up_b^T, 0...]``; the tilt coupling of ``dpsi/dtheta`` (``-z h/|h|^2`` in
the reference frame) enters the noise instead, so the magnetometer never tilts the
estimate. The ``vector`` variant (ablation) uses ``nu = m_b - R^T m_ref``, ``[m_pred]x``.

Dip (optional, the field's inclination known, e.g. from a field model): ``dip = asin(-up_b . m_hat)``
against the known one, ``H = -(m_hat x up_b)^T / cos(dip)``: a second vertical reference, independent
of the accelerometer's calibration (which alone sets the tilt at rest: an offset of ``da`` perpendicular
to g moves it by ``da / g`` whatever the gains). Against the alignment window's dip (the owner's default) it
acts only through ``dip_gate``: while the adaptive accel R is high and the board has been at rest (a rate EMA
run in :meth:`predict`).

Accel and heading rows are one update: one Cholesky solve (LAPACK ``dposv``) of
``S = H P H^T + R``; the chi-square values come from the same factor (its leading 3x3 block
is the Cholesky factor of the accel block). ``P <- P - K H P``, symmetrised.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.linalg.lapack import dposv as _posv

Vec = tuple[float, float, float]
Quat = tuple[float, float, float, float]
SMALL_ANGLE = 1e-3  # rad: series below this in Exp / J_r coefficients
SYMMETRISE_EVERY = 8  # corrections between symmetrisations of P
DIP_CHI2_EXTRA = 3.0  # the heading gate + this with the dip row: 2 dof (99.9 %: 13.8 against 10.8)
REGRESSOR_DEADZONE = 3.0  # x rms of the high-frequency w': below it the lever-arm / delay states see no motion



# J of quaternion_covariance as a linear map of q = (w, x, y, z): J.flat = _QCOV_J q (one small
# matrix product instead of building J from 12 floats: ~2 us less per update)
_QCOV_J = 0.5 * np.array([
    [0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, -1],
    [1, 0, 0, 0], [0, 0, 0, -1], [0, 0, 1, 0],
    [0, 0, 0, 1], [1, 0, 0, 0], [0, -1, 0, 0],
    [0, 0, -1, 0], [0, 1, 0, 0], [1, 0, 0, 0],
], dtype=float)

def _clamp3(v: list[float], dx: list[float], i: int, lim: float) -> list[float]:
    """``v`` (3, in place) += dx[i:i+3], each clamped to [-lim, lim]; returns ``v``."""
    a, b, c = v[0] + dx[i], v[1] + dx[i + 1], v[2] + dx[i + 2]
    v[0] = lim if a > lim else (-lim if a < -lim else a)
    v[1] = lim if b > lim else (-lim if b < -lim else b)
    v[2] = lim if c > lim else (-lim if c < -lim else c)
    return v


def _times_exp(q: Quat, ex: float, ey: float, ez: float, hc: float) -> Quat:
    """q * (hc, ex, ey, ez), renormalised: q * Exp(phi) with ``e = sin(|phi|/2) phi/|phi|``, ``hc = cos(|phi|/2)``."""
    qw, qx, qy, qz = q
    q0 = qw * hc - qx * ex - qy * ey - qz * ez
    q1 = qw * ex + qx * hc + qy * ez - qz * ey
    q2 = qw * ey - qx * ez + qy * hc + qz * ex
    q3 = qw * ez + qx * ey - qy * ex + qz * hc
    nq = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return (q0 * nq, q1 * nq, q2 * nq, q3 * nq)


def _cross(a: Sequence[float], b: Sequence[float]) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def quat_mul(p: Sequence[float], q: Sequence[float]) -> Quat:
    """Hamilton product p * q (wxyz)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def exp_quat(phi: Sequence[float]) -> Quat:
    """Exp(phi): the unit quaternion of the rotation vector ``phi`` (rad)."""
    th = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    if th < SMALL_ANGLE:
        s = 0.5 - th * th / 48.0
        c = 1.0 - th * th / 8.0
    else:
        s = math.sin(0.5 * th) / th
        c = math.cos(0.5 * th)
    return (c, s * phi[0], s * phi[1], s * phi[2])


def log_quat(q: Sequence[float]) -> Vec:
    """Rotation vector of a unit quaternion (inverse of :func:`exp_quat`, shortest)."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 * math.atan2(s, w) / s if s > 1e-12 else 2.0
    return (k * x, k * y, k * z)


def rotate(q: Sequence[float], v: Sequence[float]) -> Vec:
    """R(q) v (body -> reference) for a unit q."""
    w, x, y, z = q
    tx, ty, tz = 2.0 * (y * v[2] - z * v[1]), 2.0 * (z * v[0] - x * v[2]), 2.0 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + y * tz - z * ty, v[1] + w * ty + z * tx - x * tz, v[2] + w * tz + x * ty - y * tx)


def rotate_inv(q: Sequence[float], v: Sequence[float]) -> Vec:
    """R(q)^T v (reference -> body) for a unit q."""
    return rotate((q[0], -q[1], -q[2], -q[3]), v)


def exp_coefficients(th: float) -> tuple[float, float, float]:
    """(sin th/th, (1-cos th)/th^2, (th - sin th)/th^3), series near 0."""
    if th < SMALL_ANGLE:
        t2 = th * th
        return 1.0 - t2 / 6.0, 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    s, c = math.sin(th), math.cos(th)
    return s / th, (1.0 - c) / (th * th), (th - s) / (th * th * th)


def rodrigues(phi: Sequence[float], k1: float, k2: float) -> tuple[tuple[float, ...], ...]:
    """I + k1 [phi]x + k2 [phi]x^2 as nested tuples ([phi]x^2 = phi phi^T - |phi|^2 I)."""
    x, y, z = phi
    n2 = x * x + y * y + z * z
    return (
        (1.0 + k2 * (x * x - n2), -k1 * z + k2 * x * y, k1 * y + k2 * x * z),
        (k1 * z + k2 * x * y, 1.0 + k2 * (y * y - n2), -k1 * x + k2 * y * z),
        (-k1 * y + k2 * x * z, k1 * x + k2 * y * z, 1.0 + k2 * (z * z - n2)),
    )


def rot_matrix_t(phi: Sequence[float]) -> np.ndarray:
    """Exp(phi)^T (3x3): I - a [phi]x + b [phi]x^2."""
    a, b, _ = exp_coefficients(math.sqrt(_dot(phi, phi)))
    return np.array(rodrigues(phi, -a, b))


def jac_right(phi: Sequence[float]) -> np.ndarray:
    """Right Jacobian of SO(3), J_r(phi) = I - b [phi]x + c [phi]x^2 (3x3)."""
    _, b, c = exp_coefficients(math.sqrt(_dot(phi, phi)))
    return np.array(rodrigues(phi, -b, c))


def lever_acceleration(w: Sequence[float], wd: Sequence[float], r: Sequence[float]) -> Vec:
    """``w' x r + w x (w x r)`` (m/s^2): specific force of a point at ``r`` from a fixed pivot."""
    a = _cross(wd, r)
    c = _cross(w, _cross(w, r))
    return (a[0] + c[0], a[1] + c[1], a[2] + c[2])


def lever_jacobians(w: Sequence[float], wd: Sequence[float], r: Sequence[float]) -> tuple[tuple, tuple]:
    """A = d/dr = [w']x + [w]x^2 and C = d/dw = w r^T + (w.r) I - 2 r w^T of :func:`lever_acceleration`."""
    x, y, z = w
    p, q, s = wd
    n2 = x * x + y * y + z * z
    A = ((x * x - n2, -s + x * y, q + x * z), (s + x * y, y * y - n2, -p + y * z), (-q + x * z, p + y * z, z * z - n2))
    r0, r1, r2 = r
    d = x * r0 + y * r1 + z * r2
    C = (
        (d - x * r0, x * r1 - 2.0 * r0 * y, x * r2 - 2.0 * r0 * z),
        (y * r0 - 2.0 * r1 * x, d - y * r1, y * r2 - 2.0 * r1 * z),
        (z * r0 - 2.0 * r2 * x, z * r1 - 2.0 * r2 * y, d - z * r2),
    )
    return A, C


def accel_prediction(q: Sequence[float], w_a: Sequence[float], wd: Sequence[float], r: Sequence[float], up: Sequence[float],
                     g_norm: float, accel_delay: float = 0.0) -> Vec:
    """Predicted accelerometer sample: ``Exp(w_a T_a) g_b + lever_acceleration(w_a, w', r)``."""
    g_b = rotate_inv(q, up)
    g_b = (g_norm * g_b[0], g_norm * g_b[1], g_norm * g_b[2])
    if accel_delay > 0.0:
        c = _cross(w_a, g_b)
        g_b = (g_b[0] + accel_delay * c[0], g_b[1] + accel_delay * c[1], g_b[2] + accel_delay * c[2])
    lev = lever_acceleration(w_a, wd, r)
    return (g_b[0] + lev[0], g_b[1] + lev[1], g_b[2] + lev[2])


def heading(q: Sequence[float], m_b: Sequence[float], up: Sequence[float], e1: Sequence[float], e2: Sequence[float]) -> float:
    """Heading (rad) of the body field ``m_b`` rotated into the reference frame, about ``up`` from ``e1``."""
    m_n = rotate(q, m_b)
    return math.atan2(_dot(m_n, e2), _dot(m_n, e1))


SG7 = (7.0 / 28.0, -2.0 / 28.0, -7.0 / 28.0, -8.0 / 28.0, -5.0 / 28.0, 2.0 / 28.0, 13.0 / 28.0)  # x 1/dt


def smooth_derivative(ws: Sequence[Sequence[float]], dt: float) -> Vec:
    """Savitzky-Golay derivative (7 samples, quadratic, at the last one, step ``dt``): within 5 % up to
    1 Hz, 17 % / 6 deg lag at 2 Hz, and 0.1-0.2 of an aliased 13-25 Hz vibration (the 3-point: 1.3-1.5)."""
    x = y = z = 0.0
    for c, w in zip(SG7, ws, strict=True):
        x += c * w[0]
        y += c * w[1]
        z += c * w[2]
    return (x / dt, y / dt, z / dt)


def gyro_derivative(hist: Sequence[tuple[float, Sequence[float]]]) -> Vec:
    """Three-point backward derivative at the last of (t, w) samples (non-uniform steps); two: difference."""
    if len(hist) >= 3:
        (t0, f0), (t1, f1), (t2, f2) = hist[-3:]
        h1, h2 = t1 - t0, t2 - t1
        c0, c1, c2 = h2 / (h1 * (h1 + h2)), -(h1 + h2) / (h1 * h2), (h1 + 2.0 * h2) / (h2 * (h1 + h2))
        return (c0 * f0[0] + c1 * f1[0] + c2 * f2[0], c0 * f0[1] + c1 * f1[1] + c2 * f2[1], c0 * f0[2] + c1 * f1[2] + c2 * f2[2])
    if len(hist) == 2:
        (t0, f0), (t1, f1) = hist
        h = t1 - t0
        return ((f1[0] - f0[0]) / h, (f1[1] - f0[1]) / h, (f1[2] - f0[2]) / h)
    return (0.0, 0.0, 0.0)


class ESKF:
    """The filter (see the module docstring). Noise parameters in SI, set by the owner."""

    def __init__(
        self,
        q0: Sequence[float],
        b0: Sequence[float],
        P0: np.ndarray,
        up_ref: Sequence[float],
        m_ref: Sequence[float],
        g_norm: float,
        r0: Sequence[float] = (0.0, 0.0, 0.0),
        tau0: float = 0.01,
        lever_states: bool = False,
        delay_state: bool = False,
        scale_states: bool = False,
    ) -> None:
        i = 6
        self.i_r = i if lever_states else -1
        i += 3 if lever_states else 0
        self.i_s = i if scale_states else -1
        i += 3 if scale_states else 0
        self.i_tau = i if delay_state else -1
        self.n = i + (1 if delay_state else 0)
        self.s = [0.0, 0.0, 0.0]  # gyro scale errors (per axis, relative): w = (1 + s) w_m
        self.q: Quat = tuple(float(x) for x in q0)  # type: ignore[assignment]
        self.b = [float(x) for x in b0]
        self.r = [float(x) for x in r0]
        self.tau = float(tau0)
        self.P = np.array(P0, dtype=float).reshape(self.n, self.n)
        up = np.asarray(up_ref, dtype=float)
        up = up / np.linalg.norm(up)
        m = np.asarray(m_ref, dtype=float)
        m = m / np.linalg.norm(m)
        h = m - (m @ up) * up
        self.up: Vec = tuple(up.tolist())  # type: ignore[assignment]
        self.m_ref: Vec = tuple(m.tolist())  # type: ignore[assignment]
        self.e1: Vec = tuple((h / np.linalg.norm(h)).tolist())  # type: ignore[assignment]
        self.e2 = _cross(self.up, self.e1)
        self.g_norm = float(g_norm)
        # noise model and options (defaults: SEN-10724 datasheet values)
        self.gyro_var = 0.0066**2  # (rad/s)^2 per sample
        self.gyro_scale_var = 0.01**2  # relative^2: rate-proportional angle noise
        self.bias_walk_var = 1e-4**2  # (rad/s)^2/s
        self.accel_var = 0.04**2  # (m/s^2)^2 per axis, floor of R
        self.accel_tau = 1.0  # s, EMA of nu^2 (0: fixed R = accel_var)
        self.accel_chi2 = 0.0  # gate (0: off)
        self.mag_var = 3e-7**2  # T^2 per axis
        self.accel_delay = 0.0  # s
        self.bias_max = 0.05  # rad/s
        self.lever_max = 0.2  # m
        self.scale_max = 0.1  # relative
        self.tau_range = (0.0, 0.05)  # s
        self.use_lever = True
        self.use_wdot = True
        self.mag_vector = False  # ablation: whole field vector instead of the heading
        # gyro history for the derivative
        self._hist: list[tuple[float, Sequence[float]]] = []  # the last 7 (t, raw gyro)
        self._t = 0.0
        self.wdot: Vec = (0.0, 0.0, 0.0)  # three-point: the lever-arm compensation and the delay correction
        self.wdot_lp: Vec = (0.0, 0.0, 0.0)  # smoothed: the regressors of the lever-arm and delay states
        self.wdot_hf2 = 0.0  # (rad/s^2)^2, EMA of the high-frequency part of w' (1 s)
        self.w_a: Vec = (0.0, 0.0, 0.0)
        self.nu2 = [0.0, 0.0, 0.0]  # EMA of the accel innovation squared, per axis
        self._nu2_init = False
        self.accel_R = [self.accel_var] * 3
        self.chi2_accel = 0.0
        self.chi2_mag = 0.0
        self.m_norm = 1.0  # T, |m| of the reference field (the vector variant, the norm gate)
        self.dip_ref = 0.0  # rad, dip of the reference field (down positive)
        self.dip_norm_k = 0.0  # rad per relative field-norm error, added to the dip row's std (in quadrature)
        self.dip_var = 0.0  # rad^2, noise of the dip row (0: no dip row; dip_ref is then the alignment's)
        # the dip row only while (sum of the adaptive accel R > r_min) and the 0.2 s mean bias-corrected rate
        # has been below sqrt(rate2) for still_time s (rate2 0: no rest condition); None: always
        self.dip_gate: tuple[float, float, float] | None = None  # (r_min (m/s^2)^2, rate2 (rad/s)^2, still_time s)
        self.rest_rate2 = 0.0  # (rad/s)^2, dip_gate's rate2 (set with it: the rest detector runs in predict)
        self.rest_w = [0.0, 0.0, 0.0]  # rad/s, 0.2 s EMA of the bias-corrected rate (with dip_gate)
        self.rest_time = 0.0  # s the EMA has been below sqrt(rate2); -1 while above
        self.field_gates: tuple[float, float] | None = None  # (norm tolerance, dip tolerance rad), None: no field check
        self.field_err = (0.0, 0.0)  # last field_check
        self._field_nm_sd = (1.0, 0.0)  # its |m_b| and sin(dip)
        self._phi = np.eye(self.n)
        self._phi_top = self._phi[0:3].reshape(-1)  # a view: rows 0..2, the only ones that change
        self._q_dt = -1.0  # dt of the cached constant part of Q (recomputed when dt or a noise changes)
        self._q_const = np.zeros((self.n, self.n))  # Q: the constant part, and the angle noise set per step
        self._q_gyro = 0.0
        self._h_buf: dict[int, np.ndarray] = {}  # H of m rows, filled in place by correct
        self._nsym = 0

    # ------------------------------------------------------------ propagation
    def propagation_rates(self, w_m: Sequence[float], dt: float) -> tuple[Vec, Vec]:
        """(w_int, w_a): bias-, scale- and delay-corrected rates over the interval and at the accel instant
        (the reference form of what :meth:`predict` computes in line)."""
        b, wd, k = self.b, self.wdot, self.s
        d = self.tau - 0.5 * dt
        w_int = tuple((1.0 + k[i]) * (w_m[i] - b[i] + d * wd[i]) for i in range(3))
        d = self.tau - self.accel_delay
        w_a = tuple((1.0 + k[i]) * (w_m[i] - b[i] + d * wd[i]) for i in range(3))
        return w_int, w_a  # type: ignore[return-value]

    def predict(self, w_m: Sequence[float], dt: float) -> None:
        """Propagate q, P over ``dt`` (s) with the raw gyro sample ``w_m`` (rad/s)."""
        self._t += dt
        t = self._t
        h = self._hist
        h.append((t, w_m))
        nh = len(h)
        if nh > 7:
            del h[0]
            nh = 7
        gx, gy, gz = w_m
        if nh >= 3:  # three-point backward derivative, non-uniform steps (:func:`gyro_derivative`)
            (t0, f0), (t1, f1) = h[-3], h[-2]
            h1, h2 = t1 - t0, t - t1
            h12 = h1 + h2
            c0, c1, c2 = h2 / (h1 * h12), -h12 / (h1 * h2), (h1 + 2.0 * h2) / (h2 * h12)
            d3x, d3y, d3z = c0 * f0[0] + c1 * f1[0] + c2 * gx, c0 * f0[1] + c1 * f1[1] + c2 * gy, c0 * f0[2] + c1 * f1[2] + c2 * gz
        elif nh == 2:
            f0 = h[0][1]
            k = 1.0 / (t - h[0][0])
            d3x, d3y, d3z = (gx - f0[0]) * k, (gy - f0[1]) * k, (gz - f0[2]) * k
        else:
            d3x = d3y = d3z = 0.0
        self.wdot = (d3x, d3y, d3z)
        # vibration the gyro and the accelerometer share (aliased tones) must not look like a lever arm or a
        # delay: the states' regressors use a smoothed w' (:func:`smooth_derivative`), soft-thresholded by
        # the high-frequency part of the three-point w' (what vibration and noise leak into it)
        if nh == 7:
            (_, a0), (_, a1), (_, a2), (_, a3), (_, a4), (_, a5), _ = h
            k = 1.0 / (28.0 * dt)
            wlx = (7.0 * a0[0] - 2.0 * a1[0] - 7.0 * a2[0] - 8.0 * a3[0] - 5.0 * a4[0] + 2.0 * a5[0] + 13.0 * gx) * k
            wly = (7.0 * a0[1] - 2.0 * a1[1] - 7.0 * a2[1] - 8.0 * a3[1] - 5.0 * a4[1] + 2.0 * a5[1] + 13.0 * gy) * k
            wlz = (7.0 * a0[2] - 2.0 * a1[2] - 7.0 * a2[2] - 8.0 * a3[2] - 5.0 * a4[2] + 2.0 * a5[2] + 13.0 * gz) * k
        else:
            wlx, wly, wlz = d3x, d3y, d3z
        hx, hy, hz = d3x - wlx, d3y - wly, d3z - wlz
        hf2 = self.wdot_hf2
        hf2 += (dt if dt < 1.0 else 1.0) * (hx * hx + hy * hy + hz * hz - hf2)  # EMA, 1 s
        self.wdot_hf2 = hf2
        nl2 = wlx * wlx + wly * wly + wlz * wlz
        thr2 = REGRESSOR_DEADZONE * REGRESSOR_DEADZONE * hf2
        if nl2 > thr2:
            k = 1.0 - math.sqrt(thr2 / nl2)
            wlx, wly, wlz = k * wlx, k * wly, k * wlz
        else:
            wlx = wly = wlz = 0.0
        self.wdot_lp = (wlx, wly, wlz)
        # rates over the interval and at the accelerometer's instant (:meth:`propagation_rates`)
        b0, b1, b2 = self.b
        d = self.tau - 0.5 * dt
        ux, uy, uz = gx - b0 + d * d3x, gy - b1 + d * d3y, gz - b2 + d * d3z  # before the scale
        d = self.tau - self.accel_delay
        scaled = self.i_s >= 0
        if scaled:
            s0, s1, s2 = 1.0 + self.s[0], 1.0 + self.s[1], 1.0 + self.s[2]
            wx, wy, wz = s0 * ux, s1 * uy, s2 * uz
            self.w_a = (s0 * (gx - b0 + d * d3x), s1 * (gy - b1 + d * d3y), s2 * (gz - b2 + d * d3z))
        else:  # no scale states: s = 0
            s0 = s1 = s2 = 1.0
            wx, wy, wz = ux, uy, uz
            self.w_a = (gx - b0 + d * d3x, gy - b1 + d * d3y, gz - b2 + d * d3z)
        rate2 = self.rest_rate2
        if rate2 > 0.0:  # the dip row's rest detector
            rw = self.rest_w
            k = 5.0 * dt if dt < 0.2 else 1.0  # EMA, 0.2 s
            ex, ey, ez = rw[0] + k * (wx - rw[0]), rw[1] + k * (wy - rw[1]), rw[2] + k * (wz - rw[2])
            rw[0], rw[1], rw[2] = ex, ey, ez
            if ex * ex + ey * ey + ez * ez < rate2:
                self.rest_time = dt if self.rest_time < 0.0 else self.rest_time + dt
            else:
                self.rest_time = -1.0
        x, y, z = wx * dt, wy * dt, wz * dt  # phi
        n2 = x * x + y * y + z * z
        if n2 < SMALL_ANGLE * SMALL_ANGLE:
            sa, sb, sc = 1.0 - n2 / 6.0, 0.5 - n2 / 24.0, 1.0 / 6.0 - n2 / 120.0
            hs, hc = 0.5 - n2 / 48.0, 1.0 - n2 / 8.0
        else:
            th = math.sqrt(n2)
            hn, hc = math.sin(0.5 * th), math.cos(0.5 * th)
            sn = 2.0 * hn * hc  # sin th, and 1 - cos th = 2 sin^2(th/2), from the half angle
            sa, sb, sc = sn / th, 2.0 * hn * hn / n2, (th - sn) / (n2 * th)
            hs = hn / th
        self.q = _times_exp(self.q, hs * x, hs * y, hs * z, hc)  # q * Exp(phi)
        # Phi = I except rows 0..2: [Exp(phi)^T, -dt J_r, 0, dt J_r w']; P' = Phi P Phi^T + Q
        # Exp(phi)^T = I - sa [phi]x + sb [phi]x^2,  J_r = I - sb [phi]x + sc [phi]x^2,  [phi]x^2 = phi phi^T - |phi|^2 I
        xx, yy, zz, xy, xz, yz = x * x - n2, y * y - n2, z * z - n2, x * y, x * z, y * z
        j00, j01, j02 = 1.0 + sc * xx, sb * z + sc * xy, -sb * y + sc * xz
        j10, j11, j12 = -sb * z + sc * xy, 1.0 + sc * yy, sb * x + sc * yz
        j20, j21, j22 = sb * y + sc * xz, -sb * x + sc * yz, 1.0 + sc * zz
        m0, m1, m2 = (-dt * s0, -dt * s1, -dt * s2) if scaled else (-dt, -dt, -dt)  # d phi / d b = -dt diag(1 + s)
        r0 = [1.0 + sb * xx, sa * z + sb * xy, -sa * y + sb * xz, m0 * j00, m1 * j01, m2 * j02]
        r1 = [-sa * z + sb * xy, 1.0 + sb * yy, sa * x + sb * yz, m0 * j10, m1 * j11, m2 * j12]
        r2 = [sa * y + sb * xz, -sa * x + sb * yz, 1.0 + sb * zz, m0 * j20, m1 * j21, m2 * j22]
        if self.i_r >= 0:
            r0 += (0.0, 0.0, 0.0)
            r1 += (0.0, 0.0, 0.0)
            r2 += (0.0, 0.0, 0.0)
        if scaled:  # d phi / d s = dt diag(u)
            vx, vy, vz = dt * ux, dt * uy, dt * uz
            r0 += (j00 * vx, j01 * vy, j02 * vz)
            r1 += (j10 * vx, j11 * vy, j12 * vz)
            r2 += (j20 * vx, j21 * vy, j22 * vz)
        if self.i_tau >= 0:  # d phi / d tau = dt diag(1 + s) w'
            ax_, ay_, az_ = dt * s0 * wlx, dt * s1 * wly, dt * s2 * wlz
            r0.append(j00 * ax_ + j01 * ay_ + j02 * az_)
            r1.append(j10 * ax_ + j11 * ay_ + j12 * az_)
            r2.append(j20 * ax_ + j21 * ay_ + j22 * az_)
        self._phi_top[:] = r0 + r1 + r2  # rows 0..2 of Phi (a view)
        Phi = self._phi
        P = Phi.dot(self.P).dot(Phi.T)
        qc = self._q_const
        if abs(dt - self._q_dt) > 1e-9:  # (stamps differ by rounding from sample to sample)
            qc[:] = 0.0
            qc[3:6, 3:6] = np.eye(3) * (self.bias_walk_var * dt)
            self._q_gyro, self._q_dt = self.gyro_var * dt * dt, dt
        qg, ks = self._q_gyro, self.gyro_scale_var  # per-axis scale errors: angle noise (k_s phi_i)^2
        qc[0, 0] = qg + ks * x * x
        qc[1, 1] = qg + ks * y * y
        qc[2, 2] = qg + ks * z * z
        P += qc
        self.P = P

    # ------------------------------------------------------------ corrections
    def accel_rows(self, a_m: Sequence[float], u: Sequence[float] | None = None) -> tuple[Vec, list[list[float]]]:
        """Innovation (3) and H rows (3 x n) of an accelerometer sample (see :func:`accel_prediction`);
        ``u``: :meth:`up_body` if already at hand."""
        g = self.g_norm
        ux, uy, uz = self.up_body() if u is None else u
        gx, gy, gz = g * ux, g * uy, g * uz  # g_b
        rows = [[0.0, -gz, gy], [gz, 0.0, -gx], [-gy, gx, 0.0]]  # [g_b]x
        wx, wy, wz = self.w_a
        td = self.accel_delay
        px, py, pz = gx, gy, gz
        if td > 0.0:  # Exp(w_a T_a) g_b
            px, py, pz = gx + td * (wy * gz - wz * gy), gy + td * (wz * gx - wx * gz), gz + td * (wx * gy - wy * gx)
        pad = self.n - 3
        if self.use_lever:
            p, q, s = self.wdot if self.use_wdot else (0.0, 0.0, 0.0)
            r0, r1, r2 = self.r
            n2 = wx * wx + wy * wy + wz * wz
            d = wx * r0 + wy * r1 + wz * r2
            # w' x r + w x (w x r) = w' x r + w (w.r) - r |w|^2
            px += q * r2 - s * r1 + wx * d - r0 * n2
            py += s * r0 - p * r2 + wy * d - r1 * n2
            pz += p * r1 - q * r0 + wz * d - r2 * n2
            c00, c01, c02 = d - wx * r0, wx * r1 - 2.0 * r0 * wy, wx * r2 - 2.0 * r0 * wz  # C = d(w x (w x r))/dw
            c10, c11, c12 = wy * r0 - 2.0 * r1 * wx, d - wy * r1, wy * r2 - 2.0 * r1 * wz
            c20, c21, c22 = wz * r0 - 2.0 * r2 * wx, wz * r1 - 2.0 * r2 * wy, d - wz * r2
            g0 = g1 = g2 = 1.0
            if self.i_s >= 0:  # C diag(1 + s): d w_a / d(b, tau) carry the scale
                ks = self.s
                g0, g1, g2 = 1.0 + ks[0], 1.0 + ks[1], 1.0 + ks[2]
                c00, c10, c20, c01, c11, c21, c02, c12, c22 = (c00 * g0, c10 * g0, c20 * g0, c01 * g1, c11 * g1, c21 * g1,
                                                               c02 * g2, c12 * g2, c22 * g2)
            r_0 = rows[0]
            r_1 = rows[1]
            r_2 = rows[2]
            r_0 += (-c00, -c01, -c02)
            r_1 += (-c10, -c11, -c12)
            r_2 += (-c20, -c21, -c22)
            # the states' regressors with the smoothed w' (see predict)
            p, q, s = self.wdot_lp if self.use_wdot else (0.0, 0.0, 0.0)
            if self.i_r >= 0:  # A = [w']x + [w]x^2
                r_0 += (wx * wx - n2, -s + wx * wy, q + wx * wz)
                r_1 += (s + wx * wy, wy * wy - n2, -p + wy * wz)
                r_2 += (-q + wx * wz, p + wy * wz, wz * wz - n2)
            if self.i_s >= 0:  # d w_a / d s = diag(w_a / (1 + s))
                vx, vy, vz = wx / (g0 * g0), wy / (g1 * g1), wz / (g2 * g2)  # (C here carries one 1 + s)
                r_0 += (c00 * vx, c01 * vy, c02 * vz)
                r_1 += (c10 * vx, c11 * vy, c12 * vz)
                r_2 += (c20 * vx, c21 * vy, c22 * vz)
            if self.i_tau >= 0:
                r_0.append(c00 * p + c01 * q + c02 * s)
                r_1.append(c10 * p + c11 * q + c12 * s)
                r_2.append(c20 * p + c21 * q + c22 * s)
        else:
            for i in range(3):
                rows[i] += [0.0] * pad
        return (a_m[0] - px, a_m[1] - py, a_m[2] - pz), rows

    def heading_parts(self, m_b: Sequence[float], u: Sequence[float] | None = None) -> tuple[float, Vec, Vec, float]:
        """Heading psi (rad) of ``m_b``, its Jacobian split into the vertical part ``up_b`` and the tilt
        coupling ``c_b`` (dpsi/dtheta = up_b + c_b, body axes) and |horizontal field|^2 (T^2)."""
        q = self.q
        m_n = rotate(q, m_b)
        e1, e2, up = self.e1, self.e2, self.up
        x = m_n[0] * e1[0] + m_n[1] * e1[1] + m_n[2] * e1[2]
        y = m_n[0] * e2[0] + m_n[1] * e2[1] + m_n[2] * e2[2]
        zv = m_n[0] * up[0] + m_n[1] * up[1] + m_n[2] * up[2]
        h2 = x * x + y * y
        if u is None:
            u = rotate_inv(q, up)
        # dpsi/dphi_ref = up - z h/|h|^2; in body axes R^T: u + k (m_b - z u), k = -z/|h|^2 (R^T (m_n - z up) = m_b - z u)
        k = -zv / h2
        c = (k * (m_b[0] - zv * u[0]), k * (m_b[1] - zv * u[1]), k * (m_b[2] - zv * u[2]))
        return math.atan2(y, x), u, c, h2

    def heading_row(self, m_b: Sequence[float], u: Sequence[float] | None = None) -> tuple[float, list[float], float]:
        """Heading innovation (rad), H row (n: the vertical part only) and its noise variance (rad^2),
        the field noise plus the tilt coupling ``c_b^T P_thth c_b`` (:meth:`heading_parts` written out)."""
        if u is None:
            u = rotate_inv(self.q, self.up)
        w, qx, qy, qz = self.q  # m_n = R(q) m_b (:func:`rotate`)
        mx, my, mz = m_b
        tx, ty, tz = 2.0 * (qy * mz - qz * my), 2.0 * (qz * mx - qx * mz), 2.0 * (qx * my - qy * mx)
        nx, ny, nz = mx + w * tx + qy * tz - qz * ty, my + w * ty + qz * tx - qx * tz, mz + w * tz + qx * ty - qy * tx
        e1, e2, up = self.e1, self.e2, self.up
        x = nx * e1[0] + ny * e1[1] + nz * e1[2]
        y = nx * e2[0] + ny * e2[1] + nz * e2[2]
        zv = nx * up[0] + ny * up[1] + nz * up[2]
        h2 = x * x + y * y
        u0, u1, u2 = u
        k = -zv / h2
        c0, c1, c2 = k * (mx - zv * u0), k * (my - zv * u1), k * (mz - zv * u2)
        (a00, a01, a02), (_, a11, a12), (_, _, a22) = self.P[0:3, 0:3].tolist()
        tilt_var = a00 * c0 * c0 + a11 * c1 * c1 + a22 * c2 * c2 + 2.0 * (a01 * c0 * c1 + a02 * c0 * c2 + a12 * c1 * c2)
        row = [0.0] * self.n
        row[0], row[1], row[2] = u0, u1, u2
        return -math.atan2(y, x), row, self.mag_var / h2 + tilt_var

    def dip_row(self, m_b: Sequence[float], u: Sequence[float] | None = None,
                nm_sd: tuple[float, float] | None = None) -> tuple[float, list[float]]:
        """Innovation (rad) and H row (n) of the field's dip against the filter's vertical, with ``dip_ref``
        known (not learnt from the accelerometer): ``dip = asin(-up_b . m_b / |m_b|)``,
        ``d dip / d dtheta = -(m_hat x up_b) / cos(dip)`` (``up_b(dtheta) = up_b + up_b x dtheta``);
        ``nm_sd``: (|m_b|, sin dip) of :meth:`field_check` for the same ``m_b`` and ``u``, if at hand."""
        if u is None:
            u = rotate_inv(self.q, self.up)
        mx, my, mz = m_b
        if nm_sd is None:
            k = 1.0 / math.sqrt(mx * mx + my * my + mz * mz)
            mx, my, mz = mx * k, my * k, mz * k
            sd = -(u[0] * mx + u[1] * my + u[2] * mz)
            sd = -1.0 if sd < -1.0 else (1.0 if sd > 1.0 else sd)
        else:
            k = 1.0 / nm_sd[0]
            mx, my, mz = mx * k, my * k, mz * k
            sd = nm_sd[1]
        c = -1.0 / max(math.sqrt(1.0 - sd * sd), 1e-6)
        row = [0.0] * self.n
        row[0], row[1], row[2] = c * (my * u[2] - mz * u[1]), c * (mz * u[0] - mx * u[2]), c * (mx * u[1] - my * u[0])
        return self.dip_ref - math.asin(sd), row

    def magvec_rows(self, m_b: Sequence[float]) -> tuple[Vec, list[list[float]]]:
        """Ablation: innovation and H rows of the whole field vector."""
        mp = rotate_inv(self.q, self.m_ref)
        s = self.m_norm
        mx, my, mz = mp[0] * s, mp[1] * s, mp[2] * s
        z = [0.0] * (self.n - 3)
        return (m_b[0] - mx, m_b[1] - my, m_b[2] - mz), [[0.0, -mz, my, *z], [mz, 0.0, -mx, *z], [-my, mx, 0.0, *z]]

    def field_check(self, m_b: Sequence[float], u: Sequence[float] | None = None) -> tuple[float, float]:
        """Disturbance measures of the body field: | |m|/m_norm - 1 | and |dip - dip_ref| (rad), the
        dip against the filter's vertical (not the vibrating accelerometer)."""
        mx, my, mz = m_b
        nm = math.sqrt(mx * mx + my * my + mz * mz)
        if u is None:
            u = rotate_inv(self.q, self.up)
        sd = -(u[0] * mx + u[1] * my + u[2] * mz) / nm
        sd = -1.0 if sd < -1.0 else (1.0 if sd > 1.0 else sd)
        self._field_nm_sd = (nm, sd)  # (the dip row of the same sample)
        return abs(nm / self.m_norm - 1.0), abs(math.asin(sd) - self.dip_ref)

    def correct(self, a_m: Sequence[float] | None, m_b: Sequence[float] | None, dt: float, mag_chi2: float = 0.0,
                use_heading: bool = True) -> tuple[str, str]:
        """One joint correction with the accelerometer and/or magnetometer sample.

        With ``field_gates`` set (norm tolerance, dip tolerance in rad; the tilt std from P is added
        to the latter x 3) a field off the reference is 'gated'; an undisturbed one is corrected with
        only if ``use_heading`` (else 'settling'). Returns (accel result, mag result), each '' (not
        given), 'ok', 'rejected' (chi-square) or, for the field, 'gated' / 'settling'.
        """
        flat: list[float] = []  # H, row after row
        nus: list[float] = []
        R: list[float] = []
        na = 0
        u = rotate_inv(self.q, self.up)  # the predicted vertical in body axes, for all rows
        if a_m is not None:
            nus, rows = self.accel_rows(a_m, u)
            flat = rows[0] + rows[1] + rows[2]
            na = 3
        nm_rows = 0
        res_m = ""
        if m_b is not None and self.field_gates is not None:
            en, ed = self.field_check(m_b, u)
            self.field_err = (en, ed)
            tn, td = self.field_gates
            P = self.P
            if en > tn or ed > td + 3.0 * math.sqrt(P[0, 0] + P[1, 1] + P[2, 2]):
                res_m, m_b = "gated", None
            elif not use_heading:
                res_m, m_b = "settling", None
        if m_b is not None:
            if self.mag_vector:
                nu_m, rows = self.magvec_rows(m_b)
                nus = [*nus, *nu_m]
                flat += rows[0] + rows[1] + rows[2]
                R = [self.mag_var] * 3
                nm_rows = 3
            else:
                nu_h, row, r_h = self.heading_row(m_b, u)
                nus = [*nus, nu_h]
                flat += row
                R = [r_h]
                nm_rows = 1
                dg = self.dip_gate
                if self.dip_var > 0.0 and (dg is None or (self.accel_R[0] + self.accel_R[1] + self.accel_R[2] > dg[0]
                                                          and (dg[1] <= 0.0 or self.rest_time >= dg[2]))):
                    # a known field dip: a second vertical reference (tilt about east)
                    nu_d, row = self.dip_row(m_b, u, self._field_nm_sd if self.field_gates is not None else None)
                    nus.append(nu_d)
                    flat += row
                    r_d = self.dip_var
                    if self.dip_norm_k > 0.0:  # the field's norm error here: its calibration residual at this pose
                        en = self.field_err[0] if self.field_gates is not None else self.field_check(m_b, u)[0]
                        r_d += (self.dip_norm_k * en) ** 2
                    R.append(r_d)
                    nm_rows = 2
        m = na + nm_rows
        if not m:
            return "", res_m
        Hm = self._h_buf.get(m)
        if Hm is None:
            Hm = self._h_buf[m] = np.empty((m, self.n))
        Hm.reshape(-1)[:] = flat
        P = self.P
        HP = Hm.dot(P)
        S = HP.dot(Hm.T)
        sd = S.diagonal().tolist()  # H P H^T, the diagonal
        if na:
            n0, n1, n2 = nus[0], nus[1], nus[2]
            Ra = self.accel_R
            if self.accel_tau > 0.0:
                e = self.nu2
                if not self._nu2_init:
                    e[0], e[1], e[2] = n0 * n0, n1 * n1, n2 * n2
                    self._nu2_init = True
                k = dt / self.accel_tau
                if k > 1.0:
                    k = 1.0
                e0 = e[0] + k * (n0 * n0 - e[0])
                e1 = e[1] + k * (n1 * n1 - e[1])
                e2 = e[2] + k * (n2 * n2 - e[2])
                e[0], e[1], e[2] = e0, e1, e2
                fl = self.accel_var
                e0, e1, e2 = e0 - sd[0], e1 - sd[1], e2 - sd[2]
                Ra = [e0 if e0 > fl else fl, e1 if e1 > fl else fl, e2 if e2 > fl else fl]
                self.accel_R = Ra
            R = Ra + R
        for i in range(m):
            S[i, i] = sd[i] + R[i]
        U, X, info = _posv(S, HP)  # U^T U = S; X = S^-1 H P = K^T
        if info != 0:
            raise np.linalg.LinAlgError(f"innovation covariance not positive definite (posv info {info})")
        res_a = "ok" if na else ""
        if nm_rows:
            res_m = "ok"
        lo, hi = 0, m
        if na:  # chi2 of the accel block from its factor U[:3, :3] (leading block of the Cholesky factor)
            (u00, u01, u02), (_, u11, u12), (_, _, u22) = U[0:3, 0:3].tolist()
            y0 = n0 / u00
            y1 = (n1 - u01 * y0) / u11
            y2 = (n2 - u02 * y0 - u12 * y1) / u22
            self.chi2_accel = y0 * y0 + y1 * y1 + y2 * y2
            if 0.0 < self.accel_chi2 < self.chi2_accel:
                res_a = "rejected"
                lo = na
        if nm_rows:
            if nm_rows == 1:
                self.chi2_mag = nus[na] * nus[na] / (sd[na] + R[na])
            elif nm_rows == 2:  # heading and dip: the 2x2 block's inverse written out
                a, b, d = sd[na] + R[na], S.item(na, na + 1), sd[na + 1] + R[na + 1]
                h, p = nus[na], nus[na + 1]
                self.chi2_mag = float((d * h * h - 2.0 * b * h * p + a * p * p) / (a * d - b * b))
            else:  # the whole field vector (mag_vector, 3 rows)
                self.chi2_mag = float(np.dot(nus[na:], np.linalg.solve(S[na:, na:], nus[na:])))
            if 0.0 < mag_chi2 + DIP_CHI2_EXTRA * (nm_rows == 2) < self.chi2_mag:
                res_m = "rejected"
                hi = na
        if lo >= hi:
            return res_a, res_m
        if (lo, hi) != (0, m):  # rows rejected: solve again with the rest
            HP = HP[lo:hi]
            _, X, info = _posv(S[lo:hi, lo:hi], HP)
            if info != 0:
                raise np.linalg.LinAlgError(f"innovation covariance not positive definite (posv info {info})")
            nus = nus[lo:hi]
        dx = X.T.dot(nus).tolist()  # K nu = (S^-1 H P)^T nu
        P -= X.T.dot(HP)  # (I - K H) P
        self._nsym += 1
        if self._nsym >= SYMMETRISE_EVERY:  # rounding asymmetry of K H P, removed every few updates
            self._nsym = 0
            P += P.T
            P *= 0.5
        self._inject(dx)
        return res_a, res_m

    # ------------------------------------------------------------ helpers
    def _inject(self, dx: list[float]) -> None:
        """Fold the error estimate into the nominal state (q * Exp(dtheta), b + db, r + dr, tau + dtau)."""
        x, y, z = dx[0], dx[1], dx[2]
        n2 = x * x + y * y + z * z
        if n2 < SMALL_ANGLE * SMALL_ANGLE:
            hs, hc = 0.5 - n2 / 48.0, 1.0 - n2 / 8.0
        else:
            th = math.sqrt(n2)
            hs, hc = math.sin(0.5 * th) / th, math.cos(0.5 * th)
        self.q = _times_exp(self.q, hs * x, hs * y, hs * z, hc)
        self.b = _clamp3(self.b, dx, 3, self.bias_max)
        if self.i_r >= 0:
            self.r = _clamp3(self.r, dx, self.i_r, self.lever_max)
        if self.i_s >= 0:
            self.s = _clamp3(self.s, dx, self.i_s, self.scale_max)
        if self.i_tau >= 0:
            lo, hi = self.tau_range
            v = self.tau + dx[self.i_tau]
            self.tau = hi if v > hi else (lo if v < lo else v)

    def up_body(self) -> Vec:
        """Predicted unit 'up' (reference) in body axes."""
        return rotate_inv(self.q, self.up)

    def quaternion_covariance(self) -> np.ndarray:
        """4x4 covariance of q (quaternion units^2): J P_thth J^T, J = 1/2 L3(q) (dq = 1/2 q * [0, dtheta])."""
        J = _QCOV_J.dot(self.q).reshape(4, 3)  # ((-x, -y, -z), (w, -z, y), (z, w, -x), (-y, x, w)) / 2
        return J.dot(self.P[0:3, 0:3]).dot(J.T)


