"""``estimator.type: gyro_only``: gyro propagation (eq. 2.8a) from the aligned attitude, no correction.

The alignment window gives the gyro bias (its mean rate) and, in ENU, the initial attitude
(TRIAD of its means); then q_{k+1} = q_k * dq((w - b) dt) with the CEKF's covariance propagation.
Drifts (the thesis, procedure 1); review.py runs it offline as the imu/rpy/gyro reference.
Config block ``gyro_only.*`` (:class:`GyroOnlyConfig`).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import ClassVar

from heli_estimator.base import ConfigBlock, Vec3, check_pairs
from heli_estimator.cekf import eye_plus_ones
from heli_estimator.cekf_estimator import PAIR_DESCR, PAIR_RANGES, CekfBase
from heli_estimator.triad import TriadError


@dataclass
class GyroOnlyConfig(ConfigBlock):
    """Parameters ``gyro_only.<field>`` of cekf_node (meaning as in the cekf block)."""

    p0: tuple[float, float] = (1e-6, 0.0)  # P after alignment, quaternion units^2
    q0: tuple[float, float] = (2e-9, 0.0)  # Q0 added every prediction
    eta_u: tuple[float, float] = (4.4e-5, 0.0)  # gyro covariance, (rad/s)^2

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {k: PAIR_RANGES[k] for k in ("p0", "q0", "eta_u")}
    LIVE: ClassVar[frozenset[str]] = frozenset({"q0", "eta_u"})
    DESCR: ClassVar[dict[str, str]] = PAIR_DESCR

    def _check(self) -> str | None:
        return check_pairs(self, {"p0": 4, "q0": 4, "eta_u": 3})


class GyroOnlyEstimator(CekfBase):
    """Integration of the bias-corrected gyro (``self.filter``: the CEKF's prediction only)."""

    type_name: ClassVar[str] = "gyro_only"

    @classmethod
    def default_config(cls) -> GyroOnlyConfig:
        return GyroOnlyConfig()

    def _load(self) -> None:
        if self.filter is not None:
            self.filter.q0 = eye_plus_ones(4, *self.config.q0)
            self.filter.eta_u = eye_plus_ones(3, *self.config.eta_u)

    def _update(self, g: Vec3, a: Vec3 | None, m: Vec3 | None, dt: float) -> None:
        b = self.bias
        flt = self.filter
        assert flt is not None and self.triad is not None
        flt.predict((g[0] - b[0], g[1] - b[1], g[2] - b[2]), dt)
        if a is not None and m is not None:
            with contextlib.suppress(TriadError):  # the imu/rpy/raw debug output
                self.info.triad_q = self.triad.update(a, m)
        self.q = flt.x
        self.P = flt.P
