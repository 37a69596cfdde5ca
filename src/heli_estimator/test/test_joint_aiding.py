"""Gimbal joint aiding of the eskf (issue 23): inert when off, removes an accelerometer tilt bias, gates a spike."""

from __future__ import annotations

import math

import numpy as np

from heli_estimator import joint_aiding
from heli_estimator.batch import estimate
from heli_estimator.registry import EstimatorSettings, make_estimator
from heli_msgs_py import quaternion as quat
from heli_msgs_py.sen10724 import Sen10724Calibration
from heli_msgs_py.sen10724_sim import SensorNoise, SimulatedSen10724

CFG = {"alignment_samples": 100}
ROLL = math.radians(4.0)


def _board(n: int = 2000, seed: int = 3, accel_bias: float = 0.05):
    """A still board rolled 4 deg, its accelerometer 0.05 m/s^2 off on x (a residual calibration error)."""
    dt = 0.02
    q = quat.from_euler_zyx(ROLL, 0.0, 0.0)
    rt = quat.to_matrix(q).T
    f = np.tile(rt @ np.array([0.0, 0.0, 9.80665]) + np.array([accel_bias, 0.0, 0.0]), (n, 1))
    m = np.tile(rt @ np.array([1.9e-5, 0.0, -1.4e-5]), (n, 1))
    cal = Sen10724Calibration()
    raw = SimulatedSen10724(cal, SensorNoise(), seed=seed).sample_batch(dt, np.zeros((n, 3)), f, m)
    g, a, mm = cal.raw_to_si(raw)
    up = tuple((rt @ np.array([0.0, 0.0, 1.0])).tolist())  # the joints' vertical: the truth
    return np.arange(n) * dt, g, a, mm, up


def _run(t, g, a, m, ups, **extra):
    est = make_estimator(EstimatorSettings.from_params({**CFG, **extra}))
    q = np.empty((len(t), 4))
    for k in range(len(t)):
        if ups[k] is not None:
            est.joint_up = ups[k]
        q[k] = est.step(float(t[k]), g[k].tolist(), a[k].tolist(), m[k].tolist())[0]
    return q, est


def test_off_is_bit_identical_to_estimate() -> None:
    t, g, a, m, _ = _board(600)
    q_batch, _ = estimate(t, g, a, m, config=dict(CFG))
    q_loop, est = _run(t, g, a, m, [None] * len(t))
    assert np.array_equal(q_batch, q_loop)
    assert "joint_aided" not in est.counters


def _body_up_err_deg(q: np.ndarray, est, up_true) -> np.ndarray:
    """Angle between the estimate's vertical in body axes, R(q)^T up_ref, and the true one (deg)."""
    u = np.einsum("nji,j->ni", quat.to_matrix(q), np.asarray(est.eskf.up))
    return np.degrees(np.arccos(np.clip(u @ np.asarray(up_true), -1.0, 1.0)))


def test_aiding_removes_the_accelerometer_tilt_bias() -> None:
    t, g, a, m, up = _board()
    q_off, est_off = _run(t, g, a, m, [None] * len(t))
    q_on, est_on = _run(t, g, a, m, [up] * len(t))
    late = t > 20.0
    off = float(np.mean(_body_up_err_deg(q_off[late], est_off, up)))
    on = float(np.mean(_body_up_err_deg(q_on[late], est_on, up)))
    assert off > 0.2  # 0.05 m/s^2 on x tilts the unaided vertical by ~0.29 deg
    assert on < 0.1
    assert est_on.counters["joint_aided"] > 1500


def test_aiding_with_level_reference_keeps_gravity_as_the_vertical() -> None:
    """eskf.level_reference: the frame's vertical is (0, 0, 1) already (as the joints'), the aiding leaves it."""
    t, g, a, m, up = _board()
    q_on, est_on = _run(t, g, a, m, [up] * len(t), **{"eskf.level_reference": True})
    assert np.allclose(est_on.eskf.up, (0.0, 0.0, 1.0))
    late = t > 20.0
    assert float(np.mean(_body_up_err_deg(q_on[late], est_on, up))) < 0.1
    assert float(np.mean(np.degrees(quat.angle_between(q_on[late], quat.from_euler_zyx(ROLL, 0.0, 0.0))))) < 0.3


def test_a_spike_is_rejected_and_counted() -> None:
    t, g, a, m, up = _board(800)
    bad = quat.to_matrix(quat.from_euler_zyx(ROLL + math.radians(8.0), 0.0, 0.0)).T @ np.array([0.0, 0.0, 1.0])
    ups = [up] * len(t)
    ups[600] = tuple(bad.tolist())
    q_spike, est = _run(t, g, a, m, ups)
    q_clean, _ = _run(t, g, a, m, [up] * len(t))
    assert est.counters["joint_rejected"] == 1
    assert float(np.max(quat.angle_between(q_spike, q_clean))) < math.radians(0.05)


def test_up_from_joints_needs_pitch_and_roll() -> None:
    assert joint_aiding.up_from_joints({"gimbal_pitch": 0.1}) is None
    u = joint_aiding.up_from_joints({"gimbal_pitch": 0.0, "gimbal_roll": ROLL, "gimbal_yaw": 1.0})
    assert u is not None and abs(u[1] - math.sin(ROLL)) < 1e-12


