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
from dataclasses import dataclass, field
from io import BytesIO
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
            meta = {"offered_qos_profiles": _yaml(qos), "topic_type_hash": type_hash(msgtype)}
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
        send_timestamp, MCAP publish_time), default = log time.
        Raises :class:`BagWriteError` once writing failed.
        """
        self._check()
        t = self._topics[topic]
        log = int(log_time_ns)
        pub = log if publish_time_ns is None else int(publish_time_ns)
        try:
            self._w.add_message(t.channel_id, log_time=log, data=bytes(data), publish_time=pub, sequence=self.counts[topic])
        except OSError as e:
            raise self._fail(e) from None
        self.counts[topic] += 1
        self.start_ns = log if self.start_ns is None else min(self.start_ns, log)
        self.end_ns = max(self.end_ns, log)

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
            self._w.add_metadata("rosbag2", {"serialized_metadata": _yaml(info["rosbag2_bagfile_information"])})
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


def _yaml(obj) -> str:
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
            if not _has_footer(f, size):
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


# ----------------------------------------------------------------------------- repair

MCAP_MAGIC = b"\x89MCAP0\r\n"


class BagError(ValueError):
    """A file that is not an MCAP bag (or unreadable from its first record)."""


@dataclass
class _ChunkScan:
    """One complete Chunk record found by :func:`_scan_mcap`."""

    start: int  # file offset of the record (opcode byte)
    length: int  # bytes of the whole record (9 + content)
    start_time: int
    end_time: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    msgs: dict[int, list[tuple[int, int]]] = field(default_factory=dict)  # channel -> [(log_time, offset in chunk)]
    index_offsets: dict[int, int] = field(default_factory=dict)  # channel -> file offset of its MessageIndex


@dataclass
class _McapScan:
    """What a linear pass over an MCAP file found."""

    size: int
    complete: bool  # reached DataEnd (the writer closed it)
    good_end: int = 8  # offset after the last complete, valid record (the rest is a torn tail)
    schemas: dict = field(default_factory=dict)  # id -> mcap.records.Schema
    channels: dict = field(default_factory=dict)  # id -> mcap.records.Channel
    chunks: list[_ChunkScan] = field(default_factory=list)


def _chunk_records(raw: bytes) -> Iterator[tuple[int, int, bytes]]:
    """(opcode, offset, content) of the records inside an uncompressed chunk."""
    o, n = 0, len(raw)
    while o + 9 <= n:
        op, ln = struct.unpack_from("<BQ", raw, o)
        if o + 9 + ln > n:
            raise BagError(f"chunk record at {o} overruns the chunk")
        yield op, o, raw[o + 9 : o + 9 + ln]
        o += 9 + ln


def _has_footer(path: Path, size: int) -> bool:
    """True if the file ends with a Footer record and the closing magic."""
    if size < 8 + 9 + 20 + 8:
        return False
    with open(path, "rb") as f:
        f.seek(size - 37)
        tail = f.read(37)
    return tail[-8:] == MCAP_MAGIC and tail[0] == 0x02 and struct.unpack_from("<Q", tail, 1)[0] == 20


def _scan_mcap(path: Path) -> _McapScan:
    """Walk the records of an MCAP file up to its end or its first torn/corrupt record."""
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Channel, Chunk, MessageIndex, Schema
    from mcap.stream_reader import get_chunk_data_stream

    size = path.stat().st_size
    scan = _McapScan(size=size, complete=False)
    with open(path, "rb") as f:
        if f.read(8) != MCAP_MAGIC:
            raise BagError(f"{path}: not an MCAP file (bad magic)")
        pos = 8
        while True:
            hdr = f.read(9)
            if len(hdr) < 9:
                break
            op, ln = struct.unpack("<BQ", hdr)
            if ln > size - pos - 9:
                break  # torn: the record's end is past the end of the file
            body = f.read(ln)
            if op == Opcode.DATA_END:
                scan.complete = _has_footer(path, size)  # a summary torn by a full disk is not complete
                break
            if op == Opcode.CHUNK:
                try:
                    ch = Chunk.read(ReadDataStream(BytesIO(body)))
                    stream, n = get_chunk_data_stream(ch, validate_crc=True)
                    raw = stream.read(n)
                    cs = _ChunkScan(pos, 9 + ln, ch.message_start_time, ch.message_end_time, ch.compression, len(ch.data),
                                    ch.uncompressed_size)
                    schemas, channels = {}, {}
                    for rop, roff, content in _chunk_records(raw):
                        if rop == Opcode.MESSAGE:
                            cid, _seq, log_time = struct.unpack_from("<HIQ", content, 0)
                            cs.msgs.setdefault(cid, []).append((log_time, roff))
                        elif rop == Opcode.SCHEMA:
                            sc = Schema.read(ReadDataStream(BytesIO(content)))
                            schemas[sc.id] = sc
                        elif rop == Opcode.CHANNEL:
                            c = Channel.read(ReadDataStream(BytesIO(content)))
                            channels[c.id] = c
                except Exception:
                    break  # a corrupt chunk ends the readable part
                scan.schemas.update(schemas)
                scan.channels.update(channels)
                scan.chunks.append(cs)
            elif op == Opcode.MESSAGE_INDEX and scan.chunks:
                mi = MessageIndex.read(ReadDataStream(BytesIO(body)))
                scan.chunks[-1].index_offsets[mi.channel_id] = pos
            elif op == Opcode.SCHEMA:
                sc = Schema.read(ReadDataStream(BytesIO(body)))
                scan.schemas[sc.id] = sc
            elif op == Opcode.CHANNEL:
                c = Channel.read(ReadDataStream(BytesIO(body)))
                scan.channels[c.id] = c
            pos += 9 + ln
            scan.good_end = pos
    return scan


@dataclass
class RepairResult:
    """What :func:`repair` did to one bag."""

    mcap: Path
    status: str  # "complete" (closed by its writer, untouched) or "repaired"
    messages: dict[str, int]  # per topic, readable after the repair
    chunks: int
    dropped_bytes: int  # torn tail removed (after the last complete record)
    metadata_written: bool

    @property
    def total(self) -> int:
        """Messages in the bag."""
        return sum(self.messages.values())


def _topic_counts(scan: _McapScan) -> dict[str, int]:
    counts: dict[str, int] = {}
    for ch in scan.chunks:
        for cid, msgs in ch.msgs.items():
            c = scan.channels.get(cid)
            if c is not None:
                counts[c.topic] = counts.get(c.topic, 0) + len(msgs)
    return counts


def _metadata(scan: _McapScan, mcap_name: str, custom_data: dict[str, str] | None) -> dict:
    """rosbag2 metadata (v9, as :meth:`BagWriter.close` writes it) of the scanned file."""
    from rosbags.rosbag2.metadata import parse_qos

    per_channel: dict[int, int] = {}
    for ch in scan.chunks:
        for cid, msgs in ch.msgs.items():
            per_channel[cid] = per_channel.get(cid, 0) + len(msgs)
    start = min((c.start_time for c in scan.chunks if c.msgs), default=0)
    end = max((c.end_time for c in scan.chunks if c.msgs), default=0)
    topics = []
    for cid, c in sorted(scan.channels.items()):
        sc = scan.schemas.get(c.schema_id)
        try:
            qos = qos_v9(parse_qos(c.metadata.get("offered_qos_profiles", "")))
        except Exception:
            qos = []
        topics.append((c.topic, sc.name if sc is not None else "", qos, per_channel.get(cid, 0)))
    return rosbag2_metadata(topics, start, end, mcap_name, custom_data)


def _summary_bytes(scan: _McapScan, base: int, metadata_text: str) -> bytes:
    """Everything after the last complete chunk: its message indexes (rebuilt), the rosbag2
    metadata record, DataEnd, the summary (schemas, channels, chunk indexes, metadata index,
    statistics), the summary offsets, the footer and the closing magic. ``base`` = file offset."""
    from mcap.data_stream import RecordBuilder
    from mcap.opcode import Opcode
    from mcap.records import ChunkIndex, DataEnd, Footer, MessageIndex, Metadata, MetadataIndex, Statistics, SummaryOffset

    b = RecordBuilder()
    last = scan.chunks[-1] if scan.chunks else None
    if last is not None:
        last.index_offsets = {}
        for cid, msgs in sorted(last.msgs.items()):
            last.index_offsets[cid] = base + b.count
            MessageIndex(channel_id=cid, records=list(msgs)).write(b)
    meta_start = base + b.count
    Metadata(name="rosbag2", metadata={"serialized_metadata": metadata_text}).write(b)
    meta_len = base + b.count - meta_start
    DataEnd(data_section_crc=0).write(b)

    summary_start = base + b.count
    groups: list[tuple[int, int, int]] = []

    def group(opcode: int, records: list) -> None:
        if not records:
            return
        g0 = base + b.count
        for r in records:
            r.write(b)
        groups.append((opcode, g0, base + b.count - g0))

    group(Opcode.SCHEMA, [scan.schemas[k] for k in sorted(scan.schemas)])
    group(Opcode.CHANNEL, [scan.channels[k] for k in sorted(scan.channels)])
    idx = []
    for i, ch in enumerate(scan.chunks):
        next_start = scan.chunks[i + 1].start if i + 1 < len(scan.chunks) else None
        index_end = next_start if next_start is not None else meta_start
        first_index = min(ch.index_offsets.values(), default=ch.start + ch.length)
        idx.append(ChunkIndex(message_start_time=ch.start_time, message_end_time=ch.end_time, chunk_start_offset=ch.start,
                              chunk_length=ch.length, message_index_offsets=dict(ch.index_offsets),
                              message_index_length=max(0, index_end - first_index) if ch.index_offsets else 0,
                              compression=ch.compression, compressed_size=ch.compressed_size,
                              uncompressed_size=ch.uncompressed_size))
    group(Opcode.CHUNK_INDEX, idx)
    group(Opcode.METADATA_INDEX, [MetadataIndex(offset=meta_start, length=meta_len, name="rosbag2")])
    per_channel: dict[int, int] = {}
    for ch in scan.chunks:
        for cid, msgs in ch.msgs.items():
            per_channel[cid] = per_channel.get(cid, 0) + len(msgs)
    with_msgs = [c for c in scan.chunks if c.msgs]
    group(Opcode.STATISTICS, [Statistics(
        message_count=sum(per_channel.values()), schema_count=len(scan.schemas), channel_count=len(scan.channels),
        attachment_count=0, metadata_count=1, chunk_count=len(scan.chunks),
        message_start_time=min((c.start_time for c in with_msgs), default=0),
        message_end_time=max((c.end_time for c in with_msgs), default=0), channel_message_counts=per_channel)])
    offsets_start = base + b.count
    for opcode, g0, glen in groups:
        SummaryOffset(group_opcode=opcode, group_start=g0, group_length=glen).write(b)
    Footer(summary_start=summary_start, summary_offset_start=offsets_start, summary_crc=0).write(b)
    b.write(MCAP_MAGIC)
    return b.end()


def repair(bag: str | Path, custom_data: dict[str, str] | None = None) -> list[RepairResult]:
    """Make a bag whose writer died (SIGKILL, full disk) readable by standard tools.

    For each .mcap of ``bag`` (a folder or one file) that its writer did not close: cut the
    file at the end of its last complete chunk (a torn tail is dropped), then append that
    chunk's message indexes, the rosbag2 metadata record, DataEnd, a summary (schemas,
    channels, chunk indexes, statistics) and the footer — in place, so only a few kB of free
    space are needed. Then write metadata.yaml if the folder has none. Every message of a
    complete chunk (everything the recorder flushed) is kept; a closed file is left as it is.
    ``custom_data`` goes into a new metadata.yaml. Raises BagError for a non-MCAP file,
    OSError when the file cannot be written.
    """
    p = Path(bag)
    if p.is_dir():
        release_space(p)  # a killed recorder's reserve: room for the summary
    results: list[RepairResult] = []
    scans: list[_McapScan] = []
    for f in mcap_files(p):
        scan = _scan_mcap(f)
        scans.append(scan)
        if scan.complete:
            results.append(RepairResult(f, "complete", _topic_counts(scan), len(scan.chunks), 0, False))
            continue
        cut = scan.chunks[-1].start + scan.chunks[-1].length if scan.chunks else _first_record_end(f)
        info = _metadata(scan, f.name, custom_data)["rosbag2_bagfile_information"]
        tail = _summary_bytes(scan, cut, _yaml(info))
        _write_tail(f, cut, tail)
        results.append(RepairResult(f, "repaired", _topic_counts(scan), len(scan.chunks), max(0, scan.size - scan.good_end), False))
    if p.is_dir() and len(results) == 1 and not has_metadata(p):
        write_metadata_yaml(p, _metadata(scans[0], results[0].mcap.name, custom_data))
        results[0].metadata_written = True
    return results


def _write_tail(path: Path, cut: int, tail: bytes) -> None:
    """Truncate ``path`` at ``cut`` and write ``tail`` there (unbuffered, fsynced). If there is
    no room for all of it, the file is left cut at ``cut`` (no torn tail) and OSError raised."""
    fd = os.open(path, os.O_RDWR)
    try:
        os.ftruncate(fd, cut)
        done = 0
        try:
            while done < len(tail):
                done += os.pwrite(fd, tail[done:], cut + done)
            os.fsync(fd)
        except OSError:
            os.ftruncate(fd, cut)
            raise
    finally:
        os.close(fd)


def _first_record_end(path: Path) -> int:
    """Offset after the magic and the Header record (a file with no complete chunk)."""
    with open(path, "rb") as f:
        head = f.read(17)
    if len(head) < 17 or head[:8] != MCAP_MAGIC:
        raise BagError(f"{path}: not an MCAP file")
    (ln,) = struct.unpack_from("<Q", head, 9)
    return 17 + ln


def main(argv: list[str] | None = None) -> int:
    """``python -m heli_bringup.bagio repair BAG``: repair a bag after its recorder died."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m heli_bringup.bagio", description="rosbag2 MCAP bag tools")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("repair", help="close a bag whose recorder was killed (summary, footer, metadata.yaml)")
    r.add_argument("bag")
    a = ap.parse_args(argv)
    try:
        for res in repair(a.bag):
            print(f"{res.mcap}: {res.status}, {res.total} messages in {res.chunks} chunks, {res.dropped_bytes} torn bytes dropped"
                  + (", metadata.yaml written" if res.metadata_written else ""))
    except (OSError, BagError) as e:
        print(f"repair: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


def finish_after_recorder(bag: str | Path) -> str:
    """After the recorder process ended (launch_rig calls this once it has stopped): if the
    recorder did not close the bag (SIGKILL, crash, full disk), repair it (:func:`repair`)
    so standard readers open it. Returns a one-line note for the log ('' if the bag was
    closed or does not exist); never raises."""
    p = Path(bag)
    if not mcap_files(p) or has_metadata(p):
        return ""
    try:
        res = repair(p)
    except (OSError, BagError) as e:
        return f"bag {p} was not closed by the recorder and could not be repaired ({e}); the review reads what it can"
    n = sum(r.total for r in res)
    dropped = sum(r.dropped_bytes for r in res)
    return f"bag {p} was not closed by the recorder: repaired ({n} messages kept, {dropped} torn bytes dropped)"
