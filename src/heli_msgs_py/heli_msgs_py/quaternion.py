"""Quaternion and ZYX Euler helpers (pure numpy, no ROS).

Convention used everywhere in heli rig:
- Hamilton product, scalar-first ``q = [w, x, y, z]`` in numpy code; messages carry
  ``x, y, z, w`` and are converted only in :mod:`heli_msgs_py.convert`.
- ``q`` is the orientation of the body in the reference frame: it maps body-frame
  vectors into the reference frame, ``v_ref = R(q) @ v_body``.
- Euler angles are ZYX (yaw psi about z, then pitch theta about the new y, then roll
  phi about the new x): ``R = Rz(psi) @ Ry(theta) @ Rx(phi)`` (thesis eq. 3.21,
  erratum 15: phi roll x, theta pitch y, psi yaw z).
"""

from __future__ import annotations

import math

import numpy as np

from heli_msgs_py.units import wrap_angle

NORM_TOL = 1e-6  # accepted | |q| - 1 | for "unit" input


class QuaternionError(ValueError):
    """A quaternion argument is not finite or not of unit norm."""


def check_unit(q: np.ndarray, tol: float = NORM_TOL) -> np.ndarray:
    """Return ``q`` as a float array after checking it is finite and of unit norm.

    Works on ``(4,)`` or ``(N, 4)`` arrays. Raises :class:`QuaternionError` with the
    offending norm otherwise.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 4:
        raise QuaternionError(f"quaternion must have 4 components, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise QuaternionError(f"quaternion has non-finite components: {q}")
    n = np.linalg.norm(q, axis=-1)
    bad = np.abs(n - 1.0) > tol
    if np.any(bad):
        raise QuaternionError(
            f"quaternion is not unit norm (|q| = {np.atleast_1d(n)[np.atleast_1d(bad)][0]:.9g}, tolerance {tol:g}); normalise it first"
        )
    return q


def normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion along ``q``; raises on zero or non-finite input."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(q)) or np.any(n < 1e-12):
        raise QuaternionError(f"cannot normalise quaternion {q}")
    return q / n


def canonical(q: np.ndarray) -> np.ndarray:
    """Sign-canonical form: the one of ``q``, ``-q`` with ``w >= 0``.

    Ties at ``w == 0`` are broken by the first non-zero of x, y, z being positive.
    """
    q = np.array(q, dtype=float)
    flat = q.reshape(-1, 4)
    for row in flat:
        for c in row:
            if c != 0.0:
                if c < 0.0:
                    row *= -1.0
                break
    return flat.reshape(q.shape)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """Scalar-first -> scalar-last."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """Scalar-last -> scalar-first."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p * q`` (scalar-first, broadcasts over leading axes)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (= inverse for unit quaternions)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``R(q)`` (body -> reference) of a unit quaternion, ``(..., 3, 3)``."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    r = np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return r.reshape((*q.shape[:-1], 3, 3))


def from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (canonical sign) of a rotation matrix, via scipy."""
    from scipy.spatial.transform import Rotation

    return canonical(Rotation.from_matrix(r).as_quat(scalar_first=True))


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate body vector(s) ``v`` into the reference frame: ``R(q) @ v``."""
    return np.einsum("...ij,...j->...i", to_matrix(q), np.asarray(v, dtype=float))


def from_euler_zyx(roll: np.ndarray | float, pitch: np.ndarray | float, yaw: np.ndarray | float) -> np.ndarray:
    """Quaternion of ZYX Euler angles (rad): ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    hr, hp, hy = (np.asarray(a, dtype=float) * 0.5 for a in (roll, pitch, yaw))
    cr, sr = np.cos(hr), np.sin(hr)
    cp, sp = np.cos(hp), np.sin(hp)
    cy, sy = np.cos(hy), np.sin(hy)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def to_euler_zyx(q: np.ndarray, check: bool = True) -> np.ndarray:
    """ZYX Euler angles ``[roll, pitch, yaw]`` (rad) of unit quaternion(s).

    roll, yaw in (-pi, pi], pitch in [-pi/2, pi/2]. At pitch = +-90 deg (gimbal
    lock) roll is set to 0 and the whole rotation about z is put in yaw, so the
    angles still reproduce the rotation.
    """
    q = check_unit(q) if check else np.asarray(q, dtype=float)
    if q.shape == (4,):  # one quaternion (every loop sample): plain floats, same formulas
        return np.array(_euler_zyx_one(*q.tolist()))
    w, x, y, z = np.moveaxis(q, -1, 0)
    s = np.clip(2.0 * (w * y - x * z), -1.0, 1.0)
    pitch = np.arcsin(s)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    lock = np.abs(s) > 1.0 - 1e-12
    if np.any(lock):
        # R = Rz(yaw) Ry(+-90): only yaw -+ roll is defined; take roll = 0.
        yaw_lock = -2.0 * np.sign(s) * np.arctan2(x, w)
        roll = np.where(lock, 0.0, roll)
        yaw = np.where(lock, wrap_angle(yaw_lock), yaw)
        pitch = np.where(lock, np.sign(s) * np.pi / 2.0, pitch)
    return np.stack([roll, pitch, yaw], axis=-1)


def _euler_zyx_one(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """:func:`to_euler_zyx` of one quaternion with math on floats (incl. the gimbal-lock rule)."""
    s = min(max(2.0 * (w * y - x * z), -1.0), 1.0)
    if abs(s) > 1.0 - 1e-12:
        yaw = -2.0 * math.copysign(1.0, s) * math.atan2(x, w)
        return 0.0, math.copysign(math.pi / 2.0, s), wrap_angle(yaw)
    return (math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)), math.asin(s),
            math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def angle_between(p: np.ndarray, q: np.ndarray) -> np.ndarray | float:
    """Rotation angle (rad, in [0, pi]) of ``p^-1 q``; sign of q does not matter."""
    d = np.abs(np.sum(np.asarray(p, dtype=float) * np.asarray(q, dtype=float), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def from_rotvec(v: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector (rad), finite at |v| -> 0."""
    v = np.asarray(v, dtype=float)
    a = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * a
    # sin(a/2)/a with its series near 0
    k = np.where(a > 1e-8, np.sin(half) / np.where(a > 1e-8, a, 1.0), 0.5 - a * a / 48.0)
    return np.concatenate([np.cos(half), k * v], axis=-1)