def _yaw_err_deg(q: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    e = quat.to_euler_zyx(q, check=False)[:, 2] - quat.to_euler_zyx(q_true, check=False)[:, 2]
    return np.degrees(np.angle(np.exp(1j * e)))


def _run_rot(t, g, a, m, ups, rots, **extra):
    est = make_estimator(EstimatorSettings.from_params({**CFG, **extra}))
    q = np.empty((len(t), 4))
    for k in range(len(t)):
        est.joint_up, est.joint_rot = ups[k], rots[k]
        q[k] = est.step(float(t[k]), g[k].tolist(), a[k].tolist(), None if m is None else m[k].tolist())[0]
    return q, est


def test_the_yaw_pot_holds_the_heading_the_magnetometer_cannot() -> None:
    """No magnetometer and a 0.002 rad/s gyro z bias: the unaided and the tilt-aided heading drift (~4 deg
    over 40 s); with the yaw pot's board rotation (joint_rot, gimbal base yawed 30 deg) the heading holds."""
    t, g, a, _, up = _board()
    g = g + np.array([0.0, 0.0, 0.002])
    base = quat.to_matrix(quat.from_euler_zyx(ROLL, 0.0, math.radians(30.0)))  # the board in the gimbal's base frame
    q_rig = np.tile(quat.from_euler_zyx(0.0, 0.0, 0.0), (len(t), 1))  # rig frame: the board at the window's start
    late = t > 20.0
    q_tilt, _ = _run_rot(t, g, a, None, [up] * len(t), [None] * len(t))
    q_yaw, est = _run_rot(t, g, a, None, [up] * len(t), [base] * len(t))
    drift = float(np.max(np.abs(_yaw_err_deg(q_tilt[late], q_rig[late]))))
    held = float(np.max(np.abs(_yaw_err_deg(q_yaw[late], q_rig[late]))))
    assert drift > 2.0
    assert held < 0.1, held
    assert est.counters["joint_yaw_aided"] > 1500
    assert np.allclose(est.joint_rot_ref, base, atol=1e-9)


def test_yaw_aiding_with_level_reference_and_a_heading_spike() -> None:
    """eskf.level_reference: the frame's heading is the board's initial yaw (R_0 = Rz(yaw_0)); a 5 deg
    heading spike in one sample is rejected and counted."""
    t, g, a, _, up = _board(1500)
    g = g + np.array([0.0, 0.0, 0.002])
    base = quat.to_matrix(quat.from_euler_zyx(ROLL, 0.0, math.radians(30.0)))
    rots = [base] * len(t)
    rots[1000] = quat.to_matrix(quat.from_euler_zyx(ROLL, 0.0, math.radians(35.0)))
    q, est = _run_rot(t, g, a, None, [up] * len(t), rots, **{"eskf.level_reference": True})
    late = t > 20.0
    q_lvl = np.tile(quat.from_euler_zyx(ROLL, 0.0, 0.0), (int(late.sum()), 1))
    assert float(np.max(np.abs(_yaw_err_deg(q[late], q_lvl)))) < 0.1
    assert est.counters["joint_yaw_rejected"] == 1


def test_board_from_joints_needs_all_three() -> None:
    assert joint_aiding.board_from_joints({"gimbal_pitch": 0.0, "gimbal_roll": 0.1}) is None
    r = joint_aiding.board_from_joints({"gimbal_pitch": 0.0, "gimbal_roll": 0.0, "gimbal_yaw": 0.5})
    assert r is not None and abs(r[1, 0] - math.sin(0.5)) < 1e-12


def test_level_reference_takes_the_joints_tilt_beyond_the_gate() -> None:
    """eskf.level_reference with joints 3 deg off the accelerometer's tilt (a board mounting the joints' mount_rpy
    corrects): the first joint measurement sets the filter's tilt (before, every tilt update was rejected by the
    gate for good, the estimate kept the accelerometer's tilt)."""
    t, g, a, m, _ = _board(1500, accel_bias=0.0)
    off = quat.to_matrix(quat.from_euler_zyx(ROLL + math.radians(3.0), 0.0, 0.0)).T @ np.array([0.0, 0.0, 1.0])
    q, est = _run(t, g, a, m, [tuple(off.tolist())] * len(t), **{"eskf.level_reference": True})
    late = t > 10.0
    e = np.degrees(quat.to_euler_zyx(q[late], check=False)[:, 0]) - math.degrees(ROLL + math.radians(3.0))
    assert float(np.max(np.abs(e))) < 0.1, float(np.max(np.abs(e)))
    assert est.counters.get("joint_rejected", 0) < 5
    assert est.counters["joint_aided"] > 1000


def test_joints_that_come_after_the_window_set_the_references() -> None:
    """Joints only from sample 150 (after the 100-sample window; a subscription that matched late), 3 deg off the
    accelerometer's vertical, the yaw pot too, no magnetometer and a 0.002 rad/s gyro z bias: the rig frame's vertical
    and R_0 come from the first joint sample, so the still board stays at identity (tilt and heading) instead of
    being pulled by the 3 deg or drifting in yaw: within 0.3 deg (the heading's drift over the 1 s before the joints,
    0.002 rad/s, stays in; before: 1.69 deg)."""
    t, g, a, _, _ = _board(1500, accel_bias=0.0)
    g = g + np.array([0.0, 0.0, 0.002])
    r = quat.to_matrix(quat.from_euler_zyx(ROLL + math.radians(3.0), 0.0, math.radians(20.0)))
    up = tuple((r.T @ np.array([0.0, 0.0, 1.0])).tolist())
    ups = [None] * 150 + [up] * (len(t) - 150)
    rots = [None] * 150 + [r] * (len(t) - 150)
    q, est = _run_rot(t, g, a, None, ups, rots)
    late = t > 10.0
    ang = np.degrees(quat.angle_between(q[late], np.tile([1.0, 0.0, 0.0, 0.0], (int(late.sum()), 1))))
    assert float(np.max(ang)) < 0.3, float(np.max(ang))
    assert est.counters["joint_aided"] > 1300 and est.counters["joint_yaw_aided"] > 1300
