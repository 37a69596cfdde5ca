"""Physical constants and unit conversions, SI everywhere on the wire."""

from __future__ import annotations

import math

import numpy as np

G0 = 9.80665  # standard gravity, m/s^2
TESLA_PER_MICROTESLA = 1e-6
TESLA_PER_GAUSS = 1e-4
RAD_PER_DEG = math.pi / 180.0  # rad per degree (x_rad = x_deg * RAD_PER_DEG)
DEG_PER_RAD = 180.0 / math.pi  # degrees per rad (x_deg = x_rad * DEG_PER_RAD)


def ut_to_tesla(x: np.ndarray | float) -> np.ndarray | float:
    """Microtesla -> tesla."""
    return np.asarray(x, dtype=float) * TESLA_PER_MICROTESLA


def tesla_to_ut(x: np.ndarray | float) -> np.ndarray | float:
    """Tesla -> microtesla."""
    return np.asarray(x, dtype=float) / TESLA_PER_MICROTESLA


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap an angle (rad) to (-pi, pi]."""
    if type(a) is float:  # one angle (the controllers' per-sample path): Python's float % is numpy's
        # floor modulo (fmod, then + the divisor when the signs differ), so the result is the same
        w = (a + math.pi) % (2.0 * math.pi) - math.pi
        return math.pi if w == -math.pi else w
    w = np.mod(np.asarray(a, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
    w = np.where(w == -math.pi, math.pi, w)
    return float(w) if np.ndim(w) == 0 else w
