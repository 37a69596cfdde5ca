"""Known test trajectory of the rig (firmware emulator, I2C fake, benchmarks).

Attitude ZYX (FLU) ``rpy(t) = amp * sin(2 pi f t + phase)`` per axis; body rates from the
quaternion derivative (w_body = 2 conj(q) q_dot, central difference), specific force of a
rig that only rotates about its pivot with the IMU at the pivot (REP-145: +g on z at rest),
magnetic field of a fixed reference field rotated into the body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heli_msgs_py import quaternion as qt
from heli_msgs_py.units import G0, RAD_PER_DEG


@dataclass(frozen=True)
class Trajectory:
    """Sinusoidal roll/pitch/yaw about the pivot."""

    amp_rad: tuple[float, float, float] = (30 * RAD_PER_DEG, 20 * RAD_PER_DEG, 45 * RAD_PER_DEG)
    freq_hz: tuple[float, float, float] = (0.13, 0.21, 0.07)
    phase_rad: tuple[float, float, float] = (0.0, 0.7, 1.9)
    field_ref_t: tuple[float, float, float] = (1.9e-5, 0.0, -1.4e-5)  # reference frame, tesla

    def rpy(self, t: np.ndarray | float) -> np.ndarray:
        """[roll, pitch, yaw] (..., 3) rad."""
        t = np.asarray(t, dtype=float)[..., None]
        return np.asarray(self.amp_rad) * np.sin(2 * np.pi * np.asarray(self.freq_hz) * t + np.asarray(self.phase_rad))

    def quaternion(self, t: np.ndarray | float) -> np.ndarray:
        """Body -> reference quaternion wxyz (..., 4)."""
        a = self.rpy(t)
        return qt.from_euler_zyx(a[..., 0], a[..., 1], a[..., 2])

    def truth(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(gyro rad/s, specific force m/s^2, field T), body FLU, each (..., 3)."""
        t = np.asarray(t, dtype=float)
        h = 1e-5
        q = self.quaternion(t)
        qd = (self.quaternion(t + h) - self.quaternion(t - h)) / (2 * h)
        w = 2.0 * qt.multiply(qt.conjugate(q), qd)[..., 1:]
        rt = np.swapaxes(qt.to_matrix(q), -1, -2)  # reference -> body
        f = np.einsum("...ij,j->...i", rt, np.array([0.0, 0.0, G0]))
        m = np.einsum("...ij,j->...i", rt, np.asarray(self.field_ref_t))
        return w, f, m
