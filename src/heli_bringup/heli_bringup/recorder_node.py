"""recorder: rosbag2 MCAP recorder (rosbags writer), raw CDR in, no (de)serialisation.

Parameters (``--ros-args -p name:=value``; ranges published in the descriptors):
- ``output`` (string, read-only): bag folder to create; default ``bags/rig_<date>_<time>``.
- ``topics`` (string[], live, <= 256 valid topic names): topics to record (relative names
  resolve under /heli); empty (default) = every /heli topic + /clock + /diagnostics.
- ``discovery_period`` (s, wall, live): how often the graph is scanned for topics/publishers.
- ``flush_period`` (s, wall, live): how often the pending MCAP chunk is closed, flushed and
  fsynced and the health record rewritten, so a SIGKILL loses at most this much.
- ``diagnostics_period`` (s, wall, live): /diagnostics period.
- ``queue_depth`` (read-only): subscription history depth (keep-last) that buffers bursts,
  e.g. the samples the writers resend after a stall. Read-only: a new depth needs new
  subscriptions, which would lose or duplicate samples in the middle of a run.
- ``batch_period`` (s, wall, read-only): the recorder wakes at most once per period and
  then takes every queued message (heli_msgs_py.executor batching).
- ``reliability`` (read-only): ``auto`` = as the publishers offer (reliable: what a stalled
  recorder missed is resent from the writers' history); ``best_effort`` = the rig-link profile of a
  station across Wi-Fi (heli_msgs_py.qos.RIG_LINK): a link cut is a gap of lost samples, not a
  resend burst.
- ``gap_warn_s`` (s, wall, live): a reception gap longer than this on a single-source topic is
  named with its length (WARN if nothing was lost, else in the ERROR of the lost samples).
- ``planned_duration`` (s, live): the scenario length the run is planned for (sim s in
  simulation, wall s on hardware; launch_rig sets ``--duration``), stored in the bag's
  health record so the review fails a run cut short; 0 = unknown.

Types are pinned: a contract topic (heli_bringup.graph.CONTRACT_TYPES) is recorded as its
contract type from start-up, any other topic as the type its publishers had when first
found; publishers of another type on the same topic are ignored, counted and reported
(WARN), never subscribed to (issue 11: a rogue publisher must not change what is recorded).

Completeness (heli_bringup.recorder_health): every sample's DDS publication sequence
number is checked on topics the contract gives one writer (sensor, estimator, controller,
plant topics); a gap is a lost sample. DDS sample-lost events are counted on every topic.
Several writers at once on such a topic (another graph in this ROS domain) is an error.
Any loss -> /diagnostics ERROR with the reason, and the bag's health record
``<bag>/recorder_health.json`` (also in metadata.yaml custom_data at close) says so, so the
review fails. A failure to write the bag (disk full, file size limit) -> one ERROR line,
the bag cut back to its last flush and closed (bagio.repair), the health record updated,
and the recorder stops with exit code 3; everything flushed before stays readable.

Every message's MCAP log time is its DDS reception time and its publish time the DDS
source (send) timestamp, wall clock ns, like rosbag2's recv/send timestamps.
SIGINT/SIGTERM finalise the bag (MCAP summary + metadata.yaml).
"""

from __future__ import annotations

import datetime as _dt
import importlib
import json
import operator
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from heli_bringup import bagio
from heli_bringup import recorder_health as H
from heli_bringup.graph import CONTRACT_TYPES, SINGLE_SOURCE, default_selection, resolve
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import executor
from heli_msgs_py import params as P
from heli_msgs_py import topics as T
from heli_msgs_py.qos import PUBLISHER_QOS
from heli_msgs_py.timeutil import stamp_to_ns

MAX_TOPICS = 256  # entries of the ``topics`` parameter
_RX_TIME = operator.itemgetter(0)  # a pending record's reception time
EXIT_WRITE_FAILED = 3  # exit code after a bag write failure (disk full, ...)


