"""live_view's channel table and bookkeeping (pure: no rclpy, no messages, no foxglove).

- Which ROS topics become Foxglove channels (every /heli topic and /diagnostics; /clock is
  served as the protocol's server time instead) and their ``ros2msg`` schema: the full
  concatenated message definition, as the recorder stores it in the bag (rosbags' Jazzy
  typestore, :mod:`heli_bringup.bagio`).
- Reference counts of client subscriptions, so the bridge subscribes to a ROS topic only
  while some client watches it (no client = no reader = nothing added to the loop's writers).
- Parameter names (``/heli/pid.roll.p`` = node ``/heli/pid``, parameter ``roll.p``, as
  foxglove_bridge names them) and ROS parameter types <-> Foxglove values.
- Bad-client events from the SDK's log lines (its server keeps going; we count them).
"""

from __future__ import annotations

import base64
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from heli_bringup import bagio
from heli_bringup.graph import CONTRACT_TYPES
from heli_msgs_py import topics as T

MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"

# Loop topics whose messages feed the scene and the angle plots (estimate, truth, reference:
# the topic's or the one pid_node tracks, in pid_state)
SCENE_INPUTS = (T.absolute(T.ATTITUDE), T.absolute(T.GROUND_TRUTH), T.absolute(T.ATTITUDE_REF), T.absolute(T.PID_STATE))
SCENE_TOPIC = "/live_view/scene"  # foxglove.SceneUpdate (JSON)
TF_TOPIC = "/live_view/tf"  # foxglove.FrameTransforms (JSON)
RPY_TOPIC = "/live_view/rpy_deg"  # roll/pitch/yaw of estimate, truth, reference in degrees (JSON)
DERIVED_TOPICS = (SCENE_TOPIC, TF_TOPIC, RPY_TOPIC)


@dataclass(frozen=True)
class ChannelSpec:
    """One bridged topic: ROS name and type, Foxglove schema name and text."""

    topic: str
    msgtype: str  # e.g. 'geometry_msgs/msg/QuaternionStamped' (= the schema name)
    schema: str  # ros2msg text: the type's definition, then every nested one after '=' * 80 lines


def bridged(topic: str) -> bool:
    """True for the topics live_view serves: every /heli topic and /diagnostics."""
    return topic.startswith(T.NAMESPACE.rstrip("/") + "/") or topic == T.DIAGNOSTICS


def ros2msg_schema(msgtype: str) -> str:
    """Full concatenated definition of ``msgtype`` (rosbag2 / MCAP ``ros2msg`` form)."""
    return bagio.typestore().generate_msgdef(msgtype, ros_version=2)[0]


def spec(topic: str, msgtype: str) -> ChannelSpec | None:
    """The channel of ``topic`` (None if not bridged or its type is unknown to the typestore)."""
    if not bridged(topic) or not bagio.known_type(msgtype):
        return None
    return ChannelSpec(topic, msgtype, ros2msg_schema(msgtype))


def contract_channels() -> list[ChannelSpec]:
    """Channels of the contract's topics (DESIGN.md), advertised before discovery finds them."""
    return [s for t, m in CONTRACT_TYPES.items() if (s := spec(t, m)) is not None]


def header_stamp_ns(data: bytes) -> int:
    """Stamp (ns) of a CDR message that starts with a std_msgs/Header or a builtin Time (every
    contract type does); 0 when ``data`` is too short. Layout: 4-byte encapsulation header,
    int32 sec, uint32 nanosec (little endian for CDR_LE, big for CDR_BE)."""
    if len(data) < 12:
        return 0
    order = "little" if data[1] & 1 else "big"
    sec = int.from_bytes(data[4:8], order, signed=True)
    nsec = int.from_bytes(data[8:12], order)
    return max(sec * 1_000_000_000 + nsec, 0)


class Interest:
    """Which ROS topics must be subscribed: those with a client on their channel, plus the
    scene's inputs while a client watches the scene or its transforms."""

    def __init__(self) -> None:
        self.channel = Counter()  # topic -> client subscriptions
        self.scene = 0  # client subscriptions to the derived topics (scene, transforms, angles)

    def add(self, topic: str, n: int = 1) -> None:
        """A client subscribed (n = 1) or unsubscribed (n = -1) ``topic``."""
        if topic in DERIVED_TOPICS:
            self.scene = max(self.scene + n, 0)
        else:
            self.channel[topic] = max(self.channel[topic] + n, 0)
            if not self.channel[topic]:
                del self.channel[topic]

    def wanted(self) -> set[str]:
        """The ROS topics to subscribe now."""
        return set(self.channel) | (set(SCENE_INPUTS) if self.scene else set())


# ----------------------------------------------------------------------------- parameters

# rcl_interfaces/msg/ParameterType codes
NOT_SET, BOOL, INTEGER, DOUBLE, STRING, BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = range(10)


def param_name(node_fqn: str, name: str) -> str:
    """Foxglove name of parameter ``name`` of node ``node_fqn``: '/heli/pid' + 'roll.p' -> '/heli/pid.roll.p'."""
    return f"{node_fqn}.{name}"


def split_param_name(full: str) -> tuple[str, str]:
    """'/heli/pid.roll.p' -> ('/heli/pid', 'roll.p'); ValueError when it names no node."""
    node, sep, name = full.partition(".")
    if not sep or not name or not node.startswith("/") or node.endswith("/"):
        raise ValueError(f"parameter name {full!r} is not '/namespace/node.parameter'")
    return node, name


