"""live_view_scene: the served transforms orient the helicopter as /heli/attitude says."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from heli_bringup import live_view_scene as S
from heli_msgs_py.quaternion import from_euler_zyx, rotate, to_matrix

EX, EY, EZ = np.eye(3)


def _random_unit(rng: np.random.Generator, n: int) -> np.ndarray:
    q = Rotation.random(n, random_state=rng).as_quat(scalar_first=True)
    return q


def _tf_by_child(tf: dict) -> dict[str, dict]:
    return {t["child_frame_id"]: t for t in tf["transforms"]}


def _rotation_of(t: dict) -> np.ndarray:
    r = t["rotation"]
    return to_matrix(np.array([r["w"], r["x"], r["y"], r["z"]]))


@pytest.mark.parametrize("seed", range(5))
def test_body_x_axis_from_the_scene_equals_R_q_x(seed):
    """Walking the scene's transform tree rig -> gimbal_yaw -> gimbal_pitch -> heli_body
    gives the body's axes at R(q) x, R(q) y, R(q) z (x: the nose, where the arrow points)."""
    rng = np.random.default_rng(seed)
    for q in _random_unit(rng, 50):
        tf = json.loads(json.dumps(S.frame_transforms(123_000_000, q)))  # what goes on the wire
        by = _tf_by_child(tf)
        r = _rotation_of(by[S.GIMBAL_YAW]) @ _rotation_of(by[S.GIMBAL_PITCH]) @ _rotation_of(by[S.BODY])
        assert by[S.GIMBAL_YAW]["parent_frame_id"] == S.RIG
        assert by[S.GIMBAL_PITCH]["parent_frame_id"] == S.GIMBAL_YAW
        assert by[S.BODY]["parent_frame_id"] == S.GIMBAL_PITCH
        for axis in (EX, EY, EZ):
            np.testing.assert_allclose(r @ axis, rotate(q, axis), atol=1e-12)
        np.testing.assert_allclose(rotate(S.compose(tf, S.BODY), EX), rotate(q, EX), atol=1e-12)


@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-7, 1.2])
def test_gimbal_joints_reproduce_the_attitude_near_gimbal_lock(pitch):
    q = from_euler_zyx(0.3, pitch, -2.0)
    tf = S.frame_transforms(0, q)
    np.testing.assert_allclose(rotate(S.compose(tf, S.BODY), EX), rotate(q, EX), atol=1e-9)
    np.testing.assert_allclose(rotate(S.compose(tf, S.BODY), EZ), rotate(q, EZ), atol=1e-9)


def test_each_joint_turns_about_its_own_axis():
    """Outer ring yaw about rig z, middle ring pitch about y, body roll about x (ZYX, eq. 3.21)."""
    roll, pitch, yaw = 0.2, -0.4, 1.1
    by = _tf_by_child(S.frame_transforms(0, from_euler_zyx(roll, pitch, yaw)))
    for child, axis, angle in ((S.GIMBAL_YAW, EZ, yaw), (S.GIMBAL_PITCH, EY, pitch), (S.BODY, EX, roll)):
        r = Rotation.from_matrix(_rotation_of(by[child]))
        np.testing.assert_allclose(r.as_rotvec(), axis * angle, atol=1e-12)


def test_ghosts_follow_truth_and_reference():
    q_truth = from_euler_zyx(0.1, 0.2, 0.3)
    ref = (0.0, math.radians(20.0), math.radians(-45.0))
    tf = S.frame_transforms(5, from_euler_zyx(0.0, 0.0, 0.0), truth=2.0 * q_truth, reference_rpy=ref)
    np.testing.assert_allclose(rotate(S.compose(tf, S.TRUTH), EX), rotate(q_truth, EX), atol=1e-12)
    np.testing.assert_allclose(rotate(S.compose(tf, S.REFERENCE), EX), rotate(from_euler_zyx(*ref), EX), atol=1e-12)
    assert _tf_by_child(tf)[S.TRUTH]["parent_frame_id"] == S.RIG
    assert all(t["timestamp"] == {"sec": 0, "nsec": 5} for t in tf["transforms"])


def test_scene_entities_are_frame_locked_in_the_right_frames():
    g = S.RigGeometry.from_frd(0.3, (0.03, 0.0, -0.2), (-0.36, 0.0, -0.003))
    assert g.main_hub == (0.03, -0.0, 0.2) and g.tail_hub == (-0.36, -0.0, 0.003)
    sc = json.loads(json.dumps(S.scene_update(g, 1_500_000_000, truth=True, reference=False)))
    by = {e["id"]: e for e in sc["entities"]}
    assert set(by) == {"gimbal_stand", "gimbal_yaw_ring", "gimbal_pitch_ring", "helicopter", "ground_truth_ghost"}
    heli = by["helicopter"]
    assert heli["frame_id"] == S.BODY and heli["frame_locked"] and heli["timestamp"] == {"sec": 1, "nsec": 500_000_000}
    assert by["ground_truth_ghost"]["frame_id"] == S.TRUTH
    disc = heli["cylinders"][0]
    assert disc["size"]["x"] == pytest.approx(0.6) and disc["pose"]["position"]["z"] == pytest.approx(0.2)
    # the tail boom reaches the tail rotor hub, behind the pivot (-x)
    boom = heli["cubes"][1]
    assert boom["pose"]["position"]["x"] - boom["size"]["x"] / 2 == pytest.approx(-0.36)
    assert heli["arrows"][0]["pose"]["position"]["x"] > 0  # nose arrow on +x


def test_rpy_degrees_of_estimate_truth_reference():
    from heli_msgs_py.channels import pid_state_names

    est = from_euler_zyx(math.radians(10.0), math.radians(-20.0), math.radians(170.0))
    truth = from_euler_zyx(math.radians(11.0), math.radians(-20.0), math.radians(-179.0))
    names = pid_state_names()
    values = [0.0] * len(names)
    for a, v in zip(("roll", "pitch", "yaw"), (0.1, -0.2, 0.3), strict=True):
        values[names.index(f"{a}.reference")] = v
    ref = S.reference_from_pid_state(names, values)
    assert ref == (0.1, -0.2, 0.3)
    assert S.reference_from_pid_state(["x"], [1.0]) is None
    m = json.loads(json.dumps(S.rpy_degrees(2_000_000_001, est, truth, ref)))
    assert m["header"]["stamp"] == {"sec": 2, "nsec": 1}
    assert m["estimate"] == pytest.approx({"roll": 10.0, "pitch": -20.0, "yaw": 170.0})
    assert m["truth"] == pytest.approx({"roll": 11.0, "pitch": -20.0, "yaw": -179.0})
    # the error wraps: 170 - (-179) = 349 deg -> -11 deg
    assert m["estimate_error"] == pytest.approx({"roll": -1.0, "pitch": 0.0, "yaw": -11.0}, abs=1e-9)
    assert m["reference"] == pytest.approx({k: math.degrees(v) for k, v in zip(("roll", "pitch", "yaw"), ref, strict=True)})
    assert set(S.rpy_degrees(0, est)) == {"header", "estimate"}
