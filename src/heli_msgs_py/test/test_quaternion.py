"""Quaternion / Euler helpers against scipy Rotation (the reference)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from heli_msgs_py import quaternion as hq

RNG = np.random.default_rng(7)


def random_quats(n: int) -> np.ndarray:
    return hq.normalize(RNG.normal(size=(n, 4)))


def test_euler_roundtrip_matches_scipy_zyx():
    rpy = np.column_stack([RNG.uniform(-np.pi, np.pi, 500), RNG.uniform(-1.5, 1.5, 500), RNG.uniform(-np.pi, np.pi, 500)])
    q = hq.from_euler_zyx(rpy[:, 0], rpy[:, 1], rpy[:, 2])
    ref = Rotation.from_euler("ZYX", rpy[:, ::-1]).as_quat(scalar_first=True)
    assert np.allclose(hq.angle_between(q, ref), 0.0, atol=1e-7)
    back = hq.to_euler_zyx(q)
    assert np.allclose(back, rpy, atol=1e-9)


def test_matrix_is_body_to_reference_and_matches_scipy():
    q = random_quats(200)
    r = hq.to_matrix(q)
    ref = Rotation.from_quat(q, scalar_first=True).as_matrix()
    assert np.allclose(r, ref, atol=1e-12)
    v = RNG.normal(size=(200, 3))
    assert np.allclose(hq.rotate(q, v), Rotation.from_quat(q, scalar_first=True).apply(v), atol=1e-12)
    assert np.allclose(hq.angle_between(hq.from_matrix(r), q), 0.0, atol=1e-7)


def test_multiply_matches_scipy_composition():
    p, q = random_quats(100), random_quats(100)
    ref = (Rotation.from_quat(p, scalar_first=True) * Rotation.from_quat(q, scalar_first=True)).as_quat(scalar_first=True)
    assert np.allclose(hq.angle_between(hq.multiply(p, q), ref), 0.0, atol=1e-7)
    assert np.allclose(hq.multiply(q, hq.conjugate(q)), [1, 0, 0, 0], atol=1e-12)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2])
@pytest.mark.parametrize("roll,yaw", [(0.0, 0.0), (0.3, -1.0), (-2.0, 2.5), (1.0, 1.0)])
def test_gimbal_lock_angles_still_reproduce_the_rotation(pitch, roll, yaw):
    q = hq.from_euler_zyx(roll, pitch, yaw)
    r, p, y = hq.to_euler_zyx(q)
    assert np.all(np.isfinite([r, p, y]))
    assert p == pytest.approx(pitch, abs=1e-6)
    assert hq.angle_between(hq.from_euler_zyx(r, p, y), q) < 1e-6


def test_pitch_near_90_is_continuous():
    for pitch in np.deg2rad([89.9, 89.999, 90.0 - 1e-7]):
        q = hq.from_euler_zyx(0.2, pitch, -0.4)
        assert hq.angle_between(hq.from_euler_zyx(*hq.to_euler_zyx(q)), q) < 1e-6


def test_non_unit_input_rejected_with_reason():
    with pytest.raises(hq.QuaternionError, match="not unit norm"):
        hq.to_euler_zyx(np.array([1.0, 0.1, 0.0, 0.0]))
    with pytest.raises(hq.QuaternionError, match="non-finite"):
        hq.check_unit([np.nan, 0, 0, 1])
    with pytest.raises(hq.QuaternionError, match="4 components"):
        hq.check_unit([1, 0, 0])
    with pytest.raises(hq.QuaternionError):
        hq.normalize([0.0, 0.0, 0.0, 0.0])


def test_scalar_order_conversions_roundtrip():
    q = random_quats(10)
    assert np.allclose(hq.xyzw_to_wxyz(hq.wxyz_to_xyzw(q)), q)
    assert np.allclose(hq.wxyz_to_xyzw(q), Rotation.from_quat(q, scalar_first=True).as_quat())


def test_canonical_sign():
    q = random_quats(50)
    c = hq.canonical(-q)
    assert np.all(c[:, 0] >= 0)
    assert np.allclose(hq.angle_between(c, q), 0.0, atol=1e-7)
    assert np.allclose(hq.canonical([0.0, -1.0, 0.0, 0.0]), [0, 1, 0, 0])


def test_from_rotvec_matches_scipy_and_is_finite_at_zero():
    v = RNG.normal(size=(100, 3)) * 0.5
    ref = Rotation.from_rotvec(v).as_quat(scalar_first=True)
    assert np.allclose(hq.from_rotvec(v), ref, atol=1e-12)
    assert np.allclose(hq.from_rotvec(np.zeros(3)), [1, 0, 0, 0])
    assert np.allclose(hq.from_rotvec(np.full(3, 1e-10)), [1, 5e-11, 5e-11, 5e-11], atol=1e-15)


def test_euler_of_one_quaternion_equals_the_batch_form_incl_gimbal_lock():
    """The float fast path for a single quaternion gives the vectorised result."""
    rng = np.random.default_rng(3)
    qs = rng.normal(size=(2000, 4))
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    c = np.cos(np.pi / 4)
    qs[:4] = [[c, 0.0, c, 0.0], [c, 0.0, -c, 0.0], [0.5, 0.5, 0.5, 0.5], [0.5, -0.5, 0.5, -0.5]]  # pitch +-90 deg
    batch = hq.to_euler_zyx(qs, check=False)
    one = np.array([hq.to_euler_zyx(q, check=False) for q in qs])
    assert np.abs(one - batch).max() < 1e-12
    assert abs(one[0, 1] - np.pi / 2) < 1e-12 and one[0, 0] == 0.0


def test_angle_between_agrees_with_scipy():
    r1 = Rotation.random(50, random_state=np.random.default_rng(1))
    r2 = Rotation.random(50, random_state=np.random.default_rng(2))
    q1 = r1.as_quat(scalar_first=True)
    q2 = -r2.as_quat(scalar_first=True)  # the sign of q must not matter
    np.testing.assert_allclose(hq.angle_between(q1, q2), (r1.inv() * r2).magnitude(), atol=1e-7)
