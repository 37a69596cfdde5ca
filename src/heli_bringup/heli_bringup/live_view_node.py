"""live_view: the running graph in Foxglove, over the Foxglove WebSocket protocol (issue 15).

Serves ws://127.0.0.1:8765 (parameters ``host``/``port``; loopback unless told otherwise) under
both subprotocol names, ``foxglove.sdk.v1`` and ``foxglove.websocket.v1``, through a handshake
shim in front of the SDK's server (heli_bringup.ws_shim: the pinned SDK accepts only sdk.v1 and
has no message size limit; the shim closes a client whose message is over
``max_message_bytes``):

- every /heli topic and /diagnostics as a channel, ``cdr`` encoding with its ``ros2msg``
  schema (heli_bringup.live_view_channels); the ROS messages are forwarded as raw CDR bytes
  (raw subscriptions, never decoded), log time = the graph's clock (sim time with
  ``use_sim_time``), which is also sent as the protocol's server time;
- /live_view/tf (foxglove.FrameTransforms) and /live_view/scene (foxglove.SceneUpdate), JSON:
  the gimbal and the helicopter oriented by /heli/attitude, ghosts of the ground truth and the
  reference (heli_bringup.live_view_scene), at most ``scene_rate`` wall Hz; /live_view/rpy_deg:
  roll/pitch/yaw in degrees of the estimate, the truth and the reference pid_node tracks, per
  attitude sample (plots of all three without quaternion maths in the panel);
- the parameters capability on the nodes' own parameter services (names ``/heli/pid.roll.p``;
  a rejected value comes back unchanged with the node's reason as a status message), updates
  from /parameter_events; only names a node declares are forwarded, at most
  ``max_request_entries`` per request; the services capability for the nodes' std_srvs/Trigger
  services (``~/reset``, ``~/clear_failsafe``).

Cost to the loop: a ROS topic is subscribed only while a client watches its channel (or the
scene), best effort with a short history, and taken in batches (one wake per
``batch_period``), so with no client the bridge adds no reader to the loop's writers. The
parameter/service side is a second rclpy node in its own context on a thread (rclpy's
executor: the lean loop has no service clients); client requests are rate limited (requests
and entries per s) so a flooding client cannot load the nodes' parameter services. Bad clients (malformed JSON,
unknown channels, floods, dropped connections) are handled by the SDK's server and counted
here from its log lines, in /diagnostics.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import threading
import time
from collections.abc import Callable, Coroutine
from typing import Any

import foxglove
from foxglove import Channel, Parameter, ParameterType, Schema
from foxglove.websocket import Capability, MessageSchema, Service, ServiceRequest, ServiceSchema, StatusLevel
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterEvent, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_parameter_events
from rclpy.serialization import serialize_message
from std_srvs.srv import Trigger

from heli_bringup import live_view_channels as C
from heli_bringup import live_view_scene as S
from heli_bringup import ws_shim
from heli_bringup.recorder_node import msg_class
from heli_msgs_py import cdr, executor
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import params as P
from heli_msgs_py import topics as T
from heli_msgs_py.background import BackgroundNode
from heli_msgs_py.qos import PUBLISHER_QOS

TRIGGER_TYPE = "std_srvs/srv/Trigger"

SPECS = [
    P.Param("host", "127.0.0.1", "address the WebSocket server binds (loopback by default)", P.text(253), read_only=True),
    P.Param("port", 8765, "TCP port of the WebSocket server (0 = any free port, logged)", P.in_range(0, 65535), read_only=True),
    # one wake per batch: the WebSocket side costs ~130 us per wake-up with 1 message, ~15 us per
    # message with 9, ~2 us with 90 (this machine); depth / period caps what a fast lockstep loop
    # costs the bridge at 80 messages per topic per wall s (real time, 50 Hz: every sample)
    P.Param("batch_period", 0.05, "wall s: wake at most once per period and take every queued message",
            P.in_range(0.0, 0.2), read_only=True),
    P.Param("queue_depth", 4, "keep-last depth of the bridge's (best-effort) subscriptions: at most this many "
            "messages per topic per batch", P.in_range(1, 1000), read_only=True),
    P.Param("scene_rate", 30.0, "wall Hz at most of /live_view/tf updates", P.in_range(1.0, 100.0)),
    P.Param("discovery_period", 1.0, "wall s between graph scans (new topics, services, nodes)", P.in_range(0.1, 60.0),
            read_only=True),
    P.Param("diagnostics_period", 1.0, "wall s between /diagnostics messages", P.in_range(0.1, 60.0), read_only=True),
    P.Param("unsubscribe_delay", 2.0, "wall s a topic nobody watches stays subscribed (no churn on flapping clients)",
            P.in_range(0.0, 60.0)),
    P.Param("rpc_timeout", 2.0, "wall s to wait for a node's parameter or Trigger service", P.in_range(0.1, 30.0)),
    P.Param("rpc_rate", 20.0, "parameter/service requests per wall s from clients, on average (more are refused)",
            P.in_range(1.0, 1000.0), read_only=True),
    P.Param("rpc_entry_rate", 1000.0, "parameter entries (names or values) per wall s from clients, on average, in bursts of "
            "up to max_request_entries (more are refused)", P.in_range(1.0, 100000.0), read_only=True),
    P.Param("max_message_bytes", 1 << 20, "largest client message, bytes (a larger one: the connection is closed with 1009 "
            "'message too big' before the server reads it; the handshake shim, heli_bringup.ws_shim)",
            P.in_range(4096, 64 << 20), read_only=True),
    P.Param("max_request_entries", 1000, "most parameter names or values in one client request (a larger one is refused whole, "
            "before any node is asked)", P.in_range(1, 100000), read_only=True),
    P.Param("nice", 10, "scheduling niceness of every thread of the bridge (0 = the loop's own; higher = the loop's "
            "processes get the CPU first)", P.in_range(0, 19), read_only=True),
    P.Param("message_backlog", 1024, "messages buffered per client (oldest dropped when full)", P.in_range(16, 100000),
            read_only=True),
]


# ----------------------------------------------------------------------------- ROS values


def ros_value(pv: ParameterValue) -> tuple[int, Any]:
    """rcl_interfaces ParameterValue -> (type code, Python value)."""
    t = int(pv.type)
    field = {C.BOOL: "bool_value", C.INTEGER: "integer_value", C.DOUBLE: "double_value", C.STRING: "string_value",
             C.BYTE_ARRAY: "byte_array_value", C.BOOL_ARRAY: "bool_array_value", C.INTEGER_ARRAY: "integer_array_value",
             C.DOUBLE_ARRAY: "double_array_value", C.STRING_ARRAY: "string_array_value"}.get(t)
    if field is None:
        return t, None
    v = getattr(pv, field)
    if t == C.BYTE_ARRAY:
        return t, b"".join(bytes(x) if isinstance(x, bytes) else bytes([x]) for x in v)
    return t, (list(v) if t in (C.BOOL_ARRAY, C.INTEGER_ARRAY, C.DOUBLE_ARRAY, C.STRING_ARRAY) else v)


def ros_value_msg(t: int, v: Any) -> ParameterValue:
    """(type code, Python value) -> rcl_interfaces ParameterValue."""
    pv = ParameterValue(type=t)
    if t == C.BOOL:
        pv.bool_value = bool(v)
    elif t == C.INTEGER:
        pv.integer_value = int(v)
    elif t == C.DOUBLE:
        pv.double_value = float(v)
    elif t == C.STRING:
        pv.string_value = str(v)
    elif t == C.BYTE_ARRAY:
        pv.byte_array_value = [bytes([b]) for b in v]
    elif t == C.BOOL_ARRAY:
        pv.bool_array_value = [bool(x) for x in v]
    elif t == C.INTEGER_ARRAY:
        pv.integer_array_value = [int(x) for x in v]
    elif t == C.DOUBLE_ARRAY:
        pv.double_array_value = [float(x) for x in v]
    elif t == C.STRING_ARRAY:
        pv.string_array_value = [str(x) for x in v]
    return pv


_HINTS = {"float64": ParameterType.Float64, "float64_array": ParameterType.Float64Array, "byte_array": ParameterType.ByteArray}


def fox_parameter(full: str, t: int, v: Any) -> Parameter:
    """A Foxglove Parameter of a ROS value (None value = not set)."""
    if t == C.NOT_SET or v is None:
        return Parameter(full)
    if t == C.BYTE_ARRAY:
        return Parameter(full, value=bytes(v), type=ParameterType.ByteArray)
    value, hint = C.to_foxglove(t, v)
    return Parameter(full, value=value, type=_HINTS.get(hint) if hint else None)


def lower_priority(nice: int) -> int:
    """Set the niceness of every thread of this process (DDS, rclpy) to ``nice``; threads made
    later (the rpc side, the WebSocket server's) inherit it. On a machine whose cores the loop
    needs, the bridge then runs in the loop's idle time. Returns the niceness in force."""
    for tid in os.listdir("/proc/self/task"):
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, int(tid), max(nice, os.getpriority(os.PRIO_PROCESS, int(tid))))
    return os.getpriority(os.PRIO_PROCESS, 0)


