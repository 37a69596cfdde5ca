"""Batch API on the same core as cekf_node: ``estimate(t, gyro, accel, mag, mode=...)``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from heli_estimator.estimator import AttitudeEstimator, EstimatorConfig


def estimate(
    t: np.ndarray,
    gyro: np.ndarray,
    accel: np.ndarray,
    mag: np.ndarray | None,
    mode: str | None = None,
    config: EstimatorConfig | Mapping[str, Any] | None = None,
    return_estimator: bool = False,
) -> tuple[np.ndarray, np.ndarray] | tuple[np.ndarray, np.ndarray, AttitudeEstimator]:
    """Run the estimator over N samples.

    ``t`` (N,) s; ``gyro`` (N, 3) rad/s; ``accel`` (N, 3) m/s^2 specific force; ``mag``
    (N, 3) T or None; a row of NaN in ``mag`` means "missing" (gravity-only correction).
    ``mode`` overrides ``config.mode``. Returns quaternions (N, 4) wxyz and covariances
    (N, 4, 4) -- the same numbers cekf_node publishes for the same samples.
    """
    cfg = config if isinstance(config, EstimatorConfig) else EstimatorConfig.from_dict(dict(config or {}))
    if mode is not None:
        cfg = replace(cfg, mode=mode)
    est = AttitudeEstimator(cfg)
    t = np.asarray(t, dtype=float)
    g = np.asarray(gyro, dtype=float).tolist()
    a = np.asarray(accel, dtype=float).tolist()
    m = None if mag is None else np.asarray(mag, dtype=float)
    mrows = None if m is None else [None if np.all(np.isnan(r)) else r.tolist() for r in m]
    n = t.shape[0]
    q_out = np.empty((n, 4))
    p_out = np.empty((n, 4, 4))
    tl = t.tolist()
    for k in range(n):
        q_out[k] = est.step(tl[k], g[k], a[k], None if mrows is None else mrows[k])
        p_out[k] = est.P
    if return_estimator:
        return q_out, p_out, est
    return q_out, p_out
