"""``estimator.type: madgwick``: a Madgwick-style attitude filter as a heli rig plug-in.

Gyro propagation q <- q * exp((w - b) dt) and a fixed-rate gradient step towards the measured
specific force and field: with v = R(q)^T d the predicted body vector of a reference unit vector d
(gravity up, the field) and s the measured one (unit), the gradient of |v - s|^2 / 2 over a body
rotation is v x s, so the step is beta dt (s x v) / |s x v| summed over the two (field weight
``mag_weight``); no step when they agree. Alignment (gyro bias, references, the initial attitude)
is heli_estimator.base.EstimatorBase's. A missing field: gravity-only step (counted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from heli_estimator.base import ConfigBlock, EstimatorBase, Vec3
from heli_msgs_py import quaternion as quat


@dataclass
class MadgwickConfig(ConfigBlock):
    """Parameters ``madgwick.<field>``."""

    beta: float = 0.02  # rad/s, rate of the gradient step
    mag_weight: float = 0.5  # weight of the field term against gravity's
    p_std: float = 1e-3  # published quaternion std (constant covariance, quaternion units)

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {"beta": (0.0, 10.0), "mag_weight": (0.0, 10.0), "p_std": (1e-9, 1.0)}
    LIVE: ClassVar[frozenset[str]] = frozenset({"beta", "mag_weight", "p_std"})
    DESCR: ClassVar[dict[str, str]] = {"beta": "rad/s, gradient step rate", "mag_weight": "field term weight (gravity 1)",
                                       "p_std": "published quaternion std (constant)"}


class MadgwickEstimator(EstimatorBase):
    """See the module docstring."""

    type_name: ClassVar[str] = "madgwick"

    @classmethod
    def default_config(cls) -> MadgwickConfig:
        return MadgwickConfig()

    def _finish_alignment(self) -> None:
        n = max(self._n, 1)
        self.bias = (self._sum[0] / n).tolist()
        g = self._sum[1] / n
        m = self._sum[2] / self._nm if self._nm > 0 else None
        g_ref, m_ref, m = self._references(g, m)
        self.refs = (np.asarray(g_ref, float), np.asarray(m_ref, float))
        self.q = np.array([1.0, 0.0, 0.0, 0.0]) if self.common.reference_frame == "rig" else quat.normalize(self.triad.update(g, m))
        self._load()
        self.aligned = True

    def _load(self) -> None:
        self.P = np.eye(4) * self.config.p_std**2

    def _update(self, g: Vec3, a: Vec3 | None, m: Vec3 | None, dt: float) -> None:
        b = self.bias
        step = np.array([(g[0] - b[0]) * dt, (g[1] - b[1]) * dt, (g[2] - b[2]) * dt])
        grad = np.zeros(3)
        Rt = quat.to_matrix(self.q).T
        if a is not None:
            grad += _term(Rt @ self.refs[0], a, 1.0)
            if m is not None and self.mag_ref_ok:
                grad += _term(Rt @ self.refs[1], m, self.config.mag_weight)
                self.info.correction = "full"
            else:
                self._count("gravity_only")
                self.info.correction = "gravity_only"
        norm = float(np.linalg.norm(grad))
        if norm > 1e-12:
            step += self.config.beta * dt * grad / norm
        self.q = quat.normalize(quat.multiply(self.q, quat.from_rotvec(step)))
        self.P = np.eye(4) * self.config.p_std**2


def _term(v: np.ndarray, s: Vec3, weight: float) -> np.ndarray:
    """weight * (s x v) with s normalised: the descent direction for one reference vector."""
    su = np.asarray(s, float) / math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
    return weight * np.cross(su, v)
