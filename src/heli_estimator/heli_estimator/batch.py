"""Batch API on the same core as cekf_node: ``estimate(t, gyro, accel, mag, config=...)``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from heli_estimator.interface import Estimator
from heli_estimator.registry import TYPE_PARAM, EstimatorSettings, make_estimator


def estimate(
    t: np.ndarray,
    gyro: np.ndarray,
    accel: np.ndarray,
    mag: np.ndarray | None,
    mode: str | None = None,
    config: EstimatorSettings | Mapping[str, Any] | None = None,
    return_estimator: bool = False,
    estimator: Estimator | None = None,
) -> tuple[np.ndarray, np.ndarray] | tuple[np.ndarray, np.ndarray, Estimator]:
    """Run an estimator over N samples.

    ``t`` (N,) s; ``gyro`` (N, 3) rad/s; ``accel`` (N, 3) m/s^2 specific force; ``mag`` (N, 3) T
    or None; a row of NaN in ``mag`` means "missing" (gravity-only correction). ``config``: an
    EstimatorSettings or a mapping of parameter names (``estimator.type``, the common fields,
    ``<type>.<field>``; a flat name of before issue 13 is refused naming the new one).
    ``mode`` overrides ``estimator.type``; ``estimator``: run this object instead (any
    implementation of heli_estimator.interface.Estimator; it is reset first). Returns quaternions
    (N, 4) wxyz (body FLU -> reference) and covariances (N, 4, 4): the numbers cekf_node publishes.
    """
    if estimator is None:
        if isinstance(config, EstimatorSettings):
            s = config if mode is None else replace(config, type=mode)
        else:
            d = dict(config or {})
            if mode is not None:
                d[TYPE_PARAM] = mode
            s = EstimatorSettings.from_params(d)
        est = make_estimator(s)
    else:
        est = estimator
        est.reset()
    t = np.asarray(t, dtype=float)
    g = np.asarray(gyro, dtype=float).tolist()
    a = np.asarray(accel, dtype=float).tolist()
    m = None if mag is None else np.asarray(mag, dtype=float)
    mrows = None
    if m is not None:
        mrows = m.tolist()
        for k in np.flatnonzero(np.all(np.isnan(m), axis=1)).tolist():  # a row of NaN: no sample
            mrows[k] = None
    n = t.shape[0]
    q_out = np.empty((n, 4))
    p_out = np.empty((n, 4, 4))
    tl = t.tolist()
    step = est.step
    for k in range(n):
        q_out[k], p_out[k], _ = step(tl[k], g[k], a[k], None if mrows is None else mrows[k])
    if return_estimator:
        return q_out, p_out, est
    return q_out, p_out
