"""Deterministic synthetic SEN-10724 scenarios for the estimator benchmark (kinematic, no plant).

Attitude profile (FLU body in ENU) -> body rates, specific force and body field ->
raw counts through heli_model_sim's SimulatedSen10724 (board biases, soft iron,
noise, residual gyro bias + drift, quantisation) -> SI with the board calibration
(``Sen10724Calibration.raw_to_si``), as the real rig delivers after calibration.

Every scenario starts with ``ALIGN_S`` s static (the estimator's alignment window,
like plant_node's ``hold_s``); errors are scored after it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heli_msgs_py import quaternion as quat
from heli_msgs_py.sen10724 import Sen10724Calibration
from heli_msgs_py.sen10724_sim import SensorNoise, SimulatedSen10724
from heli_msgs_py.units import G0, RAD_PER_DEG

DT = 0.02  # 50 Hz (thesis)
ALIGN_S = 20.0  # 1000 samples = alignment_samples default
YAW0 = 30.0 * RAD_PER_DEG  # initial heading of the rig in ENU (not north: exercises the frames)
B_EARTH = 23e-6  # T, Brasilia-like total field
DIP = -20.0 * RAD_PER_DEG  # inclination (negative: field points up, southern hemisphere)
M_ENU = B_EARTH * np.array([0.0, math.cos(DIP), -math.sin(DIP)])  # declination 0
G_ENU = np.array([0.0, 0.0, G0])  # specific force of a static body, ENU

# Board "truth" = the calibration the rig uses (thesis annex III numbers, counts); estimator_family uses it too.
BOARD = Sen10724Calibration.from_dict(
    {
        "accel": {"bias": [-5.5, -39.0, -9.5], "scale": [0.0034, 0.0036, 0.0038]},
        "gyro": {"bias": [12.0, -7.0, 4.0]},
        "mag": {
            "bias": [-77.3798, -161.385, 144.782],
            "matrix": [0.831816, 0.00763019, -0.0193070, 0.00763019, 0.884438, -0.0228394, -0.0193070, -0.0228394, 0.992902],
        },
    }
)
NOISE = SensorNoise(gyro_bias=(0.005, -0.004, 0.003), gyro_bias_walk=1e-4)  # residual bias + drift (rad/s, rad/s/sqrt(s))


@dataclass
class Scenario:
    """One benchmark data set (SI, body FLU) and its truth."""

    name: str
    t: np.ndarray  # (N,) s
    gyro: np.ndarray  # (N, 3) rad/s
    accel: np.ndarray  # (N, 3) m/s^2
    mag: np.ndarray  # (N, 3) T
    q_true: np.ndarray  # (N, 4) body -> ENU
    score_from: float = ALIGN_S

    @property
    def q_true_rig(self) -> np.ndarray:
        """Truth in the rig frame (initial attitude = identity)."""
        q0 = quat.conjugate(self.q_true[0])
        return quat.multiply(q0[None, :], self.q_true)


def smooth(x: np.ndarray) -> np.ndarray:
    """0 -> 1 raised cosine on x in [0, 1]."""
    x = np.clip(x, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def _rates_from_quats(q: np.ndarray, dt: float) -> np.ndarray:
    """Mean body rate over each sample interval: rotvec(q[k-1]^-1 q[k]) / dt (gyro k)."""
    dq = quat.multiply(quat.conjugate(q[:-1]), q[1:])
    dq = dq * np.sign(dq[:, :1] + 1e-300)
    v = dq[:, 1:]
    s = np.linalg.norm(v, axis=1, keepdims=True)
    ang = 2.0 * np.arctan2(s, dq[:, :1])
    k = np.where(s > 1e-12, ang / np.where(s > 1e-12, s, 1.0), 2.0)
    w = v * k / dt
    return np.vstack([w[:1] * 0.0, w])


def _procedure1(t: np.ndarray) -> np.ndarray:
    """Thesis procedure 1 (4.4): +90 pitch and back, -90 yaw and back, -90 roll and back."""
    q = np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1))
    t0 = ALIGN_S + 2.0
    move, hold = 3.0, 4.0
    for axis, sign in ((1, +1.0), (2, -1.0), (0, -1.0)):  # FLU pitch+, yaw-, roll-
        ang = sign * 90.0 * RAD_PER_DEG * (smooth((t - t0) / move) - smooth((t - t0 - move - hold) / move))
        half = 0.5 * ang
        qa = np.zeros((t.size, 4))
        qa[:, 0] = np.cos(half)
        qa[:, 1 + axis] = np.sin(half)
        q = quat.multiply(q, qa)
        t0 += 2 * (move + hold)
    return q


def _oscillation(t: np.ndarray) -> np.ndarray:
    """Coupled roll/pitch/yaw oscillation +-30 deg at 1.0 / 0.5 / 0.2 Hz (ramped in over 2 s)."""
    env = smooth((t - ALIGN_S) / 2.0)
    a = 30.0 * RAD_PER_DEG * env
    tt = t - ALIGN_S
    roll = a * np.sin(2 * np.pi * 1.0 * tt)
    pitch = a * np.sin(2 * np.pi * 0.5 * tt + 0.7)
    yaw = a * np.sin(2 * np.pi * 0.2 * tt + 1.3)
    return quat.from_euler_zyx(roll, pitch, yaw)


def make(name: str, seed: int = 0) -> Scenario:
    """Build scenario ``name`` (see SCENARIOS) deterministically from ``seed``."""
    dur = {"static": ALIGN_S + 120.0, "procedure1": ALIGN_S + 2.0 + 6 * 7.0 + 4.0, "oscillation": ALIGN_S + 60.0,
           "vibration": ALIGN_S + 60.0, "mag_disturbance": ALIGN_S + 60.0}[name]
    t = np.arange(round(dur / DT) + 1) * DT
    if name == "static":
        q_rel = np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1))
    elif name == "procedure1":
        q_rel = _procedure1(t)
    else:
        q_rel = _oscillation(t)
    q_rel = q_rel / np.linalg.norm(q_rel, axis=1, keepdims=True)
    q0 = quat.from_euler_zyx(0.0, 0.0, YAW0)
    q = quat.multiply(q0[None, :], q_rel)
    w = _rates_from_quats(q, DT)
    Rt = np.transpose(quat.to_matrix(q), (0, 2, 1))  # ENU -> body
    f = Rt @ G_ENU
    m_world = np.tile(M_ENU, (t.size, 1))
    rng = np.random.default_rng(1000 + seed)
    if name == "vibration":
        # Main rotor at 2600 rpm (43.3 Hz): 1P imbalance rotates in the rotor plane (x, y in quadrature),
        # 2P blade passage (86.7 Hz) is vertical; both alias at 50 Hz (6.7 / 13.3 Hz). Accelerometer only.
        ph = rng.uniform(0, 2 * np.pi, 2)
        w1, w2 = 2 * np.pi * 43.3 * t + ph[0], 2 * np.pi * 86.7 * t + ph[1]
        vib = np.stack([1.5 * np.cos(w1), 1.5 * np.sin(w1), 2.0 * np.sin(w2)], axis=1)
        f = f + vib + rng.normal(0.0, 0.3, f.shape)
    if name == "mag_disturbance":  # steel near the sensor for 5 s (world-fixed extra field, 0.5 s ramps)
        t1 = ALIGN_S + 25.0
        env = smooth((t - t1) / 0.5) - smooth((t - t1 - 5.0) / 0.5)
        m_world = m_world + env[:, None] * np.array([12e-6, -8e-6, 10e-6])
    mb = np.einsum("nij,nj->ni", Rt, m_world)
    sensor = SimulatedSen10724(BOARD, NOISE, seed=seed)
    raw = sensor.sample_batch(DT, w, f, mb)
    gyro, accel, mag = BOARD.raw_to_si(raw)
    return Scenario(name, t, gyro, accel, mag, q)


SCENARIOS = ("static", "procedure1", "oscillation", "vibration", "mag_disturbance")


def errors(q_est: np.ndarray, q_true: np.ndarray) -> dict[str, np.ndarray]:
    """Per-sample errors (rad): total (quaternion angle), roll/pitch (tilt), yaw (twist about z)."""
    e = quat.multiply(q_est, quat.conjugate(q_true))  # reference-frame error
    total = quat.angle_between(q_est, q_true)
    yaw = 2.0 * np.arctan2(np.abs(e[:, 3]), np.abs(e[:, 0]))
    up = np.array([0.0, 0.0, 1.0])
    ge = np.einsum("nji,j->ni", quat.to_matrix(q_est), up)
    gt = np.einsum("nji,j->ni", quat.to_matrix(q_true), up)
    tilt = np.arccos(np.clip(np.sum(ge * gt, axis=1), -1.0, 1.0))
    return {"total": total, "rp": tilt, "yaw": yaw}
