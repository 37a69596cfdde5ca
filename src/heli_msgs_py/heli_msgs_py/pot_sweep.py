"""A simulated calibration sweep of the gimbal (pure numpy): rest poses over the pitch x roll travel,
yaw turned between them, read by the simulated pots and the simulated SEN-10724 (issue 23).

    sw = simulate_sweep(truths, mount, seed=0)     # truths: pot_sim.PotTruth per joint
    sw.t, sw.gyro, sw.accel, sw.mag, sw.adc        # board-axis SI (calibrated counts) and raw pot counts
    sw.joints                                      # (N, 3) true fork angles pitch, roll, yaw (rad)

The board sits on the upper fork with the rotation ``mount`` (3x3); its signals are the IMU
truth of ``R_board = R_gimbal @ mount`` through :class:`~heli_msgs_py.sen10724_sim.SimulatedSen10724`
(default noise, nominal board calibration), converted back to SI like interface_node does.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from heli_msgs_py.joints import ADC_JOINTS, gimbal_matrix
from heli_msgs_py.pot_sim import PotTruth, SimulatedPots
from heli_msgs_py.sen10724 import Sen10724Calibration
from heli_msgs_py.sen10724_sim import SensorNoise, SimulatedSen10724
from heli_msgs_py.units import G0


@dataclass
class SweepData:
    """Board-axis IMU signals, raw pot counts and the truth of one sweep."""

    t: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    mag: np.ndarray
    adc: np.ndarray  # (N, n) counts, ADC_JOINTS order
    raw: np.ndarray  # (N, 9) SEN-10724 counts (RAW_FIELDS order) behind gyro/accel/mag (nominal calibration)
    joints: np.ndarray  # (N, 3) true pitch, roll, yaw (rad)
    field_heading_rad: float  # heading of the horizontal earth field in the rig frame


def field_rig(heading_rad: float, horizontal_t: float = 1.9e-5, down_t: float = 1.4e-5) -> np.ndarray:
    """Earth field (T) in the rig frame (FLU: z up) whose horizontal part points at ``heading_rad``."""
    return np.array([horizontal_t * math.cos(heading_rad), horizontal_t * math.sin(heading_rad), -down_t])


def pose_plan(seed: int, travel_rad: float = math.radians(35.0), n_side: int = 7, yaw_span_rad: float = math.radians(90.0)) -> np.ndarray:
    """(P, 3) rest poses pitch, roll, yaw: a serpentine n_side x n_side grid over +-travel, yaw a seeded walk."""
    rng = np.random.default_rng([seed, 2301])
    grid = np.linspace(-travel_rad, travel_rad, n_side)
    poses = []
    yaw = 0.0
    for i, p in enumerate(grid):
        for r in (grid if i % 2 == 0 else grid[::-1]):
            yaw = float(np.clip(yaw + rng.uniform(-0.5, 0.5) * yaw_span_rad, -yaw_span_rad, yaw_span_rad))
            poses.append((p, r, yaw))
    return np.array(poses)


def simulate_sweep(truths: Mapping[str, PotTruth], mount: np.ndarray, seed: int = 0, rate_hz: float = 50.0, hold_s: float = 1.2,
                   move_s: float = 1.0, field_heading_rad: float = math.radians(25.0), poses: np.ndarray | None = None) -> SweepData:
    """The sweep of the module docstring (``poses``: (P, 3) pitch, roll, yaw; default :func:`pose_plan`)."""
    plan = pose_plan(seed) if poses is None else np.asarray(poses, dtype=float)
    plan = np.vstack([np.zeros(3), plan])
    dt = 1.0 / rate_hz
    n_hold, n_move = round(hold_s * rate_hz), round(move_s * rate_hz)
    seg = []
    for a, b in itertools.pairwise(plan):
        s = 0.5 - 0.5 * np.cos(np.pi * np.arange(n_move) / n_move)  # smooth move a -> b
        seg.append(a + (b - a) * s[:, None])
        seg.append(np.repeat(b[None, :], n_hold, axis=0))
    ang = np.vstack([np.repeat(plan[:1], n_hold, axis=0), *seg])  # pitch, roll, yaw
    n = len(ang)
    t = np.arange(n) * dt
    rg = gimbal_matrix({"pitch": ang[:, 0], "roll": ang[:, 1], "yaw": ang[:, 2]})
    rb = rg @ np.asarray(mount, dtype=float)
    # body rates of the board: vee(R^T dR/dt), central differences
    dr = np.gradient(rb, dt, axis=0)
    w = np.einsum("nji,njk->nik", rb, dr)
    gyro_true = np.stack([w[:, 2, 1], w[:, 0, 2], w[:, 1, 0]], axis=1)
    rt = np.swapaxes(rb, 1, 2)
    accel_true = rt @ np.array([0.0, 0.0, G0])
    mag_true = rt @ field_rig(field_heading_rad)
    cal = Sen10724Calibration()
    imu = SimulatedSen10724(cal, SensorNoise(), seed=seed)
    raw = imu.sample_batch(dt, gyro_true, accel_true, mag_true)
    gyro, accel, mag = cal.raw_to_si(raw)
    pots = SimulatedPots(dict(truths), seed=seed)
    names = pots.joints
    adc = np.array([pots.read(float(t[k]), {"gimbal_pitch": ang[k, 0], "gimbal_roll": ang[k, 1], "gimbal_yaw": ang[k, 2]})
                    for k in range(n)], dtype=float)
    assert names == ADC_JOINTS[: len(names)]
    return SweepData(t, gyro, accel, mag, adc, raw, ang, field_heading_rad)
