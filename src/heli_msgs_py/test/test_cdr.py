"""heli_msgs_py.cdr: rclpy deserializes a template's bytes into exactly the typed message
built with heli_msgs_py.convert (every field equal); the readers decode what rclpy
serializes; malformed data raises CdrError.

(Byte equality with ``serialize_message`` is not the test: rmw_fastrtps leaves its
alignment padding uninitialised and may append a few spare bytes after a JointState;
readers ignore both.)"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, MagneticField

from heli_msgs_py import cdr, convert
from heli_msgs_py.channels import ACTUATOR_CHANNELS, ROTOR_STATE_NAMES
from heli_msgs_py.convert import CommandError
from heli_msgs_py.timeutil import ns_to_stamp

FRAMES = ["", "a", "imu_link", "rig_reference", "x" * 7, "y" * 12, "grad_é"]
RNG = np.random.default_rng(7)


def _stamp() -> int:
    return int(RNG.integers(0, 2**31 - 1)) * 1_000_000_000 + int(RNG.integers(0, 999_999_999))


def _v(n: int) -> list[float]:
    return RNG.normal(0.0, 10.0, n).tolist()


@pytest.mark.parametrize("frame", FRAMES)
def test_imu_template_is_bit_exact(frame: str) -> None:
    stamp, q, g, a = _stamp(), _v(4), _v(3), _v(3)
    oc, gc, ac = _v(9), _v(9), _v(9)
    m = Imu()
    m.header = convert.header(stamp, frame)
    m.orientation = convert.quat_msg(q)
    m.orientation_covariance = oc
    m.angular_velocity, m.angular_velocity_covariance = convert.vec3(g), gc
    m.linear_acceleration, m.linear_acceleration_covariance = convert.vec3(a), ac
    t = cdr.imu_template(frame)
    t.set_stamp(stamp)
    t.set("orientation", *cdr.xyzw(q))
    t.set("orientation_covariance", *oc)
    t.set("angular_velocity", *g)
    t.set("angular_velocity_covariance", *gc)
    t.set("linear_acceleration", *a)
    t.set("linear_acceleration_covariance", *ac)
    assert deserialize_message(t.data(), Imu) == m
    ref = serialize_message(m)
    s, g2, a2 = cdr.imu_to_numpy(ref)
    assert s == stamp and g2.tolist() == g and a2.tolist() == a


@pytest.mark.parametrize("frame", FRAMES)
def test_mag_quaternion_vector_templates_are_bit_exact(frame: str) -> None:
    stamp, f, fc, q, v = _stamp(), _v(3), _v(9), _v(4), _v(3)
    t = cdr.mag_template(frame)
    t.set_stamp(stamp)
    t.set("magnetic_field", *f)
    t.set("magnetic_field_covariance", *fc)
    m = convert.mag_msg(stamp, f, frame, np.array(fc).reshape(3, 3))
    assert deserialize_message(t.data(), MagneticField) == m
    ref = serialize_message(m)
    assert cdr.mag_to_numpy(ref)[0] == stamp and cdr.mag_to_numpy(ref)[1].tolist() == f

    t = cdr.quaternion_stamped_template(frame)
    t.set_stamp(stamp)
    t.set("quaternion", *cdr.xyzw(q))
    m = convert.quaternion_stamped(stamp, q, frame)
    assert deserialize_message(t.data(), QuaternionStamped) == m
    ref = serialize_message(m)
    s, q2 = cdr.quaternion_stamped_to_numpy(ref)
    assert s == stamp and q2.tolist() == q

    t = cdr.vector3_stamped_template(frame)
    t.set_stamp(stamp)
    t.set("vector", *v)
    m = convert.rpy_stamped(stamp, v, frame)
    assert deserialize_message(t.data(), Vector3Stamped) == m
    ref = serialize_message(m)
    assert cdr.vector3_stamped_to_numpy(ref)[1].tolist() == v


@pytest.mark.parametrize("names", [list(ACTUATOR_CHANNELS), list(ROTOR_STATE_NAMES), ["a", "bc", "def", "ghij", "k"], []])
@pytest.mark.parametrize("frame", ["", "base_link"])
def test_joint_state_template_is_bit_exact(names: list[str], frame: str) -> None:
    stamp, vals = _stamp(), _v(len(names))
    t = cdr.joint_state_template(names, frame)
    t.set_stamp(stamp)
    if names:
        t.set("position", *vals)
    m = convert.joint_state(stamp, names, vals)
    m.header.frame_id = frame
    assert deserialize_message(t.data(), JointState) == m
    ref = serialize_message(m)
    s, n2, p2 = cdr.joint_state_to_lists(ref)
    assert (s, n2, p2) == (stamp, names, vals)


def test_clock_template_and_reuse() -> None:
    t = cdr.clock_template()
    for stamp in (0, 20_000_000, _stamp()):
        t.set_stamp(stamp)
        assert deserialize_message(t.data(), Clock) == Clock(clock=ns_to_stamp(stamp))
    first = t.data()
    t.set_stamp(1)
    assert first != t.data()  # data() is a copy: the published bytes do not change under reuse


def test_joint_state_reader_takes_velocity_and_effort() -> None:
    m = JointState(name=["a", "b"], position=[1.0, 2.0], velocity=[3.0], effort=[4.0, 5.0, 6.0])
    assert cdr.joint_state_to_lists(serialize_message(m))[1:] == (["a", "b"], [1.0, 2.0])


def test_command_to_numpy_orders_and_checks_like_convert() -> None:
    names = ["pedal", "collective", "longitudinal", "lateral"]
    data = serialize_message(convert.command_msg(40_000_000, [4.0, 1.0, 3.0, 2.0], names))
    stamp, u = cdr.command_to_numpy(data)
    assert stamp == 40_000_000 and u.tolist() == [1.0, 2.0, 3.0, 4.0]
    for bad_names, bad_pos, why in (
        (["collective", "lateral", "longitudinal"], [0.0] * 3, "missing"),
        ([*ACTUATOR_CHANNELS, "rotor"], [0.0] * 5, "unknown"),
        (list(ACTUATOR_CHANNELS), [0.0, math.nan, 0.0, 0.0], "non-finite"),
        (list(ACTUATOR_CHANNELS), [0.0] * 3, "names but"),
    ):
        data = serialize_message(JointState(name=bad_names, position=bad_pos))
        with pytest.raises(CommandError, match=why):
            cdr.command_to_numpy(data)


def test_command_layout_read_equals_the_full_read() -> None:
    """Commands of one layout after the first (read at offsets) decode exactly as the full read
    does; another layout, a non-finite value and a cut message still take the full read's path."""
    def full(data: bytes) -> tuple[int, list[float]]:
        stamp, names, pos = cdr.joint_state_to_lists(data)
        return stamp, convert.command_from_lists(names, pos).tolist()

    for names, frame in ((list(ACTUATOR_CHANNELS), ""), (["pedal", "collective", "longitudinal", "lateral"], "rig")):
        t = cdr.joint_state_template(names, frame)
        for _ in range(50):
            data = t.message(_stamp(), position=RNG.normal(0.0, 3.0, 4).tolist())
            stamp, u = cdr.command_to_numpy(data)
            assert (stamp, u.tolist()) == full(data)
        assert cdr._COMMAND_LAYOUT[0] is not None and cdr._COMMAND_LAYOUT[0][5] == tuple(names.index(n) for n in ACTUATOR_CHANNELS)
        bad = t.message(_stamp(), position=[0.0, math.inf, 0.0, 0.0])
        with pytest.raises(CommandError, match="non-finite"):
            cdr.command_to_numpy(bad)
        with pytest.raises(cdr.CdrError):
            cdr.command_to_numpy(data[:-9])
        # a JointState with velocities: another layout, read in full
        extra = serialize_message(JointState(name=names, position=[1.0, 2.0, 3.0, 4.0], velocity=[0.5] * 4))
        assert cdr.command_to_numpy(extra)[1].tolist() == full(extra)[1]