class RpcError(RuntimeError):
    """A node's service could not be called (absent, timed out, refused)."""


# ----------------------------------------------------------------------------- parameter / service side


class RpcBridge(BackgroundNode):
    """Parameter and Trigger service clients on their own node, context and thread.

    Requests from the WebSocket server's threads become tasks of this node's executor
    (every rclpy call happens on its thread); the caller waits for the result with a
    deadline. Node clients are made by the discovery timer, before any request needs them.
    """

    def __init__(self, own_nodes: set[str], values: dict[str, Any], events: diag.EventCounter, lock: threading.Lock) -> None:
        super().__init__(f"{T.LIVE_VIEW_NODE}_rpc", T.NAMESPACE)
        self.own = own_nodes | {f"{T.NAMESPACE}/{T.LIVE_VIEW_NODE}_rpc"}
        self.values = values
        self.events = events
        self.lock = lock
        self.server: Any = None
        self.types: dict[str, int] = {}  # Foxglove parameter name -> ROS type code (last seen)
        self.declared: dict[str, set[str]] = {}  # node -> the parameter names it declares (list_parameters)
        self.param_clients: dict[str, tuple[Any, Any, Any]] = {}  # node -> (list, get, set) clients
        self.trigger_clients: dict[str, Any] = {}  # service name -> client
        self.limit = C.RateLimit(values["rpc_rate"], int(max(values["rpc_rate"], 5)))
        self.entry_limit = C.RateLimit(values["rpc_entry_rate"], int(values["max_request_entries"]))
        self.limit_lock = threading.Lock()
        self.calls = 0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.node.create_subscription(ParameterEvent, "/parameter_events", self._on_parameter_event, qos_profile_parameter_events)
        self.node.create_timer(values["discovery_period"], self._discover, clock=steady)

    def _spin(self) -> None:
        """The executor turns only when there is work: requests arrive as tasks (their guard
        condition wakes it), replies and parameter events as messages; the timeout only bounds
        how long :meth:`close` waits (BackgroundNode's 50 ms turns cost ~1.5 % of a core idle)."""
        while not self._stop and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.5)
            except Exception:
                if self._stop or not self.context.ok():
                    return
                raise

    def close(self) -> None:
        """Stop and shut down (SIGINT may have shut this context down already: rclpy's handler
        shuts every context down, so the final rclpy.shutdown may find it done)."""
        from rclpy._rclpy_pybind11 import RCLError

        with contextlib.suppress(RCLError):
            super().close()

    # ---------------------------------------------------------- discovery (rpc thread)
    def _discover(self) -> None:
        found_nodes: set[str] = set()
        triggers: set[str] = set()
        for name, types in self.node.get_service_names_and_types():
            node, _, leaf = name.rpartition("/")
            if not node.startswith(T.NAMESPACE + "/") or node in self.own:
                continue
            if leaf == "set_parameters" and "rcl_interfaces/srv/SetParameters" in types:
                found_nodes.add(node)
            if TRIGGER_TYPE in types:
                triggers.add(name)
        for node in found_nodes - set(self.param_clients):
            self.param_clients[node] = (self.node.create_client(ListParameters, f"{node}/list_parameters"),
                                        self.node.create_client(GetParameters, f"{node}/get_parameters"),
                                        self.node.create_client(SetParameters, f"{node}/set_parameters"))
        for node in set(self.param_clients) - found_nodes:
            self.declared.pop(node, None)
            for c in self.param_clients.pop(node):
                self.node.destroy_client(c)
        new = sorted(triggers - set(self.trigger_clients))
        gone = sorted(set(self.trigger_clients) - triggers)
        for name in new:
            self.trigger_clients[name] = self.node.create_client(Trigger, name)
        for name in gone:
            self.node.destroy_client(self.trigger_clients.pop(name))
        if self.server is not None:
            if gone:
                self.server.remove_services(gone)
            if new:
                self.server.add_services([trigger_service(n, self.call_trigger) for n in new])

    def nodes(self) -> list[str]:
        """Nodes whose parameters are bridged (found by the last scan)."""
        return sorted(self.param_clients)

    # ---------------------------------------------------------- calls (server threads)
    def _run(self, coro: Coroutine[Any, Any, Any], what: str, entries: int = 1) -> Any:
        """Run ``coro`` as a task of the rpc thread's executor; its result, or RpcError. Taken
        only if both buckets allow it: ``rpc_rate`` requests and ``rpc_entry_rate`` entries per s
        (a request of n names or values counts n entries: one 200 000-entry message is not 1)."""
        with self.limit_lock:  # server threads call concurrently
            now = time.monotonic()
            allowed = self.limit.has(now) and self.entry_limit.has(now, entries)
            if allowed:
                self.limit.allow(now)
                self.entry_limit.allow(now, entries)
            self.calls += allowed
        if not allowed:
            coro.close()
            with self.lock:
                self.events.count("rpc_rate_limited", f"{what} ({entries} entries)")
            raise RpcError(f"{what} ({entries} entries): too many requests (more than {self.values['rpc_rate']:g} requests or "
                           f"{self.values['rpc_entry_rate']:g} entries per s): refused")
        done = threading.Event()
        task = self.executor.create_task(coro)
        task.add_done_callback(lambda _t: done.set())
        if not done.wait(self.values["rpc_timeout"]):
            task.cancel()
            with self.lock:
                self.events.count("rpc_timeout", what)
            raise RpcError(f"{what}: no answer in {self.values['rpc_timeout']:g} s")
        exc = task.exception()
        if exc is not None:
            raise RpcError(str(exc)) if not isinstance(exc, RpcError) else exc
        return task.result()

    async def _await(self, client: Any, request: Any, what: str) -> Any:
        if not client.service_is_ready():
            raise RpcError(f"{what}: service not available")
        return await client.call_async(request)

    async def _declared(self, node: str, lst: Any, names: set[str]) -> set[str]:
        """The parameter names ``node`` declares (its list_parameters, kept; asked again when
        one of ``names`` is not among them: a node restarted with other parameters)."""
        known = self.declared.get(node)
        if known is None or not names <= known:
            res = await self._await(lst, ListParameters.Request(depth=0), f"{node} list_parameters")
            known = self.declared[node] = set(res.result.names)
        return known

    def get(self, full_names: list[str]) -> list[Parameter]:
        """Current values of ``full_names`` ([] = every parameter of every bridged node)."""
        if full_names:
            by_node, _bad = C.names_by_node(full_names)
        else:
            by_node = {n: [] for n in self.nodes()}
        got = self._run(self._get_task(by_node), "get parameters", len(full_names) or len(by_node))
        return [fox_parameter(full, t, v) for full, (t, v) in got.items()]

    async def _get_task(self, by_node: dict[str, list[str]]) -> dict[str, tuple[int, Any]]:
        out: dict[str, tuple[int, Any]] = {}
        for node, names in by_node.items():
            clients = self.param_clients.get(node)
            if clients is None:
                continue  # not a bridged node (gone, or not found yet)
            lst, get, _ = clients
            try:
                if not names:
                    res = await self._await(lst, ListParameters.Request(depth=0), f"{node} list_parameters")
                    names = list(res.result.names)
                    self.declared[node] = set(names)
                else:  # names it does not declare are left out (one would empty rclpy's whole answer)
                    declared = await self._declared(node, lst, set(names))
                    names = [n for n in dict.fromkeys(names) if n in declared]
                    if not names:
                        continue
                res = await self._await(get, GetParameters.Request(names=names), f"{node} get_parameters")
            except RpcError as e:
                self._status(f"{node}: {e}", StatusLevel.Warning)
                continue
            for name, pv in zip(names, res.values, strict=False):
                full = C.param_name(node, name)
                t, v = ros_value(pv)
                if t != C.NOT_SET:
                    self.types[full] = t
                out[full] = (t, v)
        return out

    def set(self, params: list[Parameter]) -> list[Parameter]:
        """Set through the nodes' set_parameters; returns the values the nodes then hold."""
        return self._run(self._set_task(params), "set parameters", len(params))

    async def _set_task(self, params: list[Parameter]) -> list[Parameter]:
        """Forward only what a node declares (its own start-up set is refused by the node with
        the run-time policy's reason, heli_msgs_py.params); every refusal goes to the clients."""
        refused: list[tuple[str, str]] = []
        by_node: dict[str, list[tuple[str, str, Any]]] = {}
        names = []
        for p in params:
            try:
                node, name = C.split_param_name(p.name)
            except ValueError as e:
                refused.append((p.name, str(e)))
                continue
            names.append(p.name)
            by_node.setdefault(node, []).append((p.name, name, p.get_value()))
        for node, items in by_node.items():
            clients = self.param_clients.get(node)
            if clients is None:
                refused += [(full, f"no node {node} with parameter services") for full, _, _ in items]
                continue
            lst, get, setc = clients
            try:
                declared = await self._declared(node, lst, {n for _, n, _ in items})
                unknown = sorted({n for full, n, _ in items if n in declared and full not in self.types})
                if unknown:
                    res = await self._await(get, GetParameters.Request(names=unknown), f"{node} get_parameters")
                    for n, pv in zip(unknown, res.values, strict=False):
                        self.types[C.param_name(node, n)] = int(pv.type)
                msgs, sent = [], []
                for full, n, v in items:
                    if n not in declared:
                        refused.append((full, f"{node} declares no parameter {n!r} (live_view forwards only declared ones)"))
                        continue
                    t = self.types.get(full, C.NOT_SET)
                    if t == C.NOT_SET:
                        refused.append((full, "has no value"))
                        continue
                    try:
                        rt, rv = C.to_ros(t, v)
                    except ValueError as e:
                        refused.append((full, str(e)))
                        continue
                    msgs.append(ParameterMsg(name=n, value=ros_value_msg(rt, rv)))
                    sent.append(full)
                if msgs:
                    res = await self._await(setc, SetParameters.Request(parameters=msgs), f"{node} set_parameters")
                    refused += [(full, r.reason or "rejected by the node") for full, r in zip(sent, res.results, strict=False)
                                if not r.successful]
            except RpcError as e:
                refused += [(full, str(e)) for full, _, _ in items]
        self.reject_all(refused)
        current = await self._get_task(C.names_by_node(names)[0])
        return [fox_parameter(full, t, v) for full, (t, v) in current.items()]

    def reject_all(self, refused: list[tuple[str, str]], shown: int = 5) -> None:
        """Tell the clients what was refused (full name, reason): a status each for the first
        ``shown``, one more for the rest (a 1000-entry request is not 1000 broadcasts)."""
        for full, reason in refused[:shown]:
            self._reject(full, reason)
        if len(refused) > shown:
            with self.lock:
                self.events.count("parameter_rejected", f"{len(refused) - shown} more", len(refused) - shown)
            self._status(f"{len(refused) - shown} more parameter entries rejected (first: {refused[shown][0]}: {refused[shown][1]})",
                         StatusLevel.Warning)

    def refuse(self, reason: str, event: str) -> None:
        """A client request refused whole (before any node is asked): counted, told to the clients."""
        with self.lock:
            self.events.count(event, reason)
        self._status(reason, StatusLevel.Warning)

    def _reject(self, full: str, reason: str) -> None:
        with self.lock:
            self.events.count("parameter_rejected", f"{full}: {reason}")
        self._status(f"{full}: rejected: {reason}", StatusLevel.Warning)

    def _status(self, message: str, level: StatusLevel) -> None:
        if self.server is not None:
            self.server.publish_status(message, level)

    def call_trigger(self, request: ServiceRequest) -> bytes:
        """Services capability handler: call the node's Trigger service, CDR response back."""
        name = request.service_name
        client = self.trigger_clients.get(name)
        if client is None:
            raise RpcError(f"{name}: service gone")
        res = self._run(self._await(client, Trigger.Request(), name), name)
        return serialize_message(res)

    # ---------------------------------------------------------- updates (rpc thread)
    def _on_parameter_event(self, ev: ParameterEvent) -> None:
        if ev.node in self.own or not ev.node.startswith(T.NAMESPACE + "/") or self.server is None:
            return
        out = []
        for p in [*ev.new_parameters, *ev.changed_parameters]:
            full = C.param_name(ev.node, p.name)
            t, v = ros_value(p.value)
            self.types[full] = t
            out.append(fox_parameter(full, t, v))
        if out:
            self.server.publish_parameter_values(out)


