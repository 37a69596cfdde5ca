"""recorder: rosbag2 MCAP recorder (rosbags writer), raw CDR in, no (de)serialisation.

Parameters (``--ros-args -p name:=value``):
- ``output`` (string, read-only): bag folder to create; default ``bags/rig_<date>_<time>``.
- ``topics`` (string[]): topics to record (relative names resolve under /heli);
  empty (default) = every /heli topic + /clock + /diagnostics found in the graph.
- ``discovery_period`` (s, wall): how often the graph is scanned for new topics/publishers.
- ``flush_period`` (s, wall): how often the pending MCAP chunk is closed and flushed, so a
  SIGKILL loses at most this much.
- ``queue_depth``: subscription history depth (keep-last) that buffers bursts.
- ``batch_period`` (s, wall, read-only): the recorder wakes at most once per period and
  then takes every queued message (heli_msgs_py.executor batching): one wake-up per batch
  instead of one per message keeps its CPU off the control loop's cores. Each batch is
  written in reception order. 0 = wake per message.

Contract topics are subscribed at start-up (types known from DESIGN.md), so the first
samples are not lost to discovery; other topics when the graph scan finds them. The
subscription QoS is adapted to the publishers (reliable when all offer reliable), as
``ros2 bag record`` does; the publishers' offered QoS profiles are stored per topic.
Every message's MCAP log time is its DDS reception time and its publish time the DDS
source (send) timestamp — wall clock ns, like rosbag2's recv/send timestamps — so the
review can measure sensor-to-command latency between the publishing processes even in a
lockstep (sim time) run.
SIGINT/SIGTERM finalise the bag (MCAP summary + metadata.yaml).
"""

from __future__ import annotations

import datetime as _dt
import importlib
import sys
import time
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from heli_bringup import bagio
from heli_bringup.graph import CONTRACT_TYPES, default_selection, resolve
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import executor
from heli_msgs_py import params as P
from heli_msgs_py import topics as T
from heli_msgs_py.qos import PUBLISHER_QOS
from heli_msgs_py.timeutil import stamp_to_ns

SPECS = [
    P.Param("output", "", "bag folder to create (must not exist); empty = bags/rig_<date>_<time>", read_only=True),
    P.Param("topics", [""], "topics to record; [''] or [] = every /heli topic + /clock + /diagnostics"),
    P.Param("discovery_period", 0.5, "graph scan period, wall s", P.positive),
    P.Param("flush_period", 1.0, "MCAP chunk flush period, wall s", P.positive),
    P.Param("queue_depth", 1000, "subscription keep-last depth", lambda v: None if int(v) >= 1 else "must be >= 1"),
    P.Param("diagnostics_period", 1.0, "recorder /diagnostics period, wall s", P.positive),
    P.Param("batch_period", 0.01, "wake at most once per this many wall s and take all queued messages; 0 = per message",
            lambda v: None if 0.0 <= float(v) <= 0.1 else "must be in [0, 0.1] s", read_only=True),
]