def _full_header_read(data: bytes, n_skip_first: int, reads: tuple[tuple[int, int], ...]) -> tuple:
    """The Reader's own walk: header, then (skip, count) float64 blocks."""
    r = cdr.Reader(data)
    stamp, _ = r.header()
    out = [stamp]
    r.skip_doubles(n_skip_first)
    for skip, n in reads:
        out.append(r.doubles(n).tolist())
        r.skip_doubles(skip)
    return tuple(out)


def test_header_layout_reads_equal_the_full_read() -> None:
    """imu/mag/quaternion messages after the first of a layout (read at the learnt offsets) decode
    exactly as the Reader's full walk; another frame_id or size, a cut message, another
    encapsulation and a bytearray take the full read (and its errors)."""
    def imu(d: bytes) -> tuple:
        st, g, a = cdr.imu_to_numpy(d)
        return st, g.tolist(), a.tolist()

    def mag(d: bytes) -> tuple:
        st, f = cdr.mag_to_numpy(d)
        return st, f.tolist()

    def quat(d: bytes) -> tuple:
        st, q = cdr.quaternion_stamped_to_numpy(d)
        return st, q.tolist()

    for frame in FRAMES:  # each frame_id relearns the layout, the next messages use it
        ti, tm, tq = cdr.imu_template(frame), cdr.mag_template(frame), cdr.quaternion_stamped_template(frame)
        for _ in range(20):
            di = ti.message(_stamp(), orientation=_v(4), angular_velocity=_v(3), linear_acceleration=_v(3))
            assert imu(di) == _full_header_read(di, 13, ((9, 3), (9, 3)))
            dm = tm.message(_stamp(), magnetic_field=_v(3))
            assert mag(dm) == _full_header_read(dm, 0, ((9, 3),))
            dq = tq.message(_stamp(), quaternion=_v(4))
            x, y, z, w = _full_header_read(dq, 0, ((0, 4),))[1]
            assert quat(dq) == (cdr.Reader(dq).stamp_ns(), [w, x, y, z])
        assert cdr._IMU_LAYOUT.lay is not None and cdr._IMU_LAYOUT.lay[0] == len(di)
        for bad in (di[:-8], di[:40], b"\x00\x00" + di[2:]):
            with pytest.raises(cdr.CdrError):
                cdr.imu_to_numpy(bad)
        with pytest.raises(cdr.CdrError):
            cdr.quaternion_stamped_to_numpy(dq[:-1])
        assert imu(bytearray(di)) == imu(di) and quat(memoryview(dq)) == quat(dq)
    # rclpy's own bytes (its padding, maybe spare bytes) decode as what was set
    m = convert.imu_msg(7_000_000_001, (0.1, 0.2, 0.3), (0.0, 0.1, 9.8), "imu_link")
    d = serialize_message(m)
    for _ in range(2):
        assert imu(d) == (7_000_000_001, [0.1, 0.2, 0.3], [0.0, 0.1, 9.8])