def trigger_service(name: str, handler: Callable[[ServiceRequest], bytes]) -> Service:
    """A Foxglove service for a std_srvs/Trigger service (cdr, schemas from the rosidl types)."""
    req = C.flat_msgdef(Trigger.Request.get_fields_and_field_types())
    res = C.flat_msgdef(Trigger.Response.get_fields_and_field_types())
    schema = ServiceSchema(
        TRIGGER_TYPE,
        request=MessageSchema(encoding=C.MESSAGE_ENCODING, schema=Schema(name=f"{TRIGGER_TYPE}_Request", encoding=C.SCHEMA_ENCODING,
                                                                          data=req.encode())),
        response=MessageSchema(encoding=C.MESSAGE_ENCODING, schema=Schema(name=f"{TRIGGER_TYPE}_Response",
                                                                           encoding=C.SCHEMA_ENCODING, data=res.encode())),
    )
    return Service(name, schema=schema, handler=handler)


# ----------------------------------------------------------------------------- bad clients


class SdkLog(logging.Handler):
    """Counts the SDK server's warnings/errors about clients and its client connections;
    passes at most ``echo`` lines per event to stderr (a flood does not flood the log)."""

    def __init__(self, events: diag.EventCounter, lock: threading.Lock, echo: int = 5) -> None:
        super().__init__(logging.INFO)
        self.events = events
        self.events_lock = lock  # (logging.Handler has its own ``lock``)
        self.echo = echo
        self.clients = 0

    def emit(self, record: logging.LogRecord) -> None:
        msg = record.getMessage()
        d = C.connection_delta(msg)
        ev = C.classify_sdk_log(record.levelname, msg)
        with self.events_lock:
            self.clients = max(self.clients + d, 0)
            if ev is not None:
                self.events.count(ev, msg[:200])
                n = self.events[ev]
        if d or (ev is not None and n <= self.echo):
            print(f"[live_view] foxglove: {record.levelname} {msg}", flush=True)


