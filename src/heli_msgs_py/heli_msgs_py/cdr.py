"""Serialized (CDR) forms of the loop's hot messages, without rosidl's Python objects.

Every closed-loop sample crosses three processes and a dozen publishes; rclpy's typed
path converts each message Python -> C struct -> CDR on publish and back on take, which
costs tens of microseconds per message on the rig host. The nodes on the loop therefore
publish ``bytes`` (rclpy ``Publisher.publish`` takes serialized data) built from a
:class:`Template` and subscribe with ``raw=True``, decoding with the readers below. The
bytes are exactly what ``rclpy.serialization.serialize_message`` produces for the same
message (tests pin it), so any other subscriber sees ordinary sensor_msgs / geometry_msgs.

Format: the 4-byte encapsulation header (CDR little endian, as rmw_fastrtps writes on
these hosts), then the fields in order, each primitive aligned to its size relative to the
end of the header (XCDR1: doubles to 8). Strings are uint32 length incl. the NUL, bytes,
NUL; sequences are uint32 count then the elements.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from heli_msgs_py.channels import ACTUATOR_CHANNELS
from heli_msgs_py.convert import command_from_lists
from heli_msgs_py.timeutil import NS_PER_S, stamp_to_ns

ENCAPSULATION_LE = b"\x00\x01\x00\x00"  # CDR_LE, options 0
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_QUAT = struct.Struct("<4d")


class CdrError(ValueError):
    """Serialized data that is not a well-formed message of the expected type."""


# ----------------------------------------------------------------------------- writing


class Template:
    """Serialized bytes of one message whose strings and sequence lengths are fixed, with
    named numeric slots written in place: ``set(slot, *values)`` then ``data()``."""

    def __init__(self, buf: bytearray, slots: dict[str, tuple[int, struct.Struct]]) -> None:
        self._buf = buf
        self._slots = slots

    def set(self, slot: str, *values: float) -> None:
        """Write the slot's values (a stamp: sec, nanosec; a vector: its doubles)."""
        off, st = self._slots[slot]
        st.pack_into(self._buf, off, *values)

    def set_stamp(self, stamp_ns: int, slot: str = "stamp") -> None:
        """header.stamp from ns."""
        sec, nsec = divmod(int(stamp_ns), NS_PER_S)
        self.set(slot, sec, nsec)

    def data(self) -> bytes:
        """The serialized message (a copy: safe to publish while the template is reused)."""
        return bytes(self._buf)

    def message(self, stamp_ns: int, **slots: Sequence[float]) -> bytes:
        """Stamp and the given slots' values written, the serialized message returned:
        ``pub.publish(t.message(stamp, vector=rpy))``."""
        self.set_stamp(stamp_ns)
        for name, values in slots.items():
            self.set(name, *values)
        return bytes(self._buf)


class Layout:
    """Builds a :class:`Template` field by field, in message order."""

    def __init__(self) -> None:
        self._b = bytearray(ENCAPSULATION_LE)
        self._slots: dict[str, tuple[int, struct.Struct]] = {}

    def _align(self, n: int) -> None:
        self._b += bytes((-(len(self._b) - 4)) % n)

    def u32(self, v: int) -> Layout:
        """A constant uint32 (a sequence count)."""
        self._align(4)
        self._b += _U32.pack(v)
        return self

    def string(self, s: str) -> Layout:
        """A constant string."""
        b = s.encode("utf-8")
        self.u32(len(b) + 1)
        self._b += b + b"\0"
        return self

    def slot(self, name: str, fmt: str, align: int) -> Layout:
        """A variable field of struct format ``fmt`` (little endian implied)."""
        self._align(align)
        st = struct.Struct("<" + fmt)
        self._slots[name] = (len(self._b), st)
        self._b += bytes(st.size)
        return self

    def header(self, frame_id: str) -> Layout:
        """std_msgs/Header: slot "stamp" (sec, nanosec), constant frame_id."""
        return self.slot("stamp", "iI", 4).string(frame_id)

    def doubles(self, name: str, n: int) -> Layout:
        """A fixed array of n float64 (Vector3: 3, Quaternion: 4 x y z w, covariance: 9)."""
        return self.slot(name, f"{n}d", 8)

    def double_seq(self, name: str, n: int) -> Layout:
        """A float64[] of constant length n (slot ``name`` when n > 0)."""
        self.u32(n)
        return self.doubles(name, n) if n else self

    def string_seq(self, items: Sequence[str]) -> Layout:
        """A constant string[]."""
        self.u32(len(items))
        for s in items:
            self.string(s)
        return self

    def build(self) -> Template:
        """The template (zeros in every slot)."""
        return Template(bytearray(self._b), dict(self._slots))