def topics_check(v: Any) -> str | None:
    """``topics``: at most MAX_TOPICS entries, each '' or a valid topic name (after resolving)."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    if len(v) > MAX_TOPICS:
        return f"at most {MAX_TOPICS} topics, got {len(v)}"
    for n in v:
        if not n.strip():
            continue
        if len(n) > 256:
            return f"topic name longer than 256 characters: {n[:32]!r}..."
        try:
            validate_full_topic_name(resolve(n))
        except InvalidTopicNameException as e:
            return f"invalid topic name {n!r}: {str(e).splitlines()[0]}"
    return None


SPECS = [
    P.Param("output", "", "bag folder to create (must not exist); empty = bags/rig_<date>_<time>",
            P.text(4096, allow_empty=True), read_only=True),
    P.Param("topics", [""], f"topics to record (<= {MAX_TOPICS}); [''] or [] = every /heli topic + /clock + /diagnostics",
            topics_check),
    P.Param("discovery_period", 0.5, "graph scan period, wall s", P.in_range(0.05, 60.0)),
    P.Param("flush_period", 1.0, "MCAP chunk flush (+ fsync, health record) period, wall s", P.in_range(0.05, 60.0)),
    P.Param("queue_depth", 5000, "subscription keep-last depth (read-only: new subscriptions mid-run lose or duplicate samples)",
            P.in_range(1, 100_000), read_only=True),
    P.Param("diagnostics_period", 1.0, "recorder /diagnostics period, wall s", P.in_range(0.05, 60.0)),
    P.Param("batch_period", 0.01, "wake at most once per this many wall s and take all queued messages; 0 = per message",
            P.in_range(0.0, 0.1), read_only=True),
    P.Param("reliability", "auto", "auto = as the publishers offer (reliable: a stall is resent from their history); "
            "best_effort = the rig-link profile of a station (heli_msgs_py.qos.RIG_LINK: a link cut is a gap, no resend burst)",
            P.one_of("auto", "best_effort"), read_only=True),
    P.Param("gap_warn_s", H.GAP_WARN_S, "wall s: a longer reception gap on a single-source topic is reported (WARN, or with "
            "the ERROR of its lost samples)", P.in_range(0.01, 3600.0)),
    P.Param("planned_duration", 0.0, "planned run length, s (sim s in simulation, wall s on hardware); 0 = unknown",
            P.in_range(0.0, 1.0e6)),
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


def pick_type(publisher_types: list[str]) -> str:
    """The type a newly found (non-contract) topic is pinned to: its publishers' most common
    type (ties: the first in name order)."""
    c = Counter(publisher_types)
    return sorted(c, key=lambda t: (-c[t], t))[0]


class _Sub:
    """One recorded topic's subscription and its loss detector."""

    def __init__(self, msgtype: str, sub: Any, reliability: ReliabilityPolicy) -> None:
        self.msgtype = msgtype
        self.sub = sub
        self.reliability = reliability
        self.seq = H.SeqTracker()


