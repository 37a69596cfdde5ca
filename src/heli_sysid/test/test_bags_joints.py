"""Gimbal joint sensors as sysid's attitude measurement (issue 23): bags.load takes joint_states'
board attitude instead of the estimator's; tilt-only without the yaw pot; gaps interpolated or refused."""

from __future__ import annotations

import numpy as np

from heli_msgs_py import joints as J
from heli_msgs_py.quaternion import from_euler_zyx, to_euler_zyx
from heli_sysid import bags
from heli_sysid.recording import Recording


def _run(n: int = 300, names=("gimbal_pitch", "gimbal_roll", "gimbal_yaw"), mount=(0.0, 0.0, 0.0)):
    """A run whose true attitude moves in all three axes; the 'estimator' is the truth plus a 1 deg roll bias."""
    rng = np.random.default_rng(1)
    t = np.arange(n) * 0.02
    rpy = np.stack([0.2 * np.sin(t), 0.15 * np.sin(0.7 * t + 1.0), 0.5 * np.sin(0.3 * t)], axis=1)
    board = J.board_matrix({"roll": rpy[:, 0], "pitch": rpy[:, 1], "yaw": rpy[:, 2]}, mount=J.rpy_matrix(mount))
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(board).as_quat()
    truth = np.stack([xyzw[:, 3], xyzw[:, 0], xyzw[:, 1], xyzw[:, 2]], axis=1)
    e = to_euler_zyx(truth)
    est = np.array([from_euler_zyx(r + np.radians(1.0), p, y) for r, p, y in e])
    joints = {"gimbal_roll": rpy[:, 0], "gimbal_pitch": rpy[:, 1], "gimbal_yaw": rpy[:, 2]}
    rec = Recording(t, np.tile([0.018315, 0.0, 0.0, 0.0], (n, 1)), 0.01 * rng.standard_normal((n, 3)), est, truth,
                    joints={k: v.copy() for k, v in joints.items() if k in names},
                    meta={"joints.chain": "yaw,pitch,roll", "joints.mount_rpy": mount})
    return rec, truth, est


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(a * b, axis=1)), 0, 1)))


def test_joint_states_are_the_attitude_measurement(tmp_path):
    rec, truth, _ = _run(mount=(0.0, 0.02, -0.03))
    back = bags.load(bags.write(rec, tmp_path / "b"))
    assert back.meta["attitude_source"].startswith("/heli/joint_states (pitch, roll, yaw")
    assert np.max(_angle_deg(back.attitude, truth)) < 1e-3  # the chain + the recorded mounting
    assert np.min(_angle_deg(back.estimator_q, truth)) > 0.9  # the estimator's kept beside, with its bias


def test_without_yaw_pot_tilt_from_pots_heading_from_estimator(tmp_path):
    rec, truth, est = _run(names=("gimbal_pitch", "gimbal_roll"))
    back = bags.load(bags.write(rec, tmp_path / "b"))
    assert "tilt only" in back.meta["attitude_source"]
    got, want, e = to_euler_zyx(back.attitude), to_euler_zyx(truth), to_euler_zyx(est)
    assert np.max(np.abs(got[:, :2] - want[:, :2])) < 1e-9  # roll, pitch: the pots'
    assert np.max(np.abs(got[:, 2] - e[:, 2])) < 1e-9  # heading: the estimator's
    assert np.min(np.abs(e[:, 0] - want[:, 0])) > np.radians(0.9)  # (the estimator's roll is the biased one)


def test_short_fault_gaps_interpolated_long_one_keeps_estimator(tmp_path):
    rec, truth, _ = _run()
    rec.joints["gimbal_roll"][100:104] = np.nan  # a faulty roll reading for 4 samples: that message lacks roll
    back = bags.load(bags.write(rec, tmp_path / "short"))
    assert "4 samples without a reading interpolated" in back.meta["attitude_source"]
    assert np.max(_angle_deg(back.attitude, truth)) < 0.05
    rec2, _, est2 = _run()
    rec2.joints["gimbal_roll"][100:120] = np.nan  # 0.4 s
    back2 = bags.load(bags.write(rec2, tmp_path / "long"))
    assert back2.meta["attitude_source"].startswith("estimator") and "20 consecutive" in back2.meta["attitude_source"]
    assert np.allclose(back2.attitude, est2) and back2.estimator_q is None


def test_without_joint_states_as_before(tmp_path):
    rec, _, est = _run()
    rec.joints = None
    back = bags.load(bags.write(rec, tmp_path / "b"))
    assert back.meta["attitude_source"].startswith("estimator") and np.allclose(back.attitude, est)
