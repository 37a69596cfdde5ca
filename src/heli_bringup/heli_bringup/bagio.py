"""rosbag2 (MCAP) writing and reading with `rosbags` — no rclpy, usable offline.

Writing: :class:`BagWriter` wraps ``rosbags.rosbag2.Writer`` (metadata version 9 =
Jazzy, storage MCAP) and adds what the recorder needs:

- message definitions and RIHS01 hashes from the Jazzy typestore of ``rosbags``;
- offered QoS profiles per topic (rosbags stores none unless given; ``ros2 bag play``
  then has to guess them), in the Jazzy v9 YAML form (``reliability: reliable``, ...);
- :meth:`BagWriter.flush`: closes the pending MCAP chunk and flushes the file, so that
  after a SIGKILL everything written up to the last flush is still readable
  (the file then has no summary/footer and the bag no metadata.yaml).

Reading: :func:`iter_raw` yields ``(topic, msgtype, log_time_ns, publish_time_ns, cdr)``
straight from the ``.mcap`` file(s) with the ``mcap`` stream reader, for a closed bag and
for one without metadata.yaml (after a SIGKILL) alike, stopping cleanly at a truncated tail.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

METADATA_VERSION = 9  # rosbag2 metadata version written by Jazzy
NS_PER_S = 1_000_000_000
INFINITE_NS = 2**63 - 1  # rmw RMW_DURATION_INFINITE = {9223372036 s, 854775807 ns}

_TYPESTORE = None


def typestore():
    """The rosbags typestore of ROS 2 Jazzy message types (cached)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def known_type(msgtype: str) -> bool:
    """True if the Jazzy typestore has a definition for ``msgtype`` (e.g. 'sensor_msgs/msg/Imu')."""
    return msgtype in typestore().fielddefs


