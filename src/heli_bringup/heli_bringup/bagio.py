"""rosbag2 (MCAP) writing and reading with `rosbags` — no rclpy, usable offline.

Writing: :class:`BagWriter` writes the MCAP file through the public ``mcap`` Writer API
(``add_message(channel, log_time, data, publish_time)``) in rosbag2_storage_mcap's layout,
and metadata.yaml (version 9 = Jazzy) as rosbag2 writes it; with what the recorder needs:

- message definitions and RIHS01 hashes from the Jazzy typestore of ``rosbags``;
- offered QoS profiles per topic (rosbags stores none unless given; ``ros2 bag play``
  then has to guess them), in the Jazzy v9 YAML form (``reliability: reliable``, ...);
- MCAP log_time = receive time, publish_time = send time (DDS source timestamp);
- :meth:`BagWriter.flush`: closes the pending MCAP chunk and flushes the file, so that
  after a SIGKILL everything written up to the last flush is still readable
  (the file then has no summary/footer and the bag no metadata.yaml).

Reading: :func:`iter_raw` yields ``(topic, msgtype, log_time_ns, publish_time_ns, cdr)``
straight from the ``.mcap`` file(s) with the ``mcap`` stream reader, for a closed bag and
for one without metadata.yaml (after a SIGKILL) alike, stopping cleanly at a truncated tail.
"""

from __future__ import annotations

import contextlib
import errno
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores, get_typestore

METADATA_VERSION = 9  # rosbag2 metadata version written by Jazzy
ROS_DISTRO = "jazzy"  # metadata.yaml ros_distro (what rosbag2 of Jazzy writes)
CHUNK_BYTES = 2**20  # MCAP chunk size (rosbag2_storage_mcap's default: 1 MiB, uncompressed)
LIBRARY = "heli_bringup.bagio (mcap Writer)"  # MCAP header library string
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


class BagWriteError(OSError):
    """Writing the bag failed (disk full, file size limit, I/O error): recording stopped.
    What was flushed before stays readable; the file is cut back to it and closed by
    :func:`repair` when there is room."""


RESERVE = ".space_reserve"  # bag-folder file holding disk space for the summary (freed before it is written)
RESERVE_BYTES = 4 * 2**20  # the summary of an hour of real-time recording fits (~1.6 MB)

NO_ROOM = {errno.ENOSPC: "disk full", errno.EDQUOT: "disk quota exceeded", errno.EFBIG: "file size limit reached"}


def describe_os_error(e: OSError) -> str:
    """One line for a write failure: 'disk full (ENOSPC: No space left on device)',
    'file size limit reached (EFBIG: File too large)', 'write error (EIO: ...)'."""
    name = errno.errorcode.get(e.errno or 0, "")
    what = NO_ROOM.get(e.errno or 0, "write error")
    return f"{what} ({name}: {e.strerror or e})" if name else f"{what} ({e})"