class RecorderNode(Node):
    """Subscribes raw to the selected topics and writes them to a rosbag2 MCAP bag."""

    def __init__(self) -> None:
        super().__init__(T.RECORDER_NODE, namespace=T.NAMESPACE)
        self.events = diag.EventCounter()
        self.values = P.declare(self, SPECS, on_change=self._on_params)
        out = Path(self.values["output"]) if self.values["output"] else default_output()
        out.parent.mkdir(parents=True, exist_ok=True)
        self.bag = bagio.BagWriter(out)
        self.health = H.Health(single_writer=set(SINGLE_SOURCE))
        self.health.planned_duration_s = float(self.values["planned_duration"])
        self.health.gap_warn_s = float(self.values["gap_warn_s"])
        self.health.node = self.get_name()
        self.sidecar = H.Sidecar(out)
        self.sidecar.write(self.health.as_dict())
        self.exit_code = 0
        self._events_reported: Counter = Counter()  # event counts at the last /diagnostics
        self.get_logger().info(f"recording to {out}")
        self._subs: dict[str, _Sub] = {}
        self._pinned: dict[str, str] = {}  # topic -> the one type it is recorded as
        self._skipped: set[str] = set()
        # (receive ns, send ns, topic, data) taken since the last batch (executor batching)
        self._pending: list[tuple[int, int, str, bytes]] = []
        self.spin_batch_s = float(self.values["batch_period"])
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_pub = self.create_publisher(diag.DiagnosticArray, T.DIAGNOSTICS, PUBLISHER_QOS)
        self._periodic: dict[str, Any] = {}
        for name, cb in (("discovery_period", self._scan), ("flush_period", self._flush),
                         ("diagnostics_period", self._publish_diagnostics)):
            self._periodic[name] = self.create_timer(self.values[name], cb, clock=self._steady)
        for topic, msgtype in CONTRACT_TYPES.items():
            if self._selected(topic):
                self._pinned[topic] = msgtype
                self._subscribe(topic, msgtype, self._start_reliability())
        self._scan()

    def _start_reliability(self) -> ReliabilityPolicy:
        """A contract topic's first subscription: reliable (re-subscribed as its publishers offer), or best effort."""
        return ReliabilityPolicy.BEST_EFFORT if self.values["reliability"] == "best_effort" else ReliabilityPolicy.RELIABLE

    # ------------------------------------------------------------------ parameters
    def _selection(self) -> set[str] | None:
        names = [n for n in self.values["topics"] if n and n.strip()]
        return {resolve(n) for n in names} if names else None

    def _selected(self, topic: str) -> bool:
        sel = self._selection()
        return default_selection(topic) if sel is None else topic in sel

    def _on_params(self, changed: dict[str, Any]) -> None:
        """Accepted changes act at once: timers re-created, the selection re-applied."""
        for name in ("discovery_period", "flush_period", "diagnostics_period"):
            if name in changed:
                cb = self._periodic[name].callback
                self.destroy_timer(self._periodic[name])
                self._periodic[name] = self.create_timer(float(changed[name]), cb, clock=self._steady)
        if "planned_duration" in changed:
            self.health.planned_duration_s = float(changed["planned_duration"])
        if "gap_warn_s" in changed:
            self.health.gap_warn_s = float(changed["gap_warn_s"])
        if "topics" in changed:
            for topic in [t for t in self._subs if not self._selected(t)]:
                self._drain(topic)
                self.destroy_subscription(self._subs.pop(topic).sub)
            for topic, msgtype in CONTRACT_TYPES.items():
                if self._selected(topic) and topic not in self._subs:
                    self._pinned[topic] = msgtype
                    self._subscribe(topic, msgtype, self._start_reliability())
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
        old = self._subs.get(topic)
        th = self.health.topic(topic, msgtype)

        def cb(data: bytes, info: dict, topic: str = topic, msgtype: str = msgtype) -> None:
            self._on_message(topic, msgtype, data, info)

        def lost(st: Any, th: H.TopicHealth = th) -> None:
            th.dds_lost += int(st.total_count_change)

        def wrong_type(st: Any, topic: str = topic) -> None:
            self.events.count("incompatible_type", f"{topic}: a publisher of another type did not match")

        events = SubscriptionEventCallbacks(message_lost=lost, incompatible_type=wrong_type, use_default_callbacks=True)
        sub = self.create_subscription(cls, topic, cb, self._qos(reliability), raw=True, event_callbacks=events)
        if old is not None:  # new reader first, then the old one's queue, so nothing falls in between
            self._drain(topic)
            self.destroy_subscription(old.sub)
        self._subs[topic] = _Sub(msgtype, sub, reliability)

    def _drain(self, topic: str) -> None:
        """Take what is queued in ``topic``'s subscription (before destroying it)."""
        s = self._subs.get(topic)
        if s is None:
            return
        while True:
            got = s.sub.handle.take_message(s.sub.msg_type, True)
            if got is None:
                break
            self._on_message(topic, s.msgtype, got[0], got[1])

    def _scan(self) -> None:
        """Subscribe to newly found topics (pinned type); count writers and foreign types."""
        me = (self.get_name(), self.get_namespace())
        for topic, _types in self.get_topic_names_and_types():
            if not self._selected(topic):
                continue
            infos = [i for i in self.get_publishers_info_by_topic(topic) if (i.node_name, i.node_namespace) != me]
            pinned = self._pinned.get(topic)
            if pinned is None:
                if not infos:
                    continue  # only subscribers so far
                pinned = self._pinned[topic] = pick_type([i.topic_type for i in infos])
            mine = [i for i in infos if i.topic_type == pinned]
            th = self.health.topic(topic, pinned)
            foreign = Counter(i.topic_type for i in infos if i.topic_type != pinned)
            for ty, n in foreign.items():
                if n > th.foreign.get(ty, 0):
                    self.get_logger().warning(f"{topic}: ignoring {n} publisher(s) of {ty} (recorded as {pinned})")
                    self.events.count("foreign_type", f"{topic}: {n} publisher(s) of {ty} ignored", n - th.foreign.get(ty, 0))
                    th.foreign[ty] = n
            th.max_writers = max(th.max_writers, len(mine))
            cur = self._subs.get(topic)
            if cur is not None and topic in self.health.single_writer and len(mine) > 1:
                cur.seq.reset()  # several writers: sequence numbers interleave (the event counts still hold)
            if not mine and cur is not None:
                continue
            want = (ReliabilityPolicy.RELIABLE if self.values["reliability"] == "auto"
                    and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in mine) else ReliabilityPolicy.BEST_EFFORT)
            if cur is None or cur.reliability != want:
                if cur is not None:
                    self.get_logger().info(f"re-subscribing {topic} as {pinned} ({want.name})")
                self._subscribe(topic, pinned, want)

    # ------------------------------------------------------------------ writing
    def _on_message(self, topic: str, msgtype: str, data: bytes, info: dict | None = None) -> None:
        # log time = DDS reception time, publish time = DDS source (send) time, both wall
        # clock ns, as rosbag2's recv_timestamp / send_timestamp
        t = int(info.get("received_timestamp", 0)) if info else 0
        t = t or time.time_ns()
        pub = int(info.get("source_timestamp", 0)) if info else 0
        th = self.health.topics.get(topic)
        if th is not None:
            th.received += 1
            if topic in self.health.single_writer and info:
                s = self._subs.get(topic)
                if s is not None:
                    gap = s.seq.see(info.get("publication_sequence_number"))
                    if gap and not H.gap_is_loss(s.sub.get_publisher_count()):
                        # several writers matched: a gap proves nothing; DDS events still count
                        s.seq.reset()
                        gap = 0
                    if gap:
                        th.seq_lost += gap
                        self.events.count("samples_lost", f"{topic}: {gap} samples missing before sequence number "
                                          f"{info.get('publication_sequence_number')} ({(t - th.last_rx_ns) / 1e9:.2f} s "
                                          "after the one before)", gap)
                    th.on_receive(t, gap, self.health.gap_warn_s)
        if self.spin_batch_s > 0.0:
            # the topic's channel at its first message (as rosbag2: its publishers' QoS then), the
            # message itself with the batch of this wake
            if self.bag.has_topic(topic) or self._add_topic(topic, msgtype):
                self._pending.append((t, pub, topic, data))
        else:
            self._write(t, pub, topic, msgtype, data)

    def on_spin_batch(self) -> None:
        """Write what this wake took, in reception order (called by the executor)."""
        if self._pending:
            batch, self._pending = self._pending, []
            if self.bag.failed:
                return
            batch.sort(key=_RX_TIME)
            try:
                self.bag.write_many(batch)
            except bagio.BagWriteError:
                self._write_failed()

    def _add_topic(self, topic: str, msgtype: str) -> bool:
        """The bag's channel for ``topic`` with its publishers' offered QoS; False if the bag failed."""
        if self.bag.failed:
            return False
        infos = self.get_publishers_info_by_topic(topic)
        offered = [qos_spec(i.qos_profile) for i in infos if i.topic_type == msgtype]
        if not offered:
            offered = [qos_spec(PUBLISHER_QOS)]
            self.events.count("qos_fallback", f"{topic}: no publisher info yet, stored the contract QoS")
        try:
            self.bag.add_topic(topic, msgtype, offered)
        except bagio.BagWriteError:
            self._write_failed()
            return False
        return True

    def _write(self, t: int, pub: int, topic: str, msgtype: str, data: bytes) -> None:
        """One message at once (batch_period 0)."""
        if self.bag.failed or not (self.bag.has_topic(topic) or self._add_topic(topic, msgtype)):
            return
        try:
            self.bag.write(topic, t, data, pub)
        except bagio.BagWriteError:
            self._write_failed()

    def _flush(self) -> None:
        if self.bag.failed:
            return
        try:
            self.bag.flush()
        except bagio.BagWriteError:
            self._write_failed()
            return
        self._save_health()

    def _save_health(self) -> None:
        """Rewrite the bag's health record (never fatal: it is also in /diagnostics)."""
        self.health.flushed = dict(self.bag.flushed_counts)
        self.health.flushed_offset = self.bag.flushed_offset
        try:
            self.sidecar.write(self.health.as_dict())
        except OSError as e:
            self.events.count("health_record_error", str(e))

    def _write_failed(self) -> None:
        """The bag cannot be written (disk full, ...): say so once, keep what was flushed, stop."""
        if self.exit_code:
            return
        self.exit_code = EXIT_WRITE_FAILED
        self.health.write_error = self.bag.failed
        kept = sum(self.bag.flushed_counts.values())
        self.get_logger().error(f"{self.bag.failed}: recording stopped; the {kept} messages flushed before are kept")
        self._save_health()
        self._publish_diagnostics()
        executor.STOP.request("bag write failed")

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        total = sum(self.bag.counts.values())
        problems = self.health.problems()
        level = max((lv for lv, _ in problems), default=H.OK)
        fresh = [k for k, v in self.events.items() if v > self._events_reported.get(k, 0)]  # events in this period
        self._events_reported = Counter(self.events)
        if level == H.OK and (fresh or total == 0):
            level = H.WARN
        message = (problems[0][1] if problems else "waiting for messages" if total == 0
                   else f"recording; {', '.join(fresh)}: {self.events.last_reason.get(fresh[0], '')}" if fresh else "recording")
        values: dict[str, object] = {"bag": str(self.bag.path), "messages": total, "topics": len(self.bag.counts),
                                     "samples lost": self.health.lost_total, "flushed": sum(self.bag.flushed_counts.values())}
        values.update({f"count {k}": v for k, v in sorted(self.bag.counts.items())})
        values.update({f"lost {k}": t.lost for k, t in sorted(self.health.topics.items()) if t.lost})
        values.update({f"event {k}": v for k, v in self.events.items()})
        values.update({f"reason {k}": v for k, v in self.events.last_reason.items()})
        st = diag.status(H.status_name(self.get_name()), H.RECORDER_HARDWARE_ID, level, message, values)
        self._diag_pub.publish(diag.array(stamp_to_ns(self.get_clock().now().to_msg()), [st]))

    def close(self) -> None:
        """Finalise the bag (summary, footer, metadata.yaml with the health record)."""
        self.on_spin_batch()
        if not self.bag.failed:
            for topic in list(self._subs):
                self._drain(topic)
            self.on_spin_batch()
        if not self.bag.failed:
            self.health.closed = True
            self.health.flushed = dict(self.bag.counts)
            self.bag.set_custom_data(H.CUSTOM_DATA_KEY, json.dumps(self.health.as_dict(), separators=(",", ":")))
            try:
                self.bag.close()
            except bagio.BagWriteError:
                self.health.closed = False
                self._write_failed()
        self._save_health()
        self.sidecar.close()
        n = sum(self.bag.flushed_counts.values())
        what = "closed" if self.health.closed else f"cut at its last flush ({self.bag.failed})"
        lost = f"; {self.health.lost_total} samples LOST before the bag" if self.health.lost_total else ""
        # the context may be shut down already: no rosout, plain stderr
        print(f"[recorder] bag {what}: {self.bag.path} ({n} messages){lost}", file=sys.stderr, flush=True)


_EXIT = {"code": 0}


def _close_bag(node: RecorderNode) -> None:
    node.close()
    _EXIT["code"] = node.exit_code


def main(args: list[str] | None = None) -> None:
    """Entry point: spin until SIGINT/SIGTERM (or a bag write failure), then close the bag."""
    rc = executor.run(RecorderNode, "recorder", args, finalize=_close_bag)
    rc = rc or _EXIT["code"]
    if rc:
        raise SystemExit(rc)


if __name__ == "__main__":
    main()