def imu_template(frame_id: str) -> Template:
    """sensor_msgs/Imu; slots stamp, orientation (x y z w), orientation_covariance,
    angular_velocity, angular_velocity_covariance, linear_acceleration,
    linear_acceleration_covariance."""
    return (
        Layout()
        .header(frame_id)
        .doubles("orientation", 4)
        .doubles("orientation_covariance", 9)
        .doubles("angular_velocity", 3)
        .doubles("angular_velocity_covariance", 9)
        .doubles("linear_acceleration", 3)
        .doubles("linear_acceleration_covariance", 9)
        .build()
    )


def mag_template(frame_id: str) -> Template:
    """sensor_msgs/MagneticField; slots stamp, magnetic_field, magnetic_field_covariance."""
    return Layout().header(frame_id).doubles("magnetic_field", 3).doubles("magnetic_field_covariance", 9).build()


def quaternion_stamped_template(frame_id: str) -> Template:
    """geometry_msgs/QuaternionStamped; slots stamp, quaternion (x y z w)."""
    return Layout().header(frame_id).doubles("quaternion", 4).build()


def vector3_stamped_template(frame_id: str) -> Template:
    """geometry_msgs/Vector3Stamped; slots stamp, vector."""
    return Layout().header(frame_id).doubles("vector", 3).build()


def joint_state_template(names: Sequence[str], frame_id: str = "") -> Template:
    """sensor_msgs/JointState with position[] only (velocity[], effort[] empty); slots
    stamp, position."""
    return Layout().header(frame_id).string_seq(list(names)).double_seq("position", len(names)).u32(0).u32(0).build()


def clock_template() -> Template:
    """rosgraph_msgs/Clock; slot stamp (sec, nanosec of clock)."""
    return Layout().slot("stamp", "iI", 4).build()


def imu_template_like(m: object) -> Template:
    """An Imu template holding every field of the typed message ``m`` (e.g. from
    convert.imu_msg: constant covariances, orientation not reported); per sample only
    stamp / rates / accel need setting."""
    t = imu_template(m.header.frame_id)  # type: ignore[attr-defined]
    t.set_stamp(stamp_to_ns(m.header.stamp))  # type: ignore[attr-defined]
    o, w, a = m.orientation, m.angular_velocity, m.linear_acceleration  # type: ignore[attr-defined]
    t.set("orientation", o.x, o.y, o.z, o.w)
    t.set("orientation_covariance", *m.orientation_covariance)  # type: ignore[attr-defined]
    t.set("angular_velocity", w.x, w.y, w.z)
    t.set("angular_velocity_covariance", *m.angular_velocity_covariance)  # type: ignore[attr-defined]
    t.set("linear_acceleration", a.x, a.y, a.z)
    t.set("linear_acceleration_covariance", *m.linear_acceleration_covariance)  # type: ignore[attr-defined]
    return t


def mag_template_like(m: object) -> Template:
    """A MagneticField template holding every field of the typed message ``m``."""
    t = mag_template(m.header.frame_id)  # type: ignore[attr-defined]
    t.set_stamp(stamp_to_ns(m.header.stamp))  # type: ignore[attr-defined]
    f = m.magnetic_field  # type: ignore[attr-defined]
    t.set("magnetic_field", f.x, f.y, f.z)
    t.set("magnetic_field_covariance", *m.magnetic_field_covariance)  # type: ignore[attr-defined]
    return t


def xyzw(q_wxyz: Sequence[float]) -> tuple[float, float, float, float]:
    """Scalar-first quaternion -> the message order x, y, z, w."""
    return float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]), float(q_wxyz[0])


def finite_or_nan(values: Sequence[float]) -> list[float]:
    """inf -> nan, as convert.joint_state does for values that are not numbers."""
    return [v if math.isfinite(v) else math.nan for v in map(float, values)]


# ----------------------------------------------------------------------------- reading


