"""TRIAD attitude from two vector observations (thesis 2.5, 3.5.1), pure Python floats.

Convention (heli_msgs_py.quaternion): scalar-first Hamilton ``q = [w, x, y, z]``
mapping body vectors into the reference frame, ``v_n = R(q) v_b``. Both triads are
built the same way from two vectors (v1, v2)::

    r1 = v1 / |v1|,  r2 = (v1 x v2) / |v1 x v2|,  r3 = r1 x r2          (eq. 2.9b-d)

and ``R = T_n T_b^T`` with ``T = [r1 r2 r3]`` (eq. 2.9a transposed: 2.9a is the
reference->body DCM). Two variants of (v1, v2), built from the specific force ``a``
(gravity direction, "up" in FLU) and the magnetic field ``m``:

- ``symmetric`` (eq. 2.9, the thesis): v1 = a^ + m^, v2 = a^ - m^ (normalised inputs),
  so both observations share the error;
- ``black`` (Black 1964): v1 = a, v2 = m, gravity is reproduced exactly and the
  magnetometer only fixes the heading about it.

Jacobians are analytic: a perturbation of the body triad ``T_b -> (I + [phi]x) T_b``
gives ``R -> R (I - [phi]x)``, i.e. ``q -> q * [1, -phi/2]``, so
``dq/ds = -1/2 L3(q) dphi/ds`` with ``L3(q)`` the last three columns of the left
product matrix of q. ``dphi/dv1``, ``dphi/dv2`` follow from the triad construction
(tested against central finite differences).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

VARIANTS = ("symmetric", "black")
MIN_NORM = 1e-12  # below this a vector is "zero"
MIN_SIN = 1e-3  # |v1^ x v2^| below this: (anti)parallel observations, no attitude

Vec = tuple[float, float, float]


class TriadError(ValueError):
    """The observation pair does not define an attitude (zero, non-finite or parallel)."""


def _norm(v: Sequence[float]) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _cross(a: Sequence[float], b: Sequence[float]) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _unit(v: Sequence[float], what: str) -> tuple[Vec, float]:
    n = _norm(v)
    if not (n > MIN_NORM and math.isfinite(n)):
        raise TriadError(f"{what} has zero or non-finite norm ({n})")
    return (v[0] / n, v[1] / n, v[2] / n), n


def triad_basis(v1: Sequence[float], v2: Sequence[float]) -> tuple[Vec, Vec, Vec, float, float]:
    """Orthonormal triad (r1, r2, r3) of eq. 2.9b-d plus |v1| and |v1 x v2|."""
    r1, n1 = _unit(v1, "first TRIAD vector")
    c = _cross(v1, v2)
    nc = _norm(c)
    n2 = _norm(v2)
    if not (n2 > MIN_NORM and nc > MIN_SIN * n1 * n2):
        raise TriadError("TRIAD vectors are (anti)parallel or the second one is zero")
    r2 = (c[0] / nc, c[1] / nc, c[2] / nc)
    return r1, r2, _cross(r1, r2), n1, nc


def variant_vectors(variant: str, a: Sequence[float], m: Sequence[float]) -> tuple[Vec, Vec]:
    """(v1, v2) of a TRIAD variant from specific force ``a`` and field ``m``."""
    if variant == "black":
        return (a[0], a[1], a[2]), (m[0], m[1], m[2])
    au, _ = _unit(a, "accelerometer vector")
    mu, _ = _unit(m, "magnetometer vector")
    return (au[0] + mu[0], au[1] + mu[1], au[2] + mu[2]), (au[0] - mu[0], au[1] - mu[1], au[2] - mu[2])


def quat_from_triads(tn: tuple[Vec, Vec, Vec], tb: tuple[Vec, Vec, Vec]) -> tuple[float, float, float, float]:
    """Unit quaternion of ``R = T_n T_b^T`` (Shepperd's method), w >= 0."""
    (a1, a2, a3), (b1, b2, b3) = tn, tb
    r = (
        (a1[0] * b1[0] + a2[0] * b2[0] + a3[0] * b3[0], a1[0] * b1[1] + a2[0] * b2[1] + a3[0] * b3[1], a1[0] * b1[2] + a2[0] * b2[2] + a3[0] * b3[2]),  # noqa: E501
        (a1[1] * b1[0] + a2[1] * b2[0] + a3[1] * b3[0], a1[1] * b1[1] + a2[1] * b2[1] + a3[1] * b3[1], a1[1] * b1[2] + a2[1] * b2[2] + a3[1] * b3[2]),  # noqa: E501
        (a1[2] * b1[0] + a2[2] * b2[0] + a3[2] * b3[0], a1[2] * b1[1] + a2[2] * b2[1] + a3[2] * b3[1], a1[2] * b1[2] + a2[2] * b2[2] + a3[2] * b3[2]),  # noqa: E501
    )
    return quat_from_matrix(r)


def quat_from_matrix(r: Sequence[Sequence[float]]) -> tuple[float, float, float, float]:
    """Shepperd's method on a 3x3 rotation matrix (nested sequences), canonical w >= 0."""
    tr = r[0][0] + r[1][1] + r[2][2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s
    elif r[0][0] > r[1][1] and r[0][0] > r[2][2]:
        s = 2.0 * math.sqrt(1.0 + r[0][0] - r[1][1] - r[2][2])
        w, x, y, z = (r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s
    elif r[1][1] > r[2][2]:
        s = 2.0 * math.sqrt(1.0 + r[1][1] - r[0][0] - r[2][2])
        w, x, y, z = (r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2][2] - r[0][0] - r[1][1])
        w, x, y, z = (r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return w / n, x / n, y / n, z / n


def l3(q: Sequence[float]) -> list[list[float]]:
    """Last three columns of the left product matrix: ``q * [0, v] = L3(q) v`` (4x3)."""
    w, x, y, z = q
    return [[-x, -y, -z], [w, -z, y], [z, w, -x], [-y, x, w]]


def phi_jacobians(
    basis: tuple[Vec, Vec, Vec, float, float], v1: Sequence[float], v2: Sequence[float]
) -> tuple[list[list[float]], list[list[float]]]:
    """d(phi)/d(v1), d(phi)/d(v2) (3x3 each): body-triad rotation per change of v1, v2.

    phi = r1 (r3.dc)/|c| - r2 (r3.dv1)/|v1| + r3 (r2.dv1)/|v1|, c = v1 x v2.
    """
    r1, r2, r3, n1, nc = basis
    p = _cross(v2, r3)  # r3.(dv1 x v2) = (v2 x r3).dv1
    t = _cross(r3, v1)  # r3.(v1 x dv2) = (r3 x v1).dv2
    j1 = [[r1[i] * p[k] / nc + (r3[i] * r2[k] - r2[i] * r3[k]) / n1 for k in range(3)] for i in range(3)]
    j2 = [[r1[i] * t[k] / nc for k in range(3)] for i in range(3)]
    return j1, j2


class Triad:
    """TRIAD estimator with fixed reference vectors (``update()`` like the ``ahrs`` package).

    ``g_ref``, ``m_ref`` are the specific-force and field directions in the reference
    frame (rig: the averaged body vectors of the alignment window; ENU: up and
    magnetic north with the dip).
    """

    def __init__(self, g_ref: Sequence[float], m_ref: Sequence[float], variant: str = "symmetric") -> None:
        if variant not in VARIANTS:
            raise ValueError(f"TRIAD variant must be one of {VARIANTS}, got {variant!r}")
        self.variant = variant
        self.g_ref = tuple(float(x) for x in g_ref)
        self.m_ref = tuple(float(x) for x in m_ref)
        v1, v2 = variant_vectors(variant, self.g_ref, self.m_ref)
        self.tn = triad_basis(v1, v2)[:3]
        # Black triad of the references, for the gravity-only pseudo-TRIAD
        self.tn_black = triad_basis(self.g_ref, self.m_ref)[:3]

    def update(self, acc: Sequence[float], mag: Sequence[float]) -> np.ndarray:
        """Quaternion (w >= 0) body -> reference from one accel/mag pair."""
        v1, v2 = variant_vectors(self.variant, acc, mag)
        return np.array(quat_from_triads(self.tn, triad_basis(v1, v2)[:3]))

    def quaternion_jacobian(self, acc: Sequence[float], mag: Sequence[float]) -> tuple[tuple[float, ...], np.ndarray]:
        """TRIAD quaternion and dphi/ds (3x6 numpy, s = [a, m]); dq/ds = -1/2 L3(q) dphi/ds."""
        q, tb, c = self.quaternion_jacobian_parts(acc, mag)
        return q, np.array(tb) @ np.array(c)

    def quaternion_jacobian_parts(self, acc: Sequence[float], mag: Sequence[float]) -> tuple[tuple[float, ...], tuple, tuple]:
        """TRIAD quaternion, T_b (3x3 rows) and C (3x6 rows) with dphi/ds = T_b C (plain floats).

        Written out for speed: C's rows are along r1, r2, r3 (see :func:`phi_jacobians`;
        the normalisation of a and m in the symmetric variant is the projector
        (I - u u^T)/|v|).
        """
        ax, ay, az = acc
        mx, my, mz = mag
        na = math.sqrt(ax * ax + ay * ay + az * az)
        nm = math.sqrt(mx * mx + my * my + mz * mz)
        if not (na > MIN_NORM and nm > MIN_NORM and math.isfinite(na + nm)):
            raise TriadError("zero or non-finite accelerometer / magnetometer vector")
        sym = self.variant == "symmetric"
        if sym:
            ux, uy, uz = ax / na, ay / na, az / na
            wx, wy, wz = mx / nm, my / nm, mz / nm
            v10, v11, v12 = ux + wx, uy + wy, uz + wz
            v20, v21, v22 = ux - wx, uy - wy, uz - wz
        else:
            v10, v11, v12 = ax, ay, az
            v20, v21, v22 = mx, my, mz
        # triad_basis / _cross inlined (hot path)
        n1 = math.sqrt(v10 * v10 + v11 * v11 + v12 * v12)
        c0, c1_, c2_ = v11 * v22 - v12 * v21, v12 * v20 - v10 * v22, v10 * v21 - v11 * v20
        nc = math.sqrt(c0 * c0 + c1_ * c1_ + c2_ * c2_)
        n2 = math.sqrt(v20 * v20 + v21 * v21 + v22 * v22)
        if not (n1 > MIN_NORM and n2 > MIN_NORM and nc > MIN_SIN * n1 * n2):
            raise TriadError("TRIAD vectors are (anti)parallel or zero")
        r10, r11, r12 = v10 / n1, v11 / n1, v12 / n1
        r20, r21, r22 = c0 / nc, c1_ / nc, c2_ / nc
        r30, r31, r32 = r11 * r22 - r12 * r21, r12 * r20 - r10 * r22, r10 * r21 - r11 * r20
        q = quat_from_triads(self.tn, ((r10, r11, r12), (r20, r21, r22), (r30, r31, r32)))
        p0, p1, p2 = v21 * r32 - v22 * r31, v22 * r30 - v20 * r32, v20 * r31 - v21 * r30  # v2 x r3
        t0, t1, t2 = r31 * v12 - r32 * v11, r32 * v10 - r30 * v12, r30 * v11 - r31 * v10  # r3 x v1
        if sym:
            # A = J1 + J2 projected by (I - u u^T)/|a|, B = J1 - J2 by (I - w w^T)/|m|
            pa0, pa1, pa2 = p0 + t0, p1 + t1, p2 + t2
            pm0, pm1, pm2 = p0 - t0, p1 - t1, p2 - t2
            ka, km = 1.0 / (nc * na), 1.0 / (nc * nm)
            la, lm = 1.0 / (n1 * na), 1.0 / (n1 * nm)
            da = pa0 * ux + pa1 * uy + pa2 * uz
            d2a = r20 * ux + r21 * uy + r22 * uz
            d3a = r30 * ux + r31 * uy + r32 * uz
            dm = pm0 * wx + pm1 * wy + pm2 * wz
            d2m = r20 * wx + r21 * wy + r22 * wz
            d3m = r30 * wx + r31 * wy + r32 * wz
            c = (
                (ka * (pa0 - da * ux), ka * (pa1 - da * uy), ka * (pa2 - da * uz),
                 km * (pm0 - dm * wx), km * (pm1 - dm * wy), km * (pm2 - dm * wz)),
                (-la * (r30 - d3a * ux), -la * (r31 - d3a * uy), -la * (r32 - d3a * uz),
                 -lm * (r30 - d3m * wx), -lm * (r31 - d3m * wy), -lm * (r32 - d3m * wz)),
                (la * (r20 - d2a * ux), la * (r21 - d2a * uy), la * (r22 - d2a * uz),
                 lm * (r20 - d2m * wx), lm * (r21 - d2m * wy), lm * (r22 - d2m * wz)),
            )
        else:
            c = (
                (p0 / nc, p1 / nc, p2 / nc, t0 / nc, t1 / nc, t2 / nc),
                (-r30 / n1, -r31 / n1, -r32 / n1, 0.0, 0.0, 0.0),
                (r20 / n1, r21 / n1, r22 / n1, 0.0, 0.0, 0.0),
            )
        tb = ((r10, r20, r30), (r11, r21, r31), (r12, r22, r32))
        return q, tb, c

    def gravity_only(self, acc: Sequence[float], m_pred: Sequence[float]) -> tuple[tuple[float, ...], list[list[float]], list[list[float]], Vec]:  # noqa: E501
        """Black TRIAD on the measured ``acc`` and a *predicted* body field ``m_pred``.

        The heading is the prediction's, the tilt the accelerometer's (the
        gravity-only correction when the magnetometer is missing or gated).
        Returns q, dphi/da (3x3), dphi/dm_pred (3x3) and r1 (body gravity axis).
        """
        basis = triad_basis(acc, m_pred)
        q = quat_from_triads(self.tn_black, basis[:3])
        j1, j2 = phi_jacobians(basis, acc, m_pred)
        return q, j1, j2, basis[0]
