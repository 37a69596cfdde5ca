"""Correlated Extended Kalman Filter (FKEC) on the attitude quaternion, thesis 2.6.1 / 3.5.2.

State ``x = q`` (4, scalar first, body -> reference), control ``u`` = bias-corrected gyro
(rad/s, body FLU), comparison ``y = [q_triad; 1]`` (5): the TRIAD quaternion, sign
aligned with the prediction (erratum 5), and the unit-norm pseudo-observation
``h5(x) = |x|``, ``y5 = 1`` (erratum 2). Eq. numbers are the thesis'.

Propagation (eq. 2.8a with one convention, erratum 3): ``q_dot = 1/2 q * [0, w]``, so

    f(x, u) = x * dq(u),   dq = [cos(a), (dt/2) sinc(a) u],   a = |u| dt / 2,

which is eq. 2.8a written with the right-product matrix of [0, u dt]. ``F_x`` is that
matrix of dq; ``F_u = L(x) d(dq)/du`` uses sinc and (a cos a - sin a)/a^3 with their
series, finite at |u| -> 0 (erratum 4, replaces eq. 3.11).

Gain (eq. 2.19c-d) with S, and the Joseph-form update generalised to S != 0
(reduces to eq. 2.19f when S = 0)::

    K  = (P H^T + S) (H P H^T + H S + S^T H^T + R)^-1
    x  = x + K (y - h(x))                        (eq. 2.19e with h(x), erratum 1-2)
    P  = (I-KH) P (I-KH)^T + K R K^T - (I-KH) S K^T - K S^T (I-KH)^T

What S is (erratum 6): with the full TRIAD the comparison does not depend on u,
G_u = 0 and S = 0 (the filter is a plain EKF). In the gravity-only correction
(magnetometer missing / gated) the comparison is a Black TRIAD of the measured
gravity and the *predicted* field ``R(x_pred)^T m_ref``, so it depends on u through
the prediction: ``G_u = G_x F_u``, ``S = F_u eta_u G_u^T``, and R gains the
``G_u eta_u G_u^T`` term, making the joint noise covariance consistent.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence

import numpy as np
from scipy.linalg.lapack import dposv as _posv

from heli_estimator.triad import Triad, TriadError, l3

SERIES_A = 0.05  # use the series of sinc and its derivative below this half-angle (rad)


# ---------------------------------------------------------------- model functions
def sinc(a: float) -> float:
    """sin(a)/a, finite at 0."""
    if abs(a) < 1e-4:
        return 1.0 - a * a / 6.0
    return math.sin(a) / a


def dsinc_over_a(a: float) -> float:
    """sinc'(a)/a = (a cos a - sin a)/a^3, finite at 0 (series -1/3 + a^2/30 - a^4/840)."""
    if abs(a) < SERIES_A:
        a2 = a * a
        return -1.0 / 3.0 + a2 / 30.0 - a2 * a2 / 840.0
    return (a * math.cos(a) - math.sin(a)) / (a * a * a)


def delta_q(u: Sequence[float], dt: float) -> tuple[float, float, float, float]:
    """Rotation quaternion of a constant body rate ``u`` (rad/s) over ``dt`` (s)."""
    h = 0.5 * dt
    a = h * math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    s = h * sinc(a)
    return math.cos(a), s * u[0], s * u[1], s * u[2]


def right_matrix(p: Sequence[float]) -> np.ndarray:
    """``x * p = right_matrix(p) @ x`` (Hamilton, scalar first)."""
    w, x, y, z = p
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


