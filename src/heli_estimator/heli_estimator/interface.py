"""The Estimator role (issue 13): what the estimator node and the batch API need from an attitude filter.

Pure Python (no rclpy). An implementation is one module with a class satisfying
:class:`Estimator` (usually a subclass of ``heli_estimator.base.EstimatorBase``) and its own
config block (a ``heli_estimator.base.ConfigBlock`` dataclass), registered by one line in a
distribution's entry-point group ``heli_rig.estimators`` under the name ``estimator.type`` selects
(heli_estimator.registry; class side in docs/ARCHITECTURE.md).
"""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from heli_estimator.triad import Triad, TriadError


class StepInfo:
    """What happened on the last sample.

    ``correction``: full | gravity_only | heading_only (eskf) | none | aligning; ``event``: the last
    input fault / gate event of the sample; ``triad_q``: the TRIAD (or gravity-only) quaternion of the
    sample (the imu/rpy/raw debug output; in eskf computed only when read).
    """

    __slots__ = ("_lazy", "_triad_q", "correction", "event", "weight")

    def __init__(self, correction: str = "none") -> None:
        self.correction = correction
        self.weight = 1.0
        self.event = ""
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


@runtime_checkable
class Estimator(Protocol):
    """An attitude estimator: one object per stream of 50 Hz samples.

    ``step(t, gyro, accel, mag)``: ``t`` s, ``gyro`` rad/s and ``accel`` m/s^2 (specific force) in
    the body frame (FLU), ``mag`` T or None (missing); returns (q, P, info): the attitude quaternion
    (wxyz, body -> reference frame), its 4x4 covariance (quaternion units^2) and a :class:`StepInfo`.
    Every sample gives an output, also while aligning (identity in the rig frame, P = p_align).
    Bad input (non-finite, zero-norm) is counted in ``counters`` (reason in ``last_reason``), never raised.
    """

    type_name: str  # the estimator.type value of the implementation
    common: Any  # heli_estimator.base.CommonConfig
    config: Any  # the implementation's own config block
    aligned: bool
    samples: int
    q: np.ndarray
    info: StepInfo
    counters: Counter[str]
    last_reason: dict[str, str]

    @property
    def P(self) -> np.ndarray: ...  # 4x4 covariance of q

    @property
    def bias(self) -> Sequence[float]: ...  # rad/s, the current gyro-bias estimate (diagnostics)

    def reset(self) -> None: ...

    def step(self, t: float, gyro: Sequence[float], accel: Sequence[float] | None,
             mag: Sequence[float] | None) -> tuple[np.ndarray, np.ndarray, StepInfo]: ...

    def reconfigure(self, common: Any, config: Any) -> bool: ...  # True: a new alignment was started