# ----------------------------------------------------------------------------- the node


class Listener(foxglove.websocket.ServerListener):
    """WebSocket server callbacks (server threads): subscriptions -> the node, parameters -> rpc."""

    def __init__(self, owner: LiveViewNode) -> None:
        self.owner = owner

    def on_subscribe(self, client, channel) -> None:
        self.owner.client_interest(channel.topic, +1)

    def on_unsubscribe(self, client, channel) -> None:
        self.owner.client_interest(channel.topic, -1)

    def on_get_parameters(self, client, param_names, request_id=None):
        names = list(param_names)
        why = C.too_many_entries("getParameters", len(names), self.owner.values["max_request_entries"])
        if why:
            self.owner.rpc.refuse(why, "rpc_too_many_entries")
            return []
        try:
            return self.owner.rpc.get(names)
        except RpcError:
            return []  # counted in /diagnostics (a status would go to every client, not only this one)

    def on_set_parameters(self, client, parameters, request_id=None):
        params = list(parameters)
        why = C.too_many_entries("setParameters", len(params), self.owner.values["max_request_entries"])
        if why:  # before any node is asked (a205a20 forwarded 200 000 entries as one call: the loop stalled)
            self.owner.rpc.refuse(why, "rpc_too_many_entries")
            return []
        try:
            return self.owner.rpc.set(params)
        except RpcError as e:
            self.owner.rpc.reject_all([(p.name, str(e)) for p in params])
            return []

    def on_parameters_subscribe(self, param_names) -> None:
        return None

    def on_parameters_unsubscribe(self, param_names) -> None:
        return None