def msg_class(msgtype: str) -> type:
    """'sensor_msgs/msg/Imu' -> the rclpy message class."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _ns(d: Any) -> int:
    """rclpy Duration -> ns (infinite stays at 2**63-1)."""
    return int(getattr(d, "nanoseconds", 0))


def qos_spec(q: QoSProfile) -> bagio.QosSpec:
    """rclpy QoSProfile (as discovered for a publisher) -> bagio.QosSpec."""
    return bagio.QosSpec(
        history=int(q.history),
        depth=int(q.depth),
        reliability=int(q.reliability),
        durability=int(q.durability),
        deadline_ns=_ns(q.deadline),
        lifespan_ns=_ns(q.lifespan),
        liveliness=int(q.liveliness),
        liveliness_lease_ns=_ns(q.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions),
    )


def default_output() -> Path:
    """bags/rig_<YYYYmmdd_HHMMSS> in the working directory."""
    return Path("bags") / _dt.datetime.now().strftime("rig_%Y%m%d_%H%M%S")


class RecorderNode(Node):
    """Subscribes raw to the selected topics and writes them to a rosbag2 MCAP bag."""

    def __init__(self) -> None:
        super().__init__(T.RECORDER_NODE, namespace=T.NAMESPACE)
        self.events = diag.EventCounter()
        self.values = P.declare(self, SPECS, on_change=self._on_params)
        out = Path(self.values["output"]) if self.values["output"] else default_output()
        out.parent.mkdir(parents=True, exist_ok=True)
        self.bag = bagio.BagWriter(out)
        self.get_logger().info(f"recording to {out}")
        self._subs: dict[str, tuple[str, Any, ReliabilityPolicy]] = {}  # topic -> (type, sub, reliability)
        self._skipped: set[str] = set()
        # (receive ns, send ns, topic, type, data) taken since the last batch (executor batching)
        self._pending: list[tuple[int, int, str, str, bytes]] = []
        self.spin_batch_s = float(self.values["batch_period"])
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_pub = self.create_publisher(diag.DiagnosticArray, T.DIAGNOSTICS, PUBLISHER_QOS)
        self._scan_timer = self.create_timer(self.values["discovery_period"], self._scan, clock=steady)
        self._flush_timer = self.create_timer(self.values["flush_period"], self._flush, clock=steady)
        self._diag_timer = self.create_timer(self.values["diagnostics_period"], self._publish_diagnostics, clock=steady)
        for topic, msgtype in CONTRACT_TYPES.items():
            if self._selected(topic):
                self._subscribe(topic, msgtype, ReliabilityPolicy.RELIABLE)
        self._scan()

    # ------------------------------------------------------------------ selection
    def _selection(self) -> set[str] | None:
        names = [n for n in self.values["topics"] if n and n.strip()]
        return {resolve(n) for n in names} if names else None

    def _selected(self, topic: str) -> bool:
        sel = self._selection()
        return default_selection(topic) if sel is None else topic in sel

    def _on_params(self, changed: dict[str, Any]) -> None:
        if "topics" in changed:
            self.values["topics"] = changed["topics"]
            self._scan()

    # ------------------------------------------------------------------ subscriptions
    def _qos(self, reliability: ReliabilityPolicy) -> QoSProfile:
        return QoSProfile(
            reliability=reliability,
            history=HistoryPolicy.KEEP_LAST,
            depth=int(self.values["queue_depth"]),
            durability=DurabilityPolicy.VOLATILE,
        )

    def _subscribe(self, topic: str, msgtype: str, reliability: ReliabilityPolicy) -> None:
        if not bagio.known_type(msgtype):
            if topic not in self._skipped:
                self._skipped.add(topic)
                self.events.count("unknown_type", f"{topic}: {msgtype} not in the Jazzy typestore")
                self.get_logger().warning(f"not recording {topic}: no definition for {msgtype}")
            return
        try:
            cls = msg_class(msgtype)
        except (ImportError, AttributeError, ValueError) as e:
            self.events.count("unknown_type", f"{topic}: {e}")
            return
        old = self._subs.pop(topic, None)
        if old is not None:
            self.destroy_subscription(old[1])

        def cb(data: bytes, info: dict, topic: str = topic, msgtype: str = msgtype) -> None:
            self._on_message(topic, msgtype, data, info)

        sub = self.create_subscription(cls, topic, cb, self._qos(reliability), raw=True)
        self._subs[topic] = (msgtype, sub, reliability)

    def _scan(self) -> None:
        """Subscribe to newly found topics; adapt reliability to the publishers."""
        for topic, types in self.get_topic_names_and_types():
            if not self._selected(topic) or not types:
                continue
            msgtype = types[0]
            infos = self.get_publishers_info_by_topic(topic)
            others = [i for i in infos if not (i.node_name == self.get_name() and i.node_namespace == self.get_namespace())]
            if not others and topic not in self._subs:
                continue  # only subscribers so far
            want = (
                ReliabilityPolicy.RELIABLE
                if all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in others)
                else ReliabilityPolicy.BEST_EFFORT
            )
            cur = self._subs.get(topic)
            if cur is None or cur[0] != msgtype or (others and cur[2] != want):
                if cur is not None:
                    self.get_logger().info(f"re-subscribing {topic} as {msgtype} ({want.name})")
                self._subscribe(topic, msgtype, want)

    # ------------------------------------------------------------------ writing
    def _on_message(self, topic: str, msgtype: str, data: bytes, info: dict | None = None) -> None:
        # log time = DDS reception time, publish time = DDS source (send) time, both wall
        # clock ns, as rosbag2's recv_timestamp / send_timestamp
        t = int(info.get("received_timestamp", 0)) if info else 0
        t = t or time.time_ns()
        pub = int(info.get("source_timestamp", 0)) if info else 0
        if self.spin_batch_s > 0.0:
            self._pending.append((t, pub, topic, msgtype, data))
        else:
            self._write(t, pub, topic, msgtype, data)

    def on_spin_batch(self) -> None:
        """Write what this wake took, in reception order (called by the executor)."""
        if self._pending:
            batch, self._pending = self._pending, []
            batch.sort(key=lambda r: r[0])
            for rec in batch:
                self._write(*rec)

    def _write(self, t: int, pub: int, topic: str, msgtype: str, data: bytes) -> None:
        if not self.bag.has_topic(topic):
            infos = self.get_publishers_info_by_topic(topic)
            offered = [qos_spec(i.qos_profile) for i in infos if i.topic_type == msgtype]
            if not offered:
                offered = [qos_spec(PUBLISHER_QOS)]
                self.events.count("qos_fallback", f"{topic}: no publisher info yet, stored the contract QoS")
            self.bag.add_topic(topic, msgtype, offered)
        try:
            self.bag.write(topic, t, data, pub or None)
        except Exception as e:
            self.events.count("write_error", f"{topic}: {e}")

    def _flush(self) -> None:
        try:
            self.bag.flush()
        except Exception as e:
            self.events.count("flush_error", str(e))

    def _publish_diagnostics(self) -> None:
        total = sum(self.bag.counts.values())
        level = diag.WARN if self.events else diag.OK
        values: dict[str, object] = {"bag": str(self.bag.path), "messages": total, "topics": len(self.bag.counts)}
        values.update({f"count {k}": v for k, v in sorted(self.bag.counts.items())})
        values.update({f"event {k}": v for k, v in self.events.items()})
        values.update({f"reason {k}": v for k, v in self.events.last_reason.items()})
        st = diag.status("heli rig recorder", "recorder", level, "recording", values)
        self._diag_pub.publish(diag.array(stamp_to_ns(self.get_clock().now().to_msg()), [st]))

    def close(self) -> None:
        """Finalise the bag (summary, footer, metadata.yaml)."""
        self.on_spin_batch()
        self.bag.close()
        # the context may be shut down already (SIGINT): no rosout, plain stderr
        print(f"[recorder] bag closed: {self.bag.path} ({sum(self.bag.counts.values())} messages)", file=sys.stderr, flush=True)


def _close_bag(node: RecorderNode) -> None:
    node.close()


def main(args: list[str] | None = None) -> None:
    """Entry point: spin until SIGINT/SIGTERM, then close the bag."""
    rc = executor.run(RecorderNode, "recorder", args, finalize=_close_bag)
    if rc:
        raise SystemExit(rc)


if __name__ == "__main__":
    main()
