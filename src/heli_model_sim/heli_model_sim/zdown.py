"""The one conversion between the thesis' z-down frames and REP-103 FLU (DESIGN.md, Frames).

Thesis frames (section 3.6): x forward, y right, z down, for both the rig frame O_0
and the body. FLU: x forward, y left, z up. The two differ by a rotation of pi about
x, T = diag(1, -1, -1), so R_flu = T R_zdown T:

- vectors (rates, forces, fields): (x, y, z) -> (x, -y, -z)
- quaternion (wxyz, body -> rig): (w, x, y, z) -> (w, x, -y, -z)
- ZYX angles: roll -> roll, pitch -> -pitch, yaw -> -yaw

Every map is its own inverse.
"""

from __future__ import annotations

from collections.abc import Sequence


def vec(v: Sequence[float]) -> tuple[float, float, float]:
    """Body or rig vector z-down <-> FLU."""
    return (float(v[0]), -float(v[1]), -float(v[2]))


def quat(q: Sequence[float]) -> tuple[float, float, float, float]:
    """Scalar-first quaternion (body -> rig) z-down <-> FLU."""
    return (float(q[0]), float(q[1]), -float(q[2]), -float(q[3]))


def rpy(a: Sequence[float]) -> tuple[float, float, float]:
    """ZYX [roll, pitch, yaw] z-down <-> FLU."""
    return (float(a[0]), -float(a[1]), -float(a[2]))
