"""ZYX Euler-angle kinematics (FLU body, roll-pitch-yaw): Euler rates <-> body rates; no ROS.

    roll'  = p + sin(roll) tan(pitch) q + cos(roll) tan(pitch) r        (euler_rates)
    pitch' = cos(roll) q - sin(roll) r
    yaw'   = (sin(roll) q + cos(roll) r) / cos(pitch)

    p = roll' - sin(pitch) yaw'                                          (body_rates, its inverse)
    q = cos(roll) pitch' + sin(roll) cos(pitch) yaw'
    r = -sin(roll) pitch' + cos(roll) cos(pitch) yaw'

Angles in rad, rates in rad/s; arrays of shape (..., 3) (one row per sample) or (3,).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def euler_rates(rpy: ArrayLike, w: ArrayLike) -> np.ndarray:
    """ZYX Euler-angle rates (roll', pitch', yaw') of FLU body rates ``w`` at attitude ``rpy``."""
    rpy, w = np.asarray(rpy, dtype=float), np.asarray(w, dtype=float)
    sr, cr = np.sin(rpy[..., 0]), np.cos(rpy[..., 0])
    tp, cp = np.tan(rpy[..., 1]), np.cos(rpy[..., 1])
    p, q, r = w[..., 0], w[..., 1], w[..., 2]
    return np.stack([p + sr * tp * q + cr * tp * r, cr * q - sr * r, (sr * q + cr * r) / cp], axis=-1)


def body_rates(rpy: ArrayLike, euler_dot: ArrayLike) -> np.ndarray:
    """FLU body rates (p, q, r) of ZYX Euler-angle rates ``euler_dot`` at attitude ``rpy`` (inverse of :func:`euler_rates`)."""
    rpy, de = np.asarray(rpy, dtype=float), np.asarray(euler_dot, dtype=float)
    sr, cr = np.sin(rpy[..., 0]), np.cos(rpy[..., 0])
    sp, cp = np.sin(rpy[..., 1]), np.cos(rpy[..., 1])
    dr, dp, dy = de[..., 0], de[..., 1], de[..., 2]
    return np.stack([dr - sp * dy, cr * dp + sr * cp * dy, -sr * dp + cr * cp * dy], axis=-1)