class Reader:
    """Sequential reader of one serialized message; raises :class:`CdrError` on truncated
    or malformed data."""

    def __init__(self, data: bytes | bytearray | memoryview) -> None:
        self.b = memoryview(data).cast("B") if not isinstance(data, bytes) else data
        if len(self.b) < 4:
            raise CdrError(f"{len(self.b)} bytes: shorter than the encapsulation header")
        if bytes(self.b[0:2]) != ENCAPSULATION_LE[0:2]:
            raise CdrError(f"encapsulation {bytes(self.b[0:2]).hex()} is not CDR little endian (0001)")
        self.pos = 4

    def _need(self, n: int) -> None:
        if self.pos + n > len(self.b):
            raise CdrError(f"truncated message: {len(self.b)} bytes, needs {self.pos + n}")

    def _align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def u32(self) -> int:
        """uint32."""
        self._align(4)
        self._need(4)
        (v,) = _U32.unpack_from(self.b, self.pos)
        self.pos += 4
        return v

    def string(self) -> str:
        """string (length incl. NUL)."""
        n = self.u32()
        if n == 0:
            return ""
        self._need(n)
        raw = bytes(self.b[self.pos : self.pos + n - 1])
        self.pos += n
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise CdrError(f"string is not UTF-8: {e}") from None

    def stamp_ns(self) -> int:
        """builtin_interfaces/Time -> ns."""
        self._align(4)
        self._need(8)
        sec, nsec = _STAMP.unpack_from(self.b, self.pos)
        self.pos += 8
        return sec * NS_PER_S + nsec

    def header(self) -> tuple[int, str]:
        """std_msgs/Header -> (stamp ns, frame_id)."""
        return self.stamp_ns(), self.string()

    def doubles(self, n: int) -> np.ndarray:
        """n float64."""
        self._align(8)
        self._need(8 * n)
        out = np.frombuffer(self.b, dtype="<f8", count=n, offset=self.pos).copy()
        self.pos += 8 * n
        return out

    def skip_doubles(self, n: int) -> None:
        """Step over n float64."""
        if n:
            self._align(8)
            self._need(8 * n)
            self.pos += 8 * n

    def string_seq(self) -> list[str]:
        """string[]."""
        n = self.u32()
        if n > len(self.b):
            raise CdrError(f"string[] count {n} exceeds the message size")
        return [self.string() for _ in range(n)]

    def double_seq(self) -> np.ndarray:
        """float64[]."""
        n = self.u32()
        if 8 * n > len(self.b):
            raise CdrError(f"float64[] count {n} exceeds the message size")
        return self.doubles(n) if n else np.zeros(0)


class _HeaderLayout:
    """Where the float64 of a header + float64-only message start, learnt from its last
    well-formed message (one per decoder). A message of the same size whose bytes from the
    frame_id's length up to that offset are the same (every message of one publisher: same
    frame_id) has them at the same offsets: read there, the values are the full read's, without
    parsing the header's string again. Anything else takes the full read (and its errors).

    A decoder tests :meth:`offset` inline (the hot path: no call beyond it) and otherwise takes
    :meth:`full_read`, which walks the message with its ``body`` and learns the layout."""

    __slots__ = ("body", "lay")

    def __init__(self, body: Callable[[Reader], Any]) -> None:
        self.body = body  # the full read of the fields after the header, from the first float64
        self.lay: tuple[int, bytes, int] | None = None  # (size, data[12:off], off), replaced as one

    def offset(self, data: bytes) -> int:
        """The learnt offset of the first float64 if ``data`` has that layout, else -1."""
        lay = self.lay
        if lay is not None and type(data) is bytes and len(data) == lay[0] and data[12:lay[2]] == lay[1] \
                and data[0:2] == ENCAPSULATION_LE[0:2]:
            return lay[2]
        return -1

    def full_read(self, data: bytes) -> tuple[int, Any]:
        """(stamp ns, ``body``'s value) by the Reader's walk (its errors); the layout is learnt
        when that walk read ``data`` to its last byte (a bytes object: a buffer may change)."""
        r = Reader(data)
        stamp, _ = r.header()
        r._align(8)
        off = r.pos
        out = self.body(r)
        if r.pos == len(data) and type(data) is bytes:
            self.lay = (len(data), data[12:off], off)
        return stamp, out


def _imu_body(r: Reader) -> tuple[np.ndarray, np.ndarray]:
    r.skip_doubles(13)  # orientation, its covariance
    g = r.doubles(3)
    r.skip_doubles(9)
    a = r.doubles(3)
    r.skip_doubles(9)  # a truncated covariance is a malformed message too
    return g, a


def _mag_body(r: Reader) -> np.ndarray:
    f = r.doubles(3)
    r.skip_doubles(9)
    return f


def _quaternion_body(r: Reader) -> np.ndarray:
    x, y, z, w = r.doubles(4)
    return np.array([w, x, y, z])


_IMU_LAYOUT = _HeaderLayout(_imu_body)
_MAG_LAYOUT = _HeaderLayout(_mag_body)
_QUATERNION_LAYOUT = _HeaderLayout(_quaternion_body)


def _stamp_at_4(data: bytes) -> int:
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * NS_PER_S + nsec


def _f8(data: bytes, n: int, off: int) -> np.ndarray:
    return np.frombuffer(data, dtype="<f8", count=n, offset=off).copy()


