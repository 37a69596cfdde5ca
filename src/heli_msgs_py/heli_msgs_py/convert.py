"""Message <-> numpy converters. The only place quaternions change component order.

Imports message types but not rclpy, so it is usable offline (review, tests).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Quaternion, QuaternionStamped, Vector3, Vector3Stamped
from sensor_msgs.msg import Imu, JointState, MagneticField
from std_msgs.msg import Header

from heli_msgs_py.channels import ACTUATOR_CHANNELS
from heli_msgs_py.quaternion import check_unit
from heli_msgs_py.timeutil import ns_to_stamp, stamp_to_ns


class CommandError(ValueError):
    """An actuator_cmd message is malformed (unknown channel, NaN/inf, size mismatch)."""


def header(stamp_ns: int, frame_id: str = "") -> Header:
    """A std_msgs/Header."""
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


def vec3(v: Sequence[float]) -> Vector3:
    """numpy (3,) -> Vector3."""
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def vec3_to_numpy(v: Vector3) -> np.ndarray:
    """Vector3 -> numpy (3,)."""
    return np.array([v.x, v.y, v.z], dtype=float)


def quat_msg(q_wxyz: Sequence[float]) -> Quaternion:
    """Scalar-first numpy quaternion -> geometry_msgs/Quaternion (x, y, z, w)."""
    return Quaternion(x=float(q_wxyz[1]), y=float(q_wxyz[2]), z=float(q_wxyz[3]), w=float(q_wxyz[0]))


def quat_to_numpy(q: Quaternion, check: bool = True) -> np.ndarray:
    """geometry_msgs/Quaternion -> scalar-first numpy (4,). Rejects non-unit input."""
    arr = np.array([q.w, q.x, q.y, q.z], dtype=float)
    return check_unit(arr) if check else arr


def _cov9(c: np.ndarray | float | None) -> list[float]:
    """3x3 covariance (matrix, diagonal (3,), scalar variance or None=unknown) -> 9 floats."""
    if c is None:
        return [0.0] * 9
    c = np.asarray(c, dtype=float)
    if c.ndim == 0:
        c = np.eye(3) * float(c)
    elif c.shape == (3,):
        c = np.diag(c)
    return [float(x) for x in c.reshape(9)]


def imu_msg(
    stamp_ns: int,
    gyro: Sequence[float],
    accel: Sequence[float],
    frame_id: str,
    gyro_cov: np.ndarray | float | None = None,
    accel_cov: np.ndarray | float | None = None,
    orientation_wxyz: Sequence[float] | None = None,
    orientation_cov: np.ndarray | float | None = None,
) -> Imu:
    """Build a sensor_msgs/Imu (rad/s, m/s^2 specific force).

    Without an orientation, orientation_covariance[0] = -1 (REP-145: not reported).
    """
    m = Imu()
    m.header = header(stamp_ns, frame_id)
    m.angular_velocity = vec3(gyro)
    m.linear_acceleration = vec3(accel)
    m.angular_velocity_covariance = _cov9(gyro_cov)
    m.linear_acceleration_covariance = _cov9(accel_cov)
    if orientation_wxyz is None:
        m.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        oc = [0.0] * 9
        oc[0] = -1.0
        m.orientation_covariance = oc
    else:
        m.orientation = quat_msg(orientation_wxyz)
        m.orientation_covariance = _cov9(orientation_cov)
    return m


def imu_to_numpy(m: Imu) -> tuple[int, np.ndarray, np.ndarray]:
    """sensor_msgs/Imu -> (stamp_ns, gyro rad/s (3,), accel m/s^2 (3,))."""
    return stamp_to_ns(m.header.stamp), vec3_to_numpy(m.angular_velocity), vec3_to_numpy(m.linear_acceleration)


def mag_msg(stamp_ns: int, field_tesla: Sequence[float], frame_id: str, cov: np.ndarray | float | None = None) -> MagneticField:
    """Build a sensor_msgs/MagneticField; ``field_tesla`` in tesla."""
    m = MagneticField()
    m.header = header(stamp_ns, frame_id)
    m.magnetic_field = vec3(field_tesla)
    m.magnetic_field_covariance = _cov9(cov)
    return m


def mag_to_numpy(m: MagneticField) -> tuple[int, np.ndarray]:
    """sensor_msgs/MagneticField -> (stamp_ns, field in tesla (3,))."""
    return stamp_to_ns(m.header.stamp), vec3_to_numpy(m.magnetic_field)


def command_msg(stamp_ns: int, u: Sequence[float], names: Sequence[str] = ACTUATOR_CHANNELS) -> JointState:
    """Actuator command (U_col, U_lat, U_lon, U_ped) -> sensor_msgs/JointState.

    ``stamp_ns`` is the stamp of the sensor sample this command answers.
    """
    m = JointState()
    m.header = header(stamp_ns)
    m.name = list(names)
    m.position = [float(x) for x in u]
    return m


def command_to_numpy(m: JointState) -> tuple[int, np.ndarray]:
    """sensor_msgs/JointState -> (stamp_ns, u (4,) in ACTUATOR_CHANNELS order).

    Names may come in any order and a subset is not allowed: every channel must be
    present exactly once. Raises :class:`CommandError` with a reason otherwise, or
    for NaN/inf values.
    """
    return stamp_to_ns(m.header.stamp), command_from_lists(list(m.name), list(m.position))


def command_from_lists(names: Sequence[str], pos: Sequence[float]) -> np.ndarray:
    """JointState name[] / position[] -> u (4,) in ACTUATOR_CHANNELS order, with the checks of
    :func:`command_to_numpy` (raises :class:`CommandError`)."""
    names = list(names)
    pos = list(pos)
    if len(names) != len(pos):
        raise CommandError(f"{len(names)} names but {len(pos)} positions")
    unknown = [n for n in names if n not in ACTUATOR_CHANNELS]
    if unknown:
        raise CommandError(f"unknown channel(s) {unknown}; expected {list(ACTUATOR_CHANNELS)}")
    if len(set(names)) != len(names):
        raise CommandError(f"duplicate channel names in {names}")
    missing = [n for n in ACTUATOR_CHANNELS if n not in names]
    if missing:
        raise CommandError(f"missing channel(s) {missing}")
    u = np.array([pos[names.index(n)] for n in ACTUATOR_CHANNELS], dtype=float)
    if not np.all(np.isfinite(u)):
        raise CommandError(f"non-finite command value(s): {dict(zip(ACTUATOR_CHANNELS, u.tolist(), strict=True))}")
    return u


def quaternion_stamped(stamp_ns: int, q_wxyz: Sequence[float], frame_id: str) -> QuaternionStamped:
    """Scalar-first quaternion -> geometry_msgs/QuaternionStamped."""
    return QuaternionStamped(header=header(stamp_ns, frame_id), quaternion=quat_msg(q_wxyz))


def quaternion_stamped_to_numpy(m: QuaternionStamped, check: bool = True) -> tuple[int, np.ndarray]:
    """geometry_msgs/QuaternionStamped -> (stamp_ns, q wxyz (4,))."""
    return stamp_to_ns(m.header.stamp), quat_to_numpy(m.quaternion, check=check)


def rpy_stamped(stamp_ns: int, rpy: Sequence[float], frame_id: str = "") -> Vector3Stamped:
    """[roll, pitch, yaw] rad -> geometry_msgs/Vector3Stamped (x=roll, y=pitch, z=yaw)."""
    return Vector3Stamped(header=header(stamp_ns, frame_id), vector=vec3(rpy))


def rpy_stamped_to_numpy(m: Vector3Stamped) -> tuple[int, np.ndarray]:
    """geometry_msgs/Vector3Stamped -> (stamp_ns, [roll, pitch, yaw] rad)."""
    return stamp_to_ns(m.header.stamp), vec3_to_numpy(m.vector)


def joint_state(stamp_ns: int, names: Sequence[str], values: Sequence[float]) -> JointState:
    """Named values -> sensor_msgs/JointState (position[] carries the values)."""
    m = JointState()
    m.header = header(stamp_ns)
    m.name = list(names)
    m.position = [float(v) if math.isfinite(float(v)) else float("nan") for v in values]
    return m
