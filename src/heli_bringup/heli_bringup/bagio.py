"""rosbag2 (MCAP) writing and reading with `rosbags` — no rclpy, usable offline.

Writing: :class:`BagWriter` wraps ``rosbags.rosbag2.Writer`` (metadata version 9 =
Jazzy, storage MCAP) and adds what the recorder needs:

- message definitions and RIHS01 hashes from the Jazzy typestore of ``rosbags``;
- offered QoS profiles per topic (rosbags stores none unless given; ``ros2 bag play``
  then has to guess them), in the Jazzy v9 YAML form (``reliability: reliable``, ...);
- :meth:`BagWriter.flush`: closes the pending MCAP chunk and flushes the file, so that
  after a SIGKILL everything written up to the last flush is still readable
  (the file then has no summary/footer and the bag no metadata.yaml).

Reading: :func:`iter_raw` yields ``(topic, msgtype, log_time_ns, cdr_bytes)`` from a bag
folder with metadata.yaml (rosbags ``Reader``), or — when metadata.yaml is missing, as
after a SIGKILL — straight from the ``.mcap`` file(s) with the ``mcap`` stream reader,
stopping cleanly at a truncated tail.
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

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized (CDR) message of a registered topic."""
        self._w.write(self._conns[topic], int(log_time_ns), data)
        self.counts[topic] += 1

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


def iter_raw(bag: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield ``(topic, msgtype, log_time_ns, cdr)`` for every message of the bag.

    A cleanly closed bag is read with rosbags' ``Reader`` (log-time order); a bag
    without metadata.yaml (recorder killed) is streamed from its .mcap file(s) in file
    order, up to the last complete record.
    """
    want = set(topics) if topics is not None else None
    if has_metadata(bag):
        from rosbags.rosbag2 import Reader

        with Reader(Path(bag)) as r:
            conns = [c for c in r.connections if want is None or c.topic in want]
            for c, t, data in r.messages(connections=conns):
                yield c.topic, c.msgtype, int(t), bytes(data)
        return
    for f in mcap_files(bag):
        yield from _iter_mcap_stream(f, want)


def _iter_mcap_stream(path: Path, want: set[str] | None) -> Iterator[tuple[str, str, int, bytes]]:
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
            except Exception:  # noqa: BLE001 - any parse error at the end
                return  # truncated tail after a SIGKILL: stop at the last complete record
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
            elif isinstance(rec, Message):
                topic, msgtype = channels.get(rec.channel_id, ("", ""))
                if topic and (want is None or topic in want):
                    yield topic, msgtype, int(rec.log_time), bytes(rec.data)


def deserialize(data: bytes, msgtype: str):
    """CDR bytes -> rosbags message object (attribute access like the ROS message)."""
    return typestore().deserialize_cdr(data, msgtype)


def serialize(msg, msgtype: str) -> bytes:
    """rosbags message object -> CDR bytes (tests, synthetic bags)."""
    return bytes(typestore().serialize_cdr(msg, msgtype))