def imu_to_numpy(data: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """Serialized sensor_msgs/Imu -> (stamp_ns, angular_velocity (3,), linear_acceleration (3,))
    as convert.imu_to_numpy."""
    off = _IMU_LAYOUT.offset(data)
    if off >= 0:  # orientation 4, covariance 9, then g 3, covariance 9, then a 3
        return _stamp_at_4(data), _f8(data, 3, off + 104), _f8(data, 3, off + 200)
    stamp, (g, a) = _IMU_LAYOUT.full_read(data)
    return stamp, g, a


def mag_to_numpy(data: bytes) -> tuple[int, np.ndarray]:
    """Serialized sensor_msgs/MagneticField -> (stamp_ns, field T (3,)) as convert.mag_to_numpy."""
    off = _MAG_LAYOUT.offset(data)
    if off >= 0:
        return _stamp_at_4(data), _f8(data, 3, off)
    return _MAG_LAYOUT.full_read(data)


def quaternion_stamped_to_numpy(data: bytes) -> tuple[int, np.ndarray]:
    """Serialized geometry_msgs/QuaternionStamped -> (stamp_ns, q wxyz (4,)), unchecked (the
    caller validates the norm)."""
    off = _QUATERNION_LAYOUT.offset(data)
    if off >= 0:
        x, y, z, w = _QUAT.unpack_from(data, off)
        return _stamp_at_4(data), np.array([w, x, y, z])
    return _QUATERNION_LAYOUT.full_read(data)


def vector3_stamped_to_numpy(data: bytes) -> tuple[int, np.ndarray]:
    """Serialized geometry_msgs/Vector3Stamped -> (stamp_ns, vector (3,))."""
    r = Reader(data)
    stamp, _ = r.header()
    return stamp, r.doubles(3)


def joint_state_to_lists(data: bytes) -> tuple[int, list[str], list[float]]:
    """Serialized sensor_msgs/JointState -> (stamp_ns, name[], position[]); velocity and
    effort are read past (checked for size) and dropped."""
    r = Reader(data)
    stamp, _ = r.header()
    names = r.string_seq()
    pos = r.double_seq().tolist()
    r.double_seq()
    r.double_seq()
    return stamp, names, pos


# the last well-formed command's layout: (size, bytes between stamp and positions, bytes after
# them, positions offset, their struct, ACTUATOR_CHANNELS order as indices into them)
_COMMAND_LAYOUT: list[tuple[int, bytes, bytes, int, struct.Struct, tuple[int, ...]] | None] = [None]


def command_to_numpy(data: bytes) -> tuple[int, np.ndarray]:
    """Serialized actuator command (JointState) -> (stamp_ns, u (4,) in ACTUATOR_CHANNELS
    order), with the checks of convert.command_to_numpy (CommandError with a reason).

    A command whose bytes around its stamp and positions are those of the last well-formed
    one (same frame_id, names, counts: every command of a run) is read at their offsets:
    the same values as the full read, without parsing the names again."""
    lay = _COMMAND_LAYOUT[0]
    if lay is not None and type(data) is bytes:
        size, head, tail, off, st, order = lay
        if len(data) == size and data[off + st.size:] == tail and data[12:off] == head and data[0:2] == ENCAPSULATION_LE[0:2]:
            pos = st.unpack_from(data, off)
            if all(map(math.isfinite, pos)):
                return _stamp_at_4(data), np.array([pos[i] for i in order], dtype=float)
    stamp, names, pos = joint_state_to_lists(data)
    u = command_from_lists(names, pos)
    _learn_command_layout(data, stamp, names, pos)
    return stamp, u


def _learn_command_layout(data: bytes, stamp: int, names: list[str], pos: list[float]) -> None:
    """Remember ``data``'s layout if it is exactly a position-only JointState as
    :func:`joint_state_template` writes it (else keep the previous one)."""
    if type(data) is not bytes or len(data) < 12:
        return
    t = joint_state_template(names, Reader(data).header()[1])
    if t.message(stamp, position=pos) != data:
        return
    off, st = t._slots["position"]
    order = tuple(names.index(n) for n in ACTUATOR_CHANNELS)
    _COMMAND_LAYOUT[0] = (len(data), data[12:off], data[off + st.size:], off, st, order)


__all__ = [
    "CdrError",
    "Layout",
    "Reader",
    "Template",
    "clock_template",
    "command_to_numpy",
    "finite_or_nan",
    "imu_template",
    "imu_template_like",
    "imu_to_numpy",
    "joint_state_template",
    "joint_state_to_lists",
    "mag_template",
    "mag_template_like",
    "mag_to_numpy",
    "quaternion_stamped_template",
    "quaternion_stamped_to_numpy",
    "vector3_stamped_template",
    "vector3_stamped_to_numpy",
    "xyzw",
]