class LiveViewNode(Node):
    """Raw subscriptions -> Foxglove channels; the scene; the WebSocket server."""

    def __init__(self) -> None:
        super().__init__(T.LIVE_VIEW_NODE, namespace=T.NAMESPACE)
        self.events = diag.EventCounter()
        self.lock = threading.Lock()
        self.values = P.declare(self, SPECS)
        self.spin_batch_s = float(self.values["batch_period"])
        self.nice = lower_priority(int(self.values["nice"]))
        self.geometry = self._geometry()
        self.ctx = foxglove.Context()
        self.channels: dict[str, tuple[C.ChannelSpec, Channel]] = {}
        for s in C.contract_channels():
            self._add_channel(s)
        self.tf_channel = Channel(C.TF_TOPIC, schema=S.json_schema(S.FRAME_TRANSFORMS_SCHEMA), context=self.ctx)
        self.scene_channel = Channel(C.SCENE_TOPIC, schema=S.json_schema(S.SCENE_UPDATE_SCHEMA), context=self.ctx)
        self.rpy_channel = Channel(C.RPY_TOPIC, schema=S.json_schema(S.RPY_SCHEMA), context=self.ctx)
        self.interest = C.Interest()
        self.subs: dict[str, Any] = {}
        self.idle_since: dict[str, float] = {}
        self.forwarded = 0
        self._bad_seen = 0
        self._unknown_seen: set[str] = set()
        self.scene_updates = 0
        self.attitude: tuple[int, Any] | None = None
        self.truth: Any = None
        self.truths: dict[int, Any] = {}
        self.reference: Any = None
        self._next_tf = 0.0
        self._next_scene = 0.0
        self._ghosts = (False, False)
        self._last_time_ns = -1
        self.sdk_log = SdkLog(self.events, self.lock)
        log = logging.getLogger("foxglove")
        log.addHandler(self.sdk_log)
        log.setLevel(logging.INFO)
        log.propagate = False
        foxglove.set_log_level("INFO")
        self._wake = self.create_guard_condition(self._apply_interest)  # before the server: a client may subscribe at once
        self.rpc = RpcBridge({self.get_fully_qualified_name()}, self.values, self.events, self.lock)
        # the SDK's server on a loopback port of its own; clients reach it through the shim on host:port,
        # which serves both subprotocol names and refuses messages over max_message_bytes (ws_shim)
        try:
            self.server = foxglove.start_server(
                name="heli rig live_view", host="127.0.0.1", port=0,
                capabilities=[Capability.Parameters, Capability.Services, Capability.Time],
                server_listener=Listener(self), supported_encodings=[C.MESSAGE_ENCODING], context=self.ctx,
                message_backlog_size=self.values["message_backlog"])
        except Exception as e:
            self.rpc.close()
            raise OSError(f"cannot start the Foxglove server: {e}") from None
        try:
            self.shim = ws_shim.Shim(self.values["host"], self.values["port"], self.server.port, self.values["max_message_bytes"],
                                     self._shim_event)
        except OSError as e:
            self.server.stop()
            self.rpc.close()
            raise OSError(f"cannot serve on {self.values['host']}:{self.values['port']}: {e}") from None
        self.rpc.server = self.server
        self.url = f"ws://{self.values['host']}:{self.shim.port}"
        self.get_logger().info(f"serving {self.url} (Foxglove: Open connection -> Foxglove WebSocket -> {self.url})")
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.diag_pub = self.create_publisher(diag.DiagnosticArray, T.DIAGNOSTICS, PUBLISHER_QOS)
        self.create_timer(self.values["discovery_period"], self._discover, clock=steady)
        self.create_timer(self.values["diagnostics_period"], self._publish_diagnostics, clock=steady)
        self.create_timer(0.1, self._broadcast_time, clock=steady)

    def _shim_event(self, name: str, reason: str) -> None:
        """The shim's events (its thread), counted (the refused client has the reason in its close frame)."""
        with self.lock:
            self.events.count(name, reason)

    def _geometry(self) -> S.RigGeometry:
        """Display sizes from the plant's model file (rotor radius, hubs); defaults if absent."""
        try:
            from heli_model_sim.model_params import load_model_params

            p = load_model_params()
            return S.RigGeometry.from_frd(p.rotor_radius, p.main_hub, p.tail_hub)
        except Exception as e:  # the hardware machine may lack the sim package: the scene still shows
            self.events.count("geometry_default", f"model file not loaded: {e}")
            return S.RigGeometry()

    # ---------------------------------------------------------- channels
    def _add_channel(self, s: C.ChannelSpec) -> None:
        ch = Channel(s.topic, schema=Schema(name=s.msgtype, encoding=C.SCHEMA_ENCODING, data=s.schema.encode()),
                     message_encoding=C.MESSAGE_ENCODING, context=self.ctx, metadata={"ros_type": s.msgtype})
        self.channels[s.topic] = (s, ch)

    def _discover(self) -> None:
        """New /heli topics become channels; idle subscriptions are dropped after the delay."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.channels or not types or not C.bridged(topic):
                continue
            s = C.spec(topic, types[0])
            if s is None:
                if topic not in self._unknown_seen:
                    self._unknown_seen.add(topic)
                    self.events.count("unknown_type", f"{topic}: {types[0]} not in the Jazzy typestore")
                continue
            self._add_channel(s)
        self._apply_interest()

    # ---------------------------------------------------------- subscriptions
    def client_interest(self, topic: str, n: int) -> None:
        """A client (un)subscribed a channel (server thread): applied on the node's thread."""
        with self.lock:
            self.interest.add(topic, n)
        self._wake.trigger()

    def _apply_interest(self) -> None:
        with self.lock:
            wanted = self.interest.wanted()
        now = time.monotonic()
        for topic in wanted:
            self.idle_since.pop(topic, None)
            if topic not in self.subs and topic in self.channels:
                self._subscribe(topic)
        for topic in list(self.subs):
            if topic in wanted:
                continue
            t0 = self.idle_since.setdefault(topic, now)
            if now - t0 >= self.values["unsubscribe_delay"]:
                self.destroy_subscription(self.subs.pop(topic))
                self.idle_since.pop(topic, None)

    def _subscribe(self, topic: str) -> None:
        s, ch = self.channels[topic]
        try:
            cls = msg_class(s.msgtype)
        except (ImportError, AttributeError, ValueError) as e:
            self.events.count("unknown_type", f"{topic}: {e}")
            return
        scene = topic in C.SCENE_INPUTS
        log = ch.base.log  # the Channel wrapper's type checks are not needed for bytes
        clock = self.get_clock()

        def cb(data: bytes) -> None:
            t = clock.now().nanoseconds or C.header_stamp_ns(data)  # sim clock not started yet: the stamp
            log(data, t)
            self.forwarded += 1
            if scene:
                self._scene_input(topic, data, t)

        qos = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST,
                         depth=int(self.values["queue_depth"]), durability=DurabilityPolicy.VOLATILE)
        self.subs[topic] = self.create_subscription(cls, topic, cb, qos, raw=True)

    # ---------------------------------------------------------- scene
    def _scene_input(self, topic: str, data: bytes, t_ns: int) -> None:
        attitude, truth, ref_topic, pid_state = C.SCENE_INPUTS
        try:
            if topic == attitude:
                self.attitude = cdr.quaternion_stamped_to_numpy(data)
            elif topic == truth:
                ns, q = cdr.quaternion_stamped_to_numpy(data)
                self.truths[ns] = q  # by stamp: the attitude of stamp k is shown beside the truth of k
                if len(self.truths) > 64:
                    del self.truths[next(iter(self.truths))]
                self.truth = q
            elif topic == ref_topic:
                self.reference = cdr.vector3_stamped_to_numpy(data)[1]
            elif topic == pid_state:
                _, names, values = cdr.joint_state_to_lists(data)
                self.reference = S.reference_from_pid_state(names, values) or self.reference
        except cdr.CdrError as e:
            self.events.count("bad_scene_input", f"{topic}: {e}")
            return
        if topic != attitude or self.attitude is None:
            return
        stamp_ns, q = self.attitude
        if self.rpy_channel.has_sinks():
            self.rpy_channel.log(json.dumps(S.rpy_degrees(stamp_ns, q, self.truths.get(stamp_ns, self.truth), self.reference)).encode(),
                                 log_time=t_ns)
        now = time.monotonic()
        if now < self._next_tf:
            return
        self._next_tf = now + 1.0 / self.values["scene_rate"]
        try:
            tf = S.frame_transforms(stamp_ns, q, self.truths.get(stamp_ns, self.truth), self.reference)
        except (ValueError, FloatingPointError) as e:
            self.events.count("bad_scene_input", f"attitude {q}: {e}")
            return
        ghosts = (self.truth is not None, self.reference is not None)
        if now >= self._next_scene or ghosts != self._ghosts:  # frame-locked entities: resent each second (late joiners)
            self._next_scene = now + 1.0
            self._ghosts = ghosts
            self.scene_channel.log(json.dumps(S.scene_update(self.geometry, stamp_ns, self.truth is not None,
                                                             self.reference is not None)).encode(), log_time=t_ns)
        self.tf_channel.log(json.dumps(tf).encode(), log_time=t_ns)
        self.scene_updates += 1

    # ---------------------------------------------------------- time, diagnostics
    def _broadcast_time(self) -> None:
        t = self.get_clock().now().nanoseconds
        if t != self._last_time_ns:
            self._last_time_ns = t
            self.server.broadcast_time(t)

    def _publish_diagnostics(self) -> None:
        with self.lock:
            events = dict(self.events)
            reasons = dict(self.events.last_reason)
            watched = sorted(self.interest.wanted())
            clients = self.sdk_log.clients
        bad = {k: v for k, v in events.items() if k.startswith("client_") or k.startswith("rpc_")}
        recent = sum(bad.values()) - self._bad_seen
        self._bad_seen = sum(bad.values())
        level = diag.WARN if recent > 0 else diag.OK
        message = f"serving {self.url}, {clients} client(s)" + (f", {recent} bad client request(s) in the last period" if recent else "")
        values: dict[str, object] = {"url": self.url, "clients": clients, "nice": self.nice, "channels": len(self.channels) + 2,
                                     "subscribed_topics": len(self.subs), "watched": " ".join(watched),
                                     "messages_forwarded": self.forwarded, "scene_updates": self.scene_updates,
                                     "rpc_calls": self.rpc.calls, "parameter_nodes": " ".join(self.rpc.nodes()),
                                     "services": " ".join(sorted(self.rpc.trigger_clients))}
        values.update({f"event {k}": v for k, v in sorted(events.items())})
        values.update({f"reason {k}": v for k, v in sorted(reasons.items())})
        st = diag.status("heli rig live_view", T.LIVE_VIEW_NODE, level, message, values)
        self.diag_pub.publish(diag.array(self.get_clock().now().nanoseconds, [st]))

    def close(self) -> None:
        """Stop the server and the rpc side."""
        try:
            self.shim.stop()
            self.server.stop()
        finally:
            self.rpc.close()
        print("[live_view] stopped", flush=True)


def main(args: list[str] | None = None) -> None:
    """Entry point: serve until SIGINT/SIGTERM."""
    executor.run_or_exit(LiveViewNode, "live_view", args, finalize=LiveViewNode.close)


if __name__ == "__main__":
    main()