def to_foxglove(ptype: int, value: Any) -> tuple[Any, str | None]:
    """(value, type hint) for a ROS parameter: hint 'float64' / 'float64_array' /
    'byte_array' where the JSON value alone would be ambiguous, else None."""
    if ptype == DOUBLE:
        return float(value), "float64"
    if ptype == DOUBLE_ARRAY:
        return [float(x) for x in value], "float64_array"
    if ptype == BYTE_ARRAY:
        return base64.b64encode(bytes(value)).decode("ascii"), "byte_array"
    if ptype in (BOOL_ARRAY, INTEGER_ARRAY, STRING_ARRAY):
        return list(value), None
    return value, None


def _number(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"expected a number, got {v!r}")
    return float(v)


def to_ros(current: int, value: Any) -> tuple[int, Any]:
    """(ROS type, value) for a value a client sets on a parameter of type ``current``.

    A JSON number fits a double or an integer parameter (an integral number for an
    integer); a non-finite number is passed as it is and the node rejects it with its
    reason. A value of another kind raises ValueError with the reason."""
    if current == DOUBLE:
        return DOUBLE, _number(value)
    if current == INTEGER:
        f = _number(value)
        if not math.isfinite(f) or f != int(f):
            raise ValueError(f"expected an integer, got {value!r}")
        return INTEGER, int(f)
    if current == BOOL:
        if not isinstance(value, bool):
            raise ValueError(f"expected true or false, got {value!r}")
        return BOOL, value
    if current == STRING:
        if not isinstance(value, str):
            raise ValueError(f"expected a string, got {value!r}")
        return STRING, value
    if current in (BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY):
        if not isinstance(value, list):
            raise ValueError(f"expected a list, got {value!r}")
        each = {BOOL_ARRAY: BOOL, INTEGER_ARRAY: INTEGER, DOUBLE_ARRAY: DOUBLE, STRING_ARRAY: STRING}[current]
        return current, [to_ros(each, x)[1] for x in value]
    if current == BYTE_ARRAY:
        if not isinstance(value, str):
            raise ValueError(f"expected base64 bytes, got {value!r}")
        return BYTE_ARRAY, list(base64.b64decode(value, validate=True))
    raise ValueError(f"parameter type {current} cannot be set from a client")


# ----------------------------------------------------------------------------- bad clients

# SDK log lines (foxglove-sdk, pinned in requirements.txt) -> live_view event names
_SDK_EVENTS = (
    ("invalid message", "client_malformed_message"),
    ("unknown channel", "client_unknown_channel"),
    ("unknown subscription", "client_unknown_subscription"),
    ("unknown service", "client_unknown_service"),
    ("handshake failed", "client_handshake_failed"),
    ("dropping", "client_dropped"),
    ("slow", "client_slow"),
    ("backlog", "client_slow"),
    ("error", "client_error"),
)


def classify_sdk_log(level: str, message: str) -> str | None:
    """Event name for a warning/error line of the SDK's server about a client, else None."""
    if level not in ("WARNING", "ERROR", "CRITICAL"):
        return None
    m = message.lower()
    for needle, event in _SDK_EVENTS:
        if needle in m:
            return event
    return "client_other"


def connection_delta(message: str) -> int:
    """+1 for the SDK's 'Registered client' line, -1 for 'Unregistered client', else 0."""
    if message.startswith("Registered client"):
        return 1
    if message.startswith("Unregistered client"):
        return -1
    return 0


def names_by_node(full_names: Iterable[str]) -> tuple[dict[str, list[str]], list[str]]:
    """Group Foxglove parameter names by node: ({node: [param, ...]}, [bad names])."""
    out: dict[str, list[str]] = {}
    bad: list[str] = []
    for f in full_names:
        try:
            node, name = split_param_name(f)
        except ValueError:
            bad.append(f)
            continue
        out.setdefault(node, []).append(name)
    return out, bad


class RateLimit:
    """Token bucket: at most ``rate`` tokens/s on average, bursts of ``burst`` (wall s from the
    caller's clock); a call takes ``n`` tokens (a request: 1; its entries: one each). A flooding
    client gets refusals, not the nodes' parameter services."""

    def __init__(self, rate: float, burst: int) -> None:
        self.rate = float(rate)
        self.burst = float(burst)
        self._tokens = float(burst)
        self._t: float | None = None

    def allow(self, now_s: float, n: int = 1) -> bool:
        """Take ``n`` tokens at ``now_s`` if there are that many (none are taken otherwise)."""
        self._refill(now_s)
        if self._tokens >= n:
            self._tokens -= n
            return True
        return False

    def has(self, now_s: float, n: int = 1) -> bool:
        """Whether ``n`` tokens are there at ``now_s`` (nothing taken)."""
        self._refill(now_s)
        return self._tokens >= n

    def _refill(self, now_s: float) -> None:
        if self._t is not None:
            self._tokens = min(self.burst, self._tokens + (now_s - self._t) * self.rate)
        self._t = now_s


def too_many_entries(op: str, n: int, most: int) -> str | None:
    """Why a client request of ``n`` entries (parameters or names) is refused whole, or None:
    more than ``most`` in one request (live_view's ``max_request_entries``)."""
    if n <= most:
        return None
    return f"{op} with {n} entries: more than max_request_entries ({most}) in one request: refused, nothing done"


# rosidl field types -> ros2msg (flat service messages: std_srvs/Trigger and the like)
_IDL_TO_MSG = {"boolean": "bool", "octet": "byte", "float": "float32", "double": "float64", "string": "string",
               **{t: t for t in ("int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "char")}}


def flat_msgdef(fields: dict[str, str]) -> str:
    """ros2msg text of a message of plain fields (rosidl ``get_fields_and_field_types()``)."""
    lines = []
    for name, idl in fields.items():
        if idl not in _IDL_TO_MSG:
            raise ValueError(f"field {name}: type {idl!r} is not a plain ros2msg type")
        lines.append(f"{_IDL_TO_MSG[idl]} {name}")
    return "".join(f"{ln}\n" for ln in lines)