def left_matrix(q: Sequence[float]) -> np.ndarray:
    """``q * p = left_matrix(q) @ p``."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def f(x: Sequence[float], u: Sequence[float], dt: float) -> np.ndarray:
    """Propagation f(x, u) = x * dq(u dt) (eq. 2.8a / 3.9a, one convention)."""
    return right_matrix(delta_q(u, dt)) @ np.asarray(x, dtype=float)


def jac_fx(u: Sequence[float], dt: float) -> np.ndarray:
    """F_x = df/dx (eq. 3.10): the right-product matrix of dq(u dt)."""
    return right_matrix(delta_q(u, dt))


def ddq_du(u: Sequence[float], dt: float) -> list[list[float]]:
    """d(dq)/du (4x3), finite at |u| -> 0."""
    h = 0.5 * dt
    a = h * math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    sc = sinc(a)
    c2 = h * h * h * dsinc_over_a(a)
    r0 = -h * h * sc
    d = [[r0 * u[0], r0 * u[1], r0 * u[2]]]
    for i in range(3):
        d.append([c2 * u[i] * u[k] + (h * sc if i == k else 0.0) for k in range(3)])
    return d


def jac_fu(x: Sequence[float], u: Sequence[float], dt: float) -> np.ndarray:
    """F_u = df/du = L(x) d(dq)/du (4x3) (replaces eq. 3.11, erratum 4)."""
    return left_matrix(x) @ np.array(ddq_du(u, dt))


def h(x: Sequence[float]) -> np.ndarray:
    """Comparison model h(x) = [x; |x|] (eq. 3.9c with erratum 2)."""
    x = np.asarray(x, dtype=float)
    return np.append(x, np.linalg.norm(x))


def jac_hx(x: Sequence[float]) -> np.ndarray:
    """H_x = [I4; x^T/|x|] (eq. 3.12)."""
    x = np.asarray(x, dtype=float)
    return np.vstack([np.eye(4), x / np.linalg.norm(x)])


def rotate_to_body(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """R(q)^T v for a (near-)unit q, as the polynomial (q0^2-|qv|^2) v + 2(qv.v) qv - 2 q0 qv x v."""
    w, x, y, z = q
    s = w * w - x * x - y * y - z * z
    d = 2.0 * (x * v[0] + y * v[1] + z * v[2])
    cx, cy, cz = y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0]
    return (s * v[0] + d * x - 2.0 * w * cx, s * v[1] + d * y - 2.0 * w * cy, s * v[2] + d * z - 2.0 * w * cz)


def jac_rotate_to_body(q: Sequence[float], v: Sequence[float]) -> list[list[float]]:
    """d(R(q)^T v)/dq (3x4) of :func:`rotate_to_body`."""
    w, x, y, z = q
    qv = (x, y, z)
    dv = x * v[0] + y * v[1] + z * v[2]
    c = (y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0])
    vx = [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
    out = []
    for i in range(3):
        row = [2.0 * w * v[i] - 2.0 * c[i]]
        for k in range(3):
            row.append(-2.0 * v[i] * qv[k] + (2.0 * dv if i == k else 0.0) + 2.0 * qv[i] * v[k] + 2.0 * w * vx[i][k])
        out.append(row)
    return out


def eye_plus_ones(n: int, a: float, b: float) -> np.ndarray:
    """``eye(n)*a + ones(n)*b`` (the form of every matrix in FKEC.m, annex III)."""
    return np.eye(n) * a + np.ones((n, n)) * b


# ---------------------------------------------------------------- the filter
class CEKF:
    """Quaternion CEKF. ``update(gyr, acc, mag, dt)`` like the ``ahrs`` filters.

    Matrices: ``p0``, ``q0`` (4x4, quaternion units^2), ``r0`` (5x5), ``eta_u`` (3x3,
    (rad/s)^2), ``eta_a`` (3x3, (m/s^2)^2), ``eta_m`` (3x3, T^2). ``eta_s`` of the
    thesis is block-diagonal ``diag(eta_a, eta_m)`` here (SI units per sensor).
    """

    def __init__(
        self,
        triad: Triad,
        p0: np.ndarray,
        q0: np.ndarray,
        r0: np.ndarray,
        eta_u: np.ndarray,
        eta_a: np.ndarray,
        eta_m: np.ndarray,
        x0: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
        heading_std: float = 1.0,
        use_s: bool = True,
    ) -> None:
        self.triad = triad
        self.x = np.array(x0, dtype=float)
        self.P = np.array(p0, dtype=float)
        self.q0 = np.asarray(q0, dtype=float)
        self.r0 = np.asarray(r0, dtype=float)
        self.eta_u = np.asarray(eta_u, dtype=float)
        self.eta_a = np.asarray(eta_a, dtype=float)
        self.eta_s = np.zeros((6, 6))
        self.eta_s[:3, :3] = eta_a
        self.eta_s[3:, 3:] = eta_m
        self.heading_var = float(heading_std) ** 2
        self.use_s = use_s
        self.Fu = np.zeros((4, 3))
        self.x_pred = self.x.copy()
        self.S_last = np.zeros((4, 5))
        self.last_y: np.ndarray | None = None
        # work buffers (fewer small-array allocations per update)
        self._B7 = np.zeros((7, 7))  # blockdiag(P, eta_u) of the prediction
        self._B9 = np.zeros((9, 9))  # [[P, -S], [-S^T, R]] of the Joseph update
        self._b9_has_s = False
        # E = [[I4, 0], [H_x, -I5]], H_x = [I4; x^T/|x|]; [I-KH, K] = E[:4] - K E[4:]
        self._E = np.zeros((9, 9))
        self._E[:4, :4] = self._E[4:8, :4] = np.eye(4)
        self._E[4:, 4:] = -np.eye(5)
        self._Et, self._Eb = self._E[:4], self._E[4:]  # views

    # -- prediction (eq. 2.18)
    def predict(self, u: Sequence[float], dt: float) -> None:
        """x = f(x, u) (2.18b); Q = F_u eta_u F_u^T + Q0 (2.18a); P = F_x P F_x^T + Q (2.18c).

        Computed as P = [F_x F_u] blockdiag(P, eta_u) [F_x F_u]^T + Q0 (same expression, two products).
        """
        hh = 0.5 * dt
        u0, u1, u2 = u
        a = hh * math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        sc = sinc(a)
        c, s = math.cos(a), hh * sc
        p0, p1, p2, p3 = c, s * u0, s * u1, s * u2  # dq; F_x = right_matrix(dq)
        # F_u = L(x) d(dq)/du = v u^T + (hh sinc) L3(x), v = r0 x + c2 L3(x) u
        x0, x1, x2, x3 = self.x.tolist()
        r0, c2 = -hh * hh * sc, hh * hh * hh * dsinc_over_a(a)
        l0, l1 = -x1 * u0 - x2 * u1 - x3 * u2, x0 * u0 - x3 * u1 + x2 * u2  # L3(x) u
        l2, l3_ = x3 * u0 + x0 * u1 - x1 * u2, -x2 * u0 + x1 * u1 + x0 * u2
        v0, v1, v2, v3 = r0 * x0 + c2 * l0, r0 * x1 + c2 * l1, r0 * x2 + c2 * l2, r0 * x3 + c2 * l3_
        A = np.fromiter(
            (
                p0, -p1, -p2, -p3, v0 * u0 - s * x1, v0 * u1 - s * x2, v0 * u2 - s * x3,
                p1, p0, p3, -p2, v1 * u0 + s * x0, v1 * u1 - s * x3, v1 * u2 + s * x2,
                p2, -p3, p0, p1, v2 * u0 + s * x3, v2 * u1 + s * x0, v2 * u2 - s * x1,
                p3, p2, -p1, p0, v3 * u0 - s * x2, v3 * u1 + s * x1, v3 * u2 + s * x0,
            ),
            float,
            28,
        ).reshape(4, 7)  # [F_x F_u], rows  # fmt: skip
        self.Fu = A[:, 4:]
        self.x_pred = self.x = np.array(
            (
                p0 * x0 - p1 * x1 - p2 * x2 - p3 * x3,
                p1 * x0 + p0 * x1 + p3 * x2 - p2 * x3,
                p2 * x0 - p3 * x1 + p0 * x2 + p1 * x3,
                p3 * x0 + p2 * x1 - p1 * x2 + p0 * x3,
            )
        )  # F_x x
        B = self._B7
        B[:4, :4] = self.P
        B[4:, 4:] = self.eta_u
        P = A.dot(B).dot(A.T)  # ndarray.dot: same product as @, less call overhead on small arrays
        P += self.q0  # eq. 2.18a
        self.P = P

    # -- correction (eq. 2.19)
    def comparison(self, acc: Sequence[float], mag: Sequence[float] | None, weight: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:  # noqa: E501
        """y (5), R (5x5), S (4x5 or None when zero) and the kind ('full' or 'gravity_only')."""
        xs = self.x.tolist()
        R = self.r0.copy()
        if mag is not None:
            qt, tb, cm = self.triad.quaternion_jacobian_parts(acc, mag)
            if qt[0] * xs[0] + qt[1] * xs[1] + qt[2] * xs[2] + qt[3] * xs[3] < 0.0:  # erratum 5
                qt = (-qt[0], -qt[1], -qt[2], -qt[3])
            w, qx, qy, qz = qt[0] * 0.5, qt[1] * 0.5, qt[2] * 0.5, qt[3] * 0.5
            # M = -1/2 L3(q) T_b (4x3), rows of -1/2 L3(q): (qx, qy, qz), (-w, qz, -qy), (-qz, -w, qx), (qy, -qx, -w)
            (t00, t01, t02), (t10, t11, t12), (t20, t21, t22) = tb
            c1, c2, c3 = cm
            Z = np.fromiter(
                (
                    qx * t00 + qy * t10 + qz * t20, qx * t01 + qy * t11 + qz * t21, qx * t02 + qy * t12 + qz * t22, 0.0, 0.0, 0.0,
                    -w * t00 + qz * t10 - qy * t20, -w * t01 + qz * t11 - qy * t21, -w * t02 + qz * t12 - qy * t22, 0.0, 0.0, 0.0,
                    -qz * t00 - w * t10 + qx * t20, -qz * t01 - w * t11 + qx * t21, -qz * t02 - w * t12 + qx * t22, 0.0, 0.0, 0.0,
                    qy * t00 - qx * t10 - w * t20, qy * t01 - qx * t11 - w * t21, qy * t02 - qx * t12 - w * t22, 0.0, 0.0, 0.0,
                    *c1, *c2, *c3,
                ),
                float,
                42,
            ).reshape(7, 6)  # [M 0; C], rows  # fmt: skip
            Gs = Z[:4, :3].dot(Z[4:])  # eq. 2.17a: -1/2 L3(q) dphi/ds, dphi/ds = T_b C
            R[:4, :4] += Gs.dot(self.eta_s).dot(Gs.T)  # eq. 2.19b
            S = None  # eq. 2.19c with G_u = 0
            kind = "full"
        else:
            m_pred = rotate_to_body(xs, self.triad.m_ref)
            qt, j1, j2, r1 = self.triad.gravity_only(acc, m_pred)
            if qt[0] * xs[0] + qt[1] * xs[1] + qt[2] * xs[2] + qt[3] * xs[3] < 0.0:
                qt = (-qt[0], -qt[1], -qt[2], -qt[3])
            L = np.array(l3(qt)) * -0.5
            Ga = L.dot(j1)
            Gx = L.dot(j2).dot(jac_rotate_to_body(xs, self.triad.m_ref))
            Gu = Gx.dot(self.Fu)  # y depends on u through x_pred
            t = L.dot(r1)  # heading (rotation about gravity) direction of y
            R[:4, :4] += Ga.dot(self.eta_a).dot(Ga.T) + Gu.dot(self.eta_u).dot(Gu.T) + self.heading_var * np.outer(t, t)
            S = None
            if self.use_s:
                S = np.zeros((4, 5))
                S[:, :4] = self.Fu.dot(self.eta_u).dot(Gu.T)  # eq. 2.19c
            kind = "gravity_only"
        if weight != 1.0:
            R *= weight  # de-weighting (gates); S is a cross-covariance with the prediction, kept
        y = np.array((qt[0], qt[1], qt[2], qt[3], 1.0))
        return y, R, S, kind

    def correct(self, acc: Sequence[float], mag: Sequence[float] | None, weight: float = 1.0) -> str:
        """One correction; raises TriadError for unusable vectors (state untouched).

        Joseph form as one product: with A = [I-KH, K] and B = [[P, -S], [-S^T, R]],
        A B A^T = (I-KH) P (I-KH)^T + K R K^T - (I-KH) S K^T - K S^T (I-KH)^T.
        """
        y, R, S, kind = self.comparison(acc, mag, weight)
        x0, x1, x2, x3 = self.x.tolist()
        nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3)
        E = self._E  # [[I4, 0], [H_x, -I5]]
        E[8, :4] = (x0 / nx, x1 / nx, x2 / nx, x3 / nx)  # H_x row 5 = x^T/|x|, eq. 3.12
        B = self._B9
        B[:4, :4] = self.P
        B[4:, 4:] = R
        if S is not None:
            np.negative(S, out=B[:4, 4:])
            B[4:, :4] = B[:4, 4:].T
            self._b9_has_s = True
        elif self._b9_has_s:
            B[:4, 4:] = 0.0
            B[4:, :4] = 0.0
            self._b9_has_s = False
        # with Eb = [H_x, -I5]: T = B Eb^T = [P H^T + S; -(S^T H^T + R)], Eb T = H P H^T + H S + S^T H^T + R
        Eb = self._Eb
        T = B.dot(Eb.T)
        _, Kt, info = _posv(Eb.dot(T), T[:4].T)  # K^T = Sinn^-1 (P H^T + S)^T  (Cholesky, eq. 2.19d)
        if info != 0:
            raise np.linalg.LinAlgError(f"innovation covariance not positive definite (posv info {info})")
        K = Kt.T
        y0, y1, y2, y3, _ = y.tolist()
        self.last_y = y[:4]
        d0, d1, d2, d3 = (K.dot((y0 - x0, y1 - x1, y2 - x2, y3 - x3, 1.0 - nx))).tolist()  # eq. 2.19e with y - h(x)
        x0, x1, x2, x3 = x0 + d0, x1 + d1, x2 + d2, x3 + d3
        A = self._Et - K.dot(Eb)  # [I-KH, K]
        P = A.dot(B).dot(A.T)  # eq. 2.19f (Joseph), generalised to S != 0
        P = P + P.T  # exactly symmetric
        P *= 0.5
        self.P = P
        nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3)
        self.x = np.array((x0 / nx, x1 / nx, x2 / nx, x3 / nx))
        self.S_last = S
        return kind

    def update(self, gyr: Sequence[float], acc: Sequence[float] | None, mag: Sequence[float] | None, dt: float) -> np.ndarray:
        """Predict with ``gyr`` over ``dt`` and correct with ``acc`` (+ ``mag`` if given)."""
        self.predict(gyr, dt)
        if acc is not None:
            with contextlib.suppress(TriadError):
                self.correct(acc, mag)
        return self.x


__all__ = [
    "CEKF",
    "TriadError",
    "ddq_du",
    "delta_q",
    "dsinc_over_a",
    "eye_plus_ones",
    "f",
    "h",
    "jac_fu",
    "jac_fx",
    "jac_hx",
    "jac_rotate_to_body",
    "left_matrix",
    "right_matrix",
    "rotate_to_body",
    "sinc",
]