def type_hash(msgtype: str) -> str:
    """RIHS01 type description hash of ``msgtype`` (equals what rclpy reports for the topic)."""
    return typestore().hash_rihs01(msgtype)


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain values (rmw enum numbering), from rclpy or the contract.

    Durations in nanoseconds; ``INFINITE_NS`` (or more) means infinite.
    """

    history: int = 1  # 0 system default, 1 keep_last, 2 keep_all, 3 unknown
    depth: int = 10
    reliability: int = 1  # 1 reliable, 2 best_effort
    durability: int = 2  # 1 transient_local, 2 volatile
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: int = 1  # 1 automatic
    liveliness_lease_ns: int = 0
    avoid_ros_namespace_conventions: bool = False


def _qtime(ns: int) -> QosTime:
    ns = min(int(ns), INFINITE_NS)
    return QosTime(ns // NS_PER_S, ns % NS_PER_S)


def _enum(cls, value: int):
    try:
        return cls(int(value))
    except ValueError:
        return cls.UNKNOWN


def to_rosbags_qos(q: QosSpec) -> Qos:
    """QosSpec -> rosbags Qos (written by rosbags in the v9 string form)."""
    return Qos(
        _enum(QosHistory, q.history),
        int(q.depth),
        _enum(QosReliability, q.reliability),
        _enum(QosDurability, q.durability),
        _qtime(q.deadline_ns),
        _qtime(q.lifespan_ns),
        _enum(QosLiveliness, q.liveliness),
        _qtime(q.liveliness_lease_ns),
        bool(q.avoid_ros_namespace_conventions),
    )


class BagWriter:
    """A rosbag2 MCAP bag being written: topics are added lazily, data is raw CDR."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._w = Writer(self.path, version=METADATA_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._w.open()
        self._conns: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.closed = False

    @property
    def mcap_path(self) -> Path:
        """The .mcap file of the bag."""
        return self.path / f"{self.path.name}.mcap"

    def has_topic(self, topic: str) -> bool:
        """True once ``topic`` has a connection in the bag."""
        return topic in self._conns

    def add_topic(self, topic: str, msgtype: str, offered_qos: Iterable[QosSpec]) -> None:
        """Register ``topic`` with its type's definition (Jazzy typestore) and offered QoS profiles."""
        if topic in self._conns:
            return
        conn = self._w.add_connection(
            topic,
            msgtype,
            typestore=typestore(),
            serialization_format="cdr",
            offered_qos_profiles=[to_rosbags_qos(q) for q in offered_qos],
        )
        self._conns[topic] = conn
        self.counts[topic] = 0

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview, publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message of a registered topic.

        ``log_time_ns``: when it was received (rosbag2's recv_timestamp); ``publish_time_ns``:
        when it was sent (the DDS source timestamp, rosbag2's send_timestamp), default = log time.
        """
        conn = self._conns[topic]
        if publish_time_ns is None or publish_time_ns == log_time_ns:
            self._w.write(conn, int(log_time_ns), data)
        else:
            self._write_mcap(conn, int(log_time_ns), int(publish_time_ns), data)
        self.counts[topic] += 1

    def _write_mcap(self, conn, log_ns: int, pub_ns: int, data: bytes | memoryview) -> None:
        """rosbags' McapWriter.write with a distinct MCAP publish_time (its own writes log = publish)."""
        from io import BytesIO

        from rosbags.rosbag2.storage_mcap import write_record, write_uint16, write_uint32, write_uint64

        w, st = self._w, self._w.storage
        st.message_start_time = min(log_ns, st.message_start_time)
        st.message_end_time = max(log_ns, st.message_end_time)
        st.channel_stats[conn.id] += 1
        st.chunk.message_start_time = min(log_ns, st.chunk.message_start_time)
        st.chunk.message_end_time = max(log_ns, st.chunk.message_end_time)
        st.chunk.msgs[conn.id].append((log_ns, st.chunk.bio.tell()))
        rec = BytesIO()
        write_uint16(rec, conn.id)
        write_uint32(rec, 0)  # sequence
        write_uint64(rec, log_ns)
        write_uint64(rec, pub_ns)
        rec.write(data)
        write_record(st.chunk.bio, 0x05, rec)
        if st.chunk.bio.tell() > 2**20:
            st.close_chunk()
        w.counts[conn.id] += 1
        w.min_timestamp = min(log_ns, w.min_timestamp)
        w.max_timestamp = max(log_ns, w.max_timestamp)

    def flush(self) -> None:
        """Close the pending MCAP chunk (if it holds messages) and flush the file to the OS.

        Uses the rosbags McapWriter's chunk API (rosbags pinned in requirements.txt).
        """
        st = self._w.storage
        if st is None:
            return
        if getattr(st, "chunk", None) is not None and st.chunk.msgs:
            st.close_chunk()
        st.bio.flush()

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and write metadata.yaml."""
        if not self.closed:
            self.closed = True
            self._w.close()


# ----------------------------------------------------------------------------- reading


def mcap_files(bag: str | Path) -> list[Path]:
    """The .mcap files of a bag folder (or the file itself), in name order."""
    p = Path(bag)
    if p.is_file():
        return [p]
    return sorted(p.glob("*.mcap"))


def has_metadata(bag: str | Path) -> bool:
    """True if the bag folder has a metadata.yaml (it was closed cleanly)."""
    p = Path(bag)
    return p.is_dir() and (p / "metadata.yaml").exists()


def iter_raw(bag: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, int, int, bytes]]:
    """Yield ``(topic, msgtype, log_time_ns, publish_time_ns, cdr)`` for every message of the bag.

    Streams the bag's .mcap file(s) in file (= write) order with the ``mcap`` stream reader,
    so a bag without metadata.yaml and MCAP summary (recorder killed) reads like a closed
    one, up to the last complete record. (rosbags' Reader needs metadata.yaml and drops
    the MCAP publish_time.)
    """
    want = set(topics) if topics is not None else None
    for f in mcap_files(bag):
        yield from _iter_mcap_stream(f, want)


def _iter_mcap_stream(path: Path, want: set[str] | None) -> Iterator[tuple[str, str, int, int, bytes]]:
    """Stream an MCAP file that may lack its summary and footer (truncated tail tolerated)."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    with open(path, "rb") as fh:
        reader = StreamReader(fh, skip_magic=False)
        it = iter(reader.records)
        while True:
            try:
                rec = next(it)
            except StopIteration:
                return
            except Exception:
                return  # truncated tail after a SIGKILL: stop at the last complete record
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
            elif isinstance(rec, Message):
                topic, msgtype = channels.get(rec.channel_id, ("", ""))
                if topic and (want is None or topic in want):
                    yield topic, msgtype, int(rec.log_time), int(rec.publish_time), bytes(rec.data)


def deserialize(data: bytes, msgtype: str):
    """CDR bytes -> rosbags message object (attribute access like the ROS message)."""
    return typestore().deserialize_cdr(data, msgtype)


def serialize(msg, msgtype: str) -> bytes:
    """rosbags message object -> CDR bytes (tests, synthetic bags)."""
    return bytes(typestore().serialize_cdr(msg, msgtype))