def test_malformed_data_raises_cdr_error() -> None:
    good = serialize_message(convert.imu_msg(1, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8), "imu_link"))
    for n in (0, 3, 10, 30, len(good) - 1):
        with pytest.raises(cdr.CdrError):
            cdr.imu_to_numpy(good[:n])
    with pytest.raises(cdr.CdrError, match="little endian"):
        cdr.imu_to_numpy(b"\x00\x00\x00\x00" + good[4:])
    huge_count = serialize_message(JointState(name=["a"]))
    # name[] count = 2**31: must not try to read billions of strings
    bad = huge_count[:20] + (2**31).to_bytes(4, "little") + huge_count[24:]  # after stamp, frame_id
    with pytest.raises(cdr.CdrError):
        cdr.joint_state_to_lists(bad)


def test_decoders_round_trip_rclpy_messages() -> None:
    """What rclpy deserializes from a template's bytes equals what was set."""
    t = cdr.imu_template("imu_link")
    t.set_stamp(123_456_789_012)
    t.set("angular_velocity", 0.1, -0.2, 0.3)
    m = deserialize_message(t.data(), Imu)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (123, 456_789_012, "imu_link")
    assert (m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z) == (0.1, -0.2, 0.3)
    q = cdr.quaternion_stamped_template("rig")
    q.set("quaternion", *cdr.xyzw((0.5, 0.5, -0.5, 0.5)))
    mq = deserialize_message(q.data(), QuaternionStamped)
    assert (mq.quaternion.w, mq.quaternion.x, mq.quaternion.y, mq.quaternion.z) == (0.5, 0.5, -0.5, 0.5)
    mv = deserialize_message(cdr.vector3_stamped_template("").data(), Vector3Stamped)
    assert mv.vector.x == 0.0
    mm = deserialize_message(cdr.mag_template("imu_link").data(), MagneticField)
    assert mm.header.frame_id == "imu_link"


def test_templates_like_typed_messages() -> None:
    m = convert.imu_msg(5_000_000, (0.1, 0.2, 0.3), (0.0, 0.1, 9.8), "imu_link", gyro_cov=1e-4, accel_cov=np.array([1.0, 2.0, 3.0]))
    assert deserialize_message(cdr.imu_template_like(m).data(), Imu) == m
    assert m.orientation_covariance[0] == -1.0  # not reported: kept by the template
    mm = convert.mag_msg(5_000_000, (2e-5, 0.0, -4e-5), "imu_link", cov=np.eye(3) * 1e-12)
    assert deserialize_message(cdr.mag_template_like(mm).data(), MagneticField) == mm


def test_message_sets_stamp_and_slots_in_one_call() -> None:
    t = cdr.vector3_stamped_template("rig")
    m = deserialize_message(t.message(42_000_000_007, vector=(1.0, -2.0, 3.5)), Vector3Stamped)
    assert m == convert.rpy_stamped(42_000_000_007, (1.0, -2.0, 3.5), "rig")
    with pytest.raises(struct.error):
        t.message(0, vector=(1.0, 2.0))  # wrong count: refused, not padded
