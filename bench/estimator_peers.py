"""Peer filters for the estimator benchmark, each with its frame convention handled.

Every adapter takes body FLU SI samples (rad/s, m/s^2 specific force, T) and returns
the orientation of the FLU body in ENU (wxyz). Pitfalls (checked by the static
convergence row of the benchmark):
- ahrs EKF (0.4.0) in ENU uses a_ref = (0, 0, -1): it wants the gravity vector, i.e. the
  negated specific force; its h() returns 3 rows unless the *constructor* attribute
  ``mag`` is set, so it is set to a dummy array. Its initial attitude comes from ecompass,
  which in ENU takes the specific force as is (its z axis = a = up): given the negated
  vector it starts upside down (earlier versions of this adapter did; hidden by the old
  benchmark's 20 s alignment window, not by the family's 1 s).
- ahrs Madgwick works in NED (gravity reference +z down, expects -specific force); its
  output is FLU -> NED and is rotated to ENU here (a level FLU body is 180 deg about x... in NED).
- ahrs Mahony works in ENU with the specific force as is.
- imufusion 1.3.3: ``AhrsSettings(convention=...)`` in the constructor is ignored, so
  ``settings.convention`` is assigned afterwards; gyro in deg/s, accel in g.
All ahrs filters are initialised with ahrs' own ecompass on the first sample.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import imufusion
import numpy as np
from ahrs.common.orientation import ecompass
from ahrs.filters import EKF, Madgwick, Mahony

from heli_msgs_py import quaternion as quat
from heli_msgs_py.units import G0

Q_NED_TO_ENU = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])  # x_e = y_n, y_e = x_n, z_e = -z_n


def _run(step: Callable[[int], np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    out = np.empty((n, 4))
    cost = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter_ns()
        out[k] = step(k)
        cost[k] = time.perf_counter_ns() - t0
    return out, cost / 1000.0


def _norm(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q)


def run_ahrs_ekf(dt: float, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray, m_ref_enu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ahrs EKF in ENU, noises = its defaults."""
    f = EKF(frequency=1.0 / dt, frame="ENU", magnetic_ref=m_ref_enu / np.linalg.norm(m_ref_enu))
    f.mag = mag  # only used as a flag in h()
    acc, mg = -accel, mag * 1e9
    q = [_norm(ecompass(accel[0], mg[0], frame="ENU", representation="quaternion"))]  # ecompass: a = up in ENU

    def step(k: int) -> np.ndarray:
        if k > 0:
            q[0] = f.update(q[0], gyro[k], acc[k], mg[k], dt=dt)
        return q[0]

    return _run(step, len(gyro))


def run_madgwick(dt: float, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ahrs Madgwick (MARG, default gain) in NED, rotated to ENU."""
    f = Madgwick(frequency=1.0 / dt)
    acc, mg = -accel, mag * 1e9
    q = [_norm(ecompass(acc[0], mg[0], frame="NED", representation="quaternion"))]

    def step(k: int) -> np.ndarray:
        if k > 0:
            q[0] = f.updateMARG(q[0], gyro[k], acc[k], mg[k], dt=dt)
        return q[0]

    out, cost = _run(step, len(gyro))
    return quat.multiply(Q_NED_TO_ENU[None, :], out), cost


def run_mahony(dt: float, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ahrs Mahony (MARG, default k_P, k_I) in ENU."""
    f = Mahony(frequency=1.0 / dt)
    mg = mag * 1e9
    q = [_norm(ecompass(accel[0], mg[0], frame="ENU", representation="quaternion"))]

    def step(k: int) -> np.ndarray:
        if k > 0:
            q[0] = f.updateMARG(q[0], gyro[k], accel[k], mg[k], dt=dt)
        return q[0]

    return _run(step, len(gyro))


def run_imufusion(dt: float, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray, tuned: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """x-io Fusion in ENU; ``tuned``: acceleration / magnetic rejection enabled."""
    a = imufusion.Ahrs()
    s = imufusion.AhrsSettings()
    s.convention = imufusion.CONVENTION_ENU  # must be assigned, see module docstring
    s.sample_rate = round(1.0 / dt)
    s.gain = 0.5
    if tuned:
        s.acceleration_rejection = 10.0
        s.magnetic_rejection = 5.0
        s.rejection_timeout = int(10.0 / dt)
    a.set_settings(s)
    gd, ag, mu = np.degrees(gyro), accel / G0, mag * 1e6

    def step(k: int) -> np.ndarray:
        a.update(gd[k], ag[k], mu[k])
        return a.get_quaternion()

    return _run(step, len(gyro))
