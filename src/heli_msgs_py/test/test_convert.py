"""Message <-> numpy converters and units."""

import math

import numpy as np
import pytest

from heli_msgs_py import convert, units
from heli_msgs_py.channels import ACTUATOR_CHANNELS, pid_state_names
from heli_msgs_py.timeutil import ns_to_stamp, stamp_to_ns
from heli_msgs_py.topics import absolute


def test_imu_roundtrip_and_rep145_orientation_flag():
    m = convert.imu_msg(1_234_567_890_123, [0.1, -0.2, 0.3], [0.0, 0.0, 9.81], "imu_link", gyro_cov=1e-4, accel_cov=[1, 2, 3])
    ns, g, a = convert.imu_to_numpy(m)
    assert ns == 1_234_567_890_123
    assert np.allclose(g, [0.1, -0.2, 0.3]) and np.allclose(a, [0, 0, 9.81])
    assert m.orientation_covariance[0] == -1.0
    assert m.angular_velocity_covariance[0] == pytest.approx(1e-4)
    assert list(m.linear_acceleration_covariance[::4]) == [1.0, 2.0, 3.0]
    assert m.header.frame_id == "imu_link"


def test_imu_with_orientation():
    q = [math.cos(0.2), 0.0, math.sin(0.2), 0.0]
    m = convert.imu_msg(0, [0, 0, 0], [0, 0, 0], "imu_link", orientation_wxyz=q, orientation_cov=np.eye(3) * 0.01)
    assert m.orientation.w == pytest.approx(q[0]) and m.orientation.y == pytest.approx(q[2])
    assert m.orientation_covariance[0] == pytest.approx(0.01)


def test_mag_tesla_and_microtesla():
    m = convert.mag_msg(5, units.ut_to_tesla([20.0, -5.0, 40.0]), "imu_link")
    ns, b = convert.mag_to_numpy(m)
    assert ns == 5
    assert np.allclose(units.tesla_to_ut(b), [20.0, -5.0, 40.0])
    assert m.magnetic_field.z == pytest.approx(40e-6)


def test_command_roundtrip_any_name_order():
    m = convert.command_msg(42, [0.018315, 0.1, -0.2, 0.01])
    assert list(m.name) == list(ACTUATOR_CHANNELS)
    m.name = list(reversed(m.name))
    m.position = list(reversed(m.position))
    ns, u = convert.command_to_numpy(m)
    assert ns == 42 and np.allclose(u, [0.018315, 0.1, -0.2, 0.01])


@pytest.mark.parametrize(
    "names,pos,reason",
    [
        (["collective", "lateral", "longitudinal", "rudder"], [0, 0, 0, 0], "unknown channel"),
        (["collective", "lateral", "longitudinal"], [0, 0, 0], "missing channel"),
        (["collective", "lateral", "longitudinal", "pedal"], [0, float("nan"), 0, 0], "non-finite"),
        (["collective", "lateral", "longitudinal", "pedal"], [0, float("inf"), 0, 0], "non-finite"),
        (["collective", "lateral", "longitudinal", "pedal"], [0, 0, 0], "names but"),
        (["collective", "collective", "longitudinal", "pedal"], [0, 0, 0, 0], "duplicate"),
    ],
)
def test_bad_commands_rejected_with_reason(names, pos, reason):
    m = convert.command_msg(0, [0, 0, 0, 0])
    m.name, m.position = names, pos
    with pytest.raises(convert.CommandError, match=reason):
        convert.command_to_numpy(m)


def test_quaternion_stamped_order_and_rejection():
    m = convert.quaternion_stamped(7, [0.5, 0.5, -0.5, 0.5], "world")
    assert (m.quaternion.x, m.quaternion.y, m.quaternion.z, m.quaternion.w) == (0.5, -0.5, 0.5, 0.5)
    ns, q = convert.quaternion_stamped_to_numpy(m)
    assert ns == 7 and np.allclose(q, [0.5, 0.5, -0.5, 0.5])
    m.quaternion.w = 2.0
    with pytest.raises(ValueError, match="not unit norm"):
        convert.quaternion_stamped_to_numpy(m)


def test_rpy_stamped():
    m = convert.rpy_stamped(3, [0.1, 0.2, 0.3])
    assert convert.rpy_stamped_to_numpy(m)[1].tolist() == [0.1, 0.2, 0.3]


def test_stamp_roundtrip():
    for ns in [0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789]:
        assert stamp_to_ns(ns_to_stamp(ns)) == ns


def test_wrap_angle():
    assert units.wrap_angle(math.pi) == pytest.approx(math.pi)
    assert units.wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert units.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert np.allclose(units.wrap_angle(np.array([0.1, 2 * math.pi + 0.1])), [0.1, 0.1])


def test_wrap_angle_float_path_is_the_array_path():
    """One float (the controllers' per-sample path) wraps to exactly the array path's value."""
    edges = [math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 0.0, -0.0, 1e300, -1e-300,
             math.nextafter(math.pi, 0.0), math.nextafter(-math.pi, 0.0), math.nextafter(math.pi, 4.0)]
    xs = np.concatenate([np.random.default_rng(3).uniform(-60.0, 60.0, 20000), edges])
    arr = units.wrap_angle(xs)
    one = np.array([units.wrap_angle(float(x)) for x in xs])
    assert np.array_equal(one, arr)
    assert isinstance(units.wrap_angle(1.0), float)
    with np.errstate(invalid="ignore"):
        assert all(math.isnan(units.wrap_angle(v)) and math.isnan(units.wrap_angle(np.array([v]))[0])
                   for v in (math.nan, math.inf, -math.inf))


def test_topic_names():
    assert absolute("imu/data_raw") == "/heli/imu/data_raw"
    assert absolute("/clock") == "/clock"
    assert pid_state_names()[0] == "roll.reference"