class BagWriter:
    """A rosbag2 MCAP bag being written: topics are added lazily, data is raw CDR.

    The file is written with the public ``mcap`` Writer (profile ``ros2``, uncompressed 1 MiB
    chunks, schemas ``ros2msg`` from the Jazzy typestore, channel metadata
    ``offered_qos_profiles`` and ``topic_type_hash`` as rosbag2_storage_mcap writes them, the
    ``rosbag2`` metadata record); ``close()`` writes metadata.yaml (v9) next to it.

    ``flush()`` puts every message written so far on disk (closed chunk, fsync) and
    remembers the file size and the per-topic counts there (``flushed_offset``,
    ``flushed_counts``). Any OSError while writing (disk full, RLIMIT_FSIZE, I/O error)
    makes the writer *failed*: the file is cut back to the last flush, closed with a
    summary if there is room (:func:`repair`), and every later call raises
    :class:`BagWriteError` with the one-line reason ``failed``.
    """

    def __init__(self, path: str | Path, sync: bool = True, reserve_bytes: int = RESERVE_BYTES) -> None:
        from mcap.writer import CompressionType
        from mcap.writer import Writer as McapWriter

        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists already: a bag is never overwritten")
        self.path.mkdir(mode=0o755, parents=True)
        self.sync = sync
        self._fh = open(self.mcap_path, "xb")  # noqa: SIM115 - closed by close() or _fail()
        self._w: McapWriter | None = McapWriter(self._fh, chunk_size=CHUNK_BYTES, compression=CompressionType.NONE)
        self._w.start(profile="ros2", library=LIBRARY)
        self.reserved = reserve_space(self.path, reserve_bytes)
        self._schemas: dict[str, int] = {}  # msgtype -> schema id
        self._topics: dict[str, _Topic] = {}
        self.counts: dict[str, int] = {}
        self.custom_data: dict[str, str] = {}
        self.start_ns: int | None = None  # first / last log time written (metadata.yaml)
        self.end_ns = 0
        self.closed = False
        self.failed = ""  # reason of the first write failure
        self.flushed_counts: dict[str, int] = {}
        self._fh.flush()
        self.flushed_offset = self._fh.tell()  # magic + header

    @property
    def mcap_path(self) -> Path:
        """The .mcap file of the bag."""
        return self.path / f"{self.path.name}.mcap"

    def has_topic(self, topic: str) -> bool:
        """True once ``topic`` has a channel in the bag."""
        return topic in self._topics

    def _check(self) -> None:
        if self.failed:
            raise BagWriteError(self.failed)

    def add_topic(self, topic: str, msgtype: str, offered_qos: Iterable[QosSpec]) -> None:
        """Register ``topic`` with its type's definition (Jazzy typestore) and offered QoS profiles."""
        self._check()
        if topic in self._topics:
            return
        qos = qos_v9([to_rosbags_qos(q) for q in offered_qos])
        try:
            sid = self._schemas.get(msgtype)
            if sid is None:
                msgdef, _ = typestore().generate_msgdef(msgtype, ros_version=2)
                sid = self._schemas[msgtype] = self._w.register_schema(msgtype, "ros2msg", msgdef.encode())
            meta = {"offered_qos_profiles": yaml_text(qos), "topic_type_hash": type_hash(msgtype)}
            cid = self._w.register_channel(topic, "cdr", sid, meta)
        except OSError as e:
            raise self._fail(e) from None
        self._topics[topic] = _Topic(cid, msgtype, qos)
        self.counts[topic] = 0

    def set_custom_data(self, key: str, value: str) -> None:
        """A metadata.yaml ``custom_data`` entry (written at close)."""
        self.custom_data[str(key)] = str(value)

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview, publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message of a registered topic.

        ``log_time_ns``: when it was received (rosbag2's recv_timestamp, MCAP log_time);
        ``publish_time_ns``: when it was sent (the DDS source timestamp, rosbag2's
        send_timestamp, MCAP publish_time); None or 0 (no source timestamp) = the log time.
        Raises :class:`BagWriteError` once writing failed.
        """
        self.write_many(((int(log_time_ns), int(publish_time_ns or 0), topic, data),))

    def write_many(self, records: Iterable[tuple[int, int, str, bytes]]) -> None:
        """:meth:`write` for many ``(log_time_ns, publish_time_ns, topic, data)`` of registered
        topics, in order (a publish time of 0 = the log time): the same records, with the
        per-call checks and look-ups done once (the recorder's batches). Raises
        :class:`BagWriteError` once writing failed; what was written before the failure counts."""
        self._check()
        add = self._w.add_message
        topics, counts = self._topics, self.counts
        lo, hi = self.start_ns, self.end_ns
        try:
            for log, pub, topic, data in records:
                add(topics[topic].channel_id, log_time=log, data=data if type(data) is bytes else bytes(data),
                    publish_time=pub or log, sequence=counts[topic])
                counts[topic] += 1
                if lo is None or log < lo:
                    lo = log
                if log > hi:
                    hi = log
        except OSError as e:
            raise self._fail(e) from None
        finally:
            self.start_ns, self.end_ns = lo, hi

    def flush(self) -> None:
        """Close the pending MCAP chunk (if it holds messages), flush and fsync the file;
        remember the file size and per-topic counts at this point.
        Raises :class:`BagWriteError` on failure (the writer is then failed)."""
        self._check()
        if self._w is None:
            return
        try:
            self._w.flush()  # mcap: finishes the chunk in progress and flushes the stream
            if self.sync:
                os.fsync(self._fh.fileno())
        except OSError as e:
            raise self._fail(e) from None
        self.flushed_offset = self._fh.tell()
        self.flushed_counts = dict(self.counts)

    def metadata(self) -> dict:
        """rosbag2 metadata (v9) of what was written so far (metadata.yaml's content)."""
        topics = [(name, t.msgtype, t.qos, self.counts[name]) for name, t in self._topics.items()]
        return rosbag2_metadata(topics, self.start_ns or 0, self.end_ns, self.mcap_path.name, self.custom_data)

    def _fail(self, e: OSError) -> BagWriteError:
        """Stop writing: cut the file back to the last flush, close it if there is room (the
        space reserve is freed for that)."""
        self.failed = f"{describe_os_error(e)} writing {self.mcap_path}"
        release_space(self.path)
        self._w = None
        with contextlib.suppress(OSError, ValueError):
            self._fh.close()  # its buffered tail may not fit either: the raw file is closed anyway
        with contextlib.suppress(OSError):
            os.truncate(self.mcap_path, self.flushed_offset)
        from heli_bringup.bag_repair import repair

        with contextlib.suppress(OSError, BagError):
            repair(self.path, self.custom_data)
        self.closed = True
        return BagWriteError(self.failed)

    def close(self) -> None:
        """Finish the MCAP file (rosbag2 metadata record, summary, footer) and write
        metadata.yaml. After a failure: nothing more (the file was cut back to the last
        flush). Raises BagWriteError when closing fails (the flushed data is kept)."""
        if self.closed:
            return
        self.flush()  # everything on disk first: a failing summary then loses nothing
        release_space(self.path)  # room for the summary on a nearly full disk
        info = self.metadata()
        try:
            self._w.add_metadata("rosbag2", {"serialized_metadata": yaml_text(info["rosbag2_bagfile_information"])})
            self._w.finish()
            self._fh.flush()
            if self.sync:
                os.fsync(self._fh.fileno())
            self._fh.close()
            write_metadata_yaml(self.path, info)
        except OSError as e:
            raise self._fail(e) from None
        self._w = None
        self.closed = True


@dataclass(frozen=True)
class _Topic:
    """A topic of a bag being written."""

    channel_id: int
    msgtype: str
    qos: list[dict]  # offered QoS profiles in the v9 metadata form


def qos_v9(profiles: list[Qos]) -> list[dict]:
    """Offered QoS profiles in the rosbag2 v9 metadata form (``reliability: reliable``, ...)."""
    from rosbags.rosbag2.metadata import dump_qos_v9

    return [dict(q) for q in dump_qos_v9(profiles)]


def yaml_text(obj) -> str:
    """Block-style YAML of ``obj`` in key order (the rosbag2 metadata record's text)."""
    import yaml

    return yaml.safe_dump(obj, default_flow_style=False, sort_keys=False).strip()


def rosbag2_metadata(topics: Iterable[tuple[str, str, list[dict], int]], start_ns: int, end_ns: int, mcap_name: str,
                     custom_data: dict[str, str] | None) -> dict:
    """metadata.yaml content (rosbag2 v9, storage mcap) of one .mcap file; ``topics`` =
    (name, type, offered QoS in the v9 form, message count) per topic."""
    rows = [{"topic_metadata": {"name": name, "type": msgtype, "serialization_format": "cdr", "offered_qos_profiles": qos,
                                "type_description_hash": type_hash(msgtype) if known_type(msgtype) else ""},
             "message_count": int(n)} for name, msgtype, qos, n in topics]
    count = sum(r["message_count"] for r in rows)
    duration = max(0, end_ns - start_ns)
    return {"rosbag2_bagfile_information": {
        "version": METADATA_VERSION, "storage_identifier": "mcap", "relative_file_paths": [mcap_name],
        "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start_ns}, "message_count": count,
        "topics_with_message_count": rows, "compression_format": "", "compression_mode": "",
        "files": [{"path": mcap_name, "starting_time": {"nanoseconds_since_epoch": start_ns}, "duration": {"nanoseconds": duration},
                   "message_count": count}],
        "custom_data": dict(custom_data) if custom_data else None, "ros_distro": ROS_DISTRO}}


def write_metadata_yaml(bag: Path, info: dict) -> None:
    """Write ``bag``/metadata.yaml atomically (a temporary file renamed over it)."""
    import yaml

    tmp = bag / "metadata.yaml.tmp"
    tmp.write_text(yaml.safe_dump(info, default_flow_style=False, sort_keys=False), encoding="utf-8")
    tmp.replace(bag / "metadata.yaml")


def reserve_space(bag: Path, nbytes: int) -> bool:
    """Write ``nbytes`` of zeros to ``bag``/.space_reserve (fsynced): disk space the summary
    can use when the disk fills. False (and no file) if there is not even that much room or
    the file size is limited below it."""
    if nbytes <= 0:
        return False
    f = bag / RESERVE
    try:
        with open(f, "wb") as fh:
            fh.write(bytes(nbytes))
            fh.flush()
            os.fsync(fh.fileno())
        return True
    except OSError:
        with contextlib.suppress(OSError):
            f.unlink()
        return False


def release_space(bag: Path) -> None:
    """Delete the space reserve of ``bag`` (if any)."""
    with contextlib.suppress(OSError):
        (Path(bag) / RESERVE).unlink()


# ----------------------------------------------------------------------------- reading

MCAP_MAGIC = b"\x89MCAP0\r\n"


class BagError(ValueError):
    """A file that is not an MCAP bag (or unreadable from its first record)."""


def has_footer(path: Path, size: int) -> bool:
    """True if the file ends with a Footer record and the closing magic."""
    if size < 8 + 9 + 20 + 8:
        return False
    with open(path, "rb") as f:
        f.seek(size - 37)
        tail = f.read(37)
    return tail[-8:] == MCAP_MAGIC and tail[0] == 0x02 and struct.unpack_from("<Q", tail, 1)[0] == 20



def mcap_files(bag: str | Path) -> list[Path]:
    """The .mcap files of a bag folder (or the file itself), in name order."""
    p = Path(bag)
    if p.is_file():
        return [p]
    return sorted(p.glob("*.mcap"))


def check_readable(bag: str | Path) -> None:
    """BagError (one line) unless ``bag`` is a folder with .mcap files or an .mcap file, the first
    starting with the MCAP magic: what a CLI refuses before it reads anything (a torn bag with
    its magic is read: the review says what it found)."""
    import stat as _stat

    p = Path(bag)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        raise BagError(f"{p}: no such bag folder or file") from None
    except OSError as e:
        raise BagError(f"{p}: {describe_os_error(e)}") from None
    if not (_stat.S_ISDIR(mode) or _stat.S_ISREG(mode)):
        raise BagError(f"{p}: not a bag folder or .mcap file")
    files = mcap_files(p)
    if not files:
        raise BagError(f"{p}: no .mcap file in the folder")
    try:
        with open(files[0], "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as e:
        raise BagError(f"{files[0]}: {describe_os_error(e)}") from None
    if head != MCAP_MAGIC:
        raise BagError(f"{files[0]}: not an MCAP file")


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


def metadata_counts(bag: str | Path) -> dict[str, int] | None:
    """Messages per topic that the bag's metadata.yaml lists (None without a readable one)."""
    import yaml

    p = Path(bag)
    if not has_metadata(p):
        return None
    try:
        info = yaml.safe_load((p / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return {str(t["topic_metadata"]["name"]): int(t["message_count"]) for t in info["topics_with_message_count"]}
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return None


def torn(bag: str | Path, read_counts: dict[str, int], topics: Iterable[str]) -> str:
    """Why the bag is torn ('' if it is whole): an .mcap file that ends without its MCAP
    footer (cut mid-file: copied or written in part, or a recorder killed and not repaired),
    or fewer readable messages of ``topics`` (``read_counts``: what :func:`iter_raw` yielded)
    than metadata.yaml lists. One line."""
    parts = []
    for f in mcap_files(bag):
        with contextlib.suppress(OSError):
            size = f.stat().st_size
            if not has_footer(f, size):
                parts.append(f"{f.name} cut at byte {size} (no MCAP footer)")
    listed = metadata_counts(bag) or {}
    short = sorted((read_counts.get(t, 0) / listed[t], t) for t in topics if listed.get(t, 0) > read_counts.get(t, 0))
    if short:
        t = short[0][1]
        parts.append(f"{read_counts.get(t, 0)} of the {listed[t]} {t} messages metadata.yaml lists are readable"
                     + (f" ({len(short) - 1} more topics short)" if len(short) > 1 else ""))
    return "; ".join(parts)


def header_stamp_ns(data: bytes | memoryview) -> int:
    """header.stamp (ns) of a CDR message that starts with a std_msgs/Header (or Clock's
    ``clock``): int32 sec + uint32 nanosec right after the 4-byte encapsulation header.
    Raises ValueError when ``data`` is too short or not little/big-endian CDR."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError(f"not a CDR message with a header ({len(data)} bytes)")
    order = "little" if data[1] == 1 else "big"
    sec = int.from_bytes(data[4:8], order, signed=True)
    nsec = int.from_bytes(data[8:12], order)
    return sec * NS_PER_S + nsec


def deserialize(data: bytes, msgtype: str):
    """CDR bytes -> rosbags message object (attribute access like the ROS message)."""
    return typestore().deserialize_cdr(data, msgtype)


def serialize(msg, msgtype: str) -> bytes:
    """rosbags message object -> CDR bytes (tests, synthetic bags)."""
    return bytes(typestore().serialize_cdr(msg, msgtype))


_REPAIR = {"RepairResult", "repair", "finish_after_recorder", "main"}  # heli_bringup.bag_repair's names, bagio.X as before


def __getattr__(name: str):
    """``bagio.repair`` etc.: the repair half, imported on first use (it imports this module)."""
    if name in _REPAIR:
        from heli_bringup import bag_repair

        return getattr(bag_repair, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


if __name__ == "__main__":
    from heli_bringup.bag_repair import main

    raise SystemExit(main())
