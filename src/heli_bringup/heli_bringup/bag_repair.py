"""Repair of a rosbag2 MCAP bag whose writer died (SIGKILL, full disk) — no rclpy.

    repair(bag)                  # cut a torn tail, append indexes, summary, footer; metadata.yaml
    finish_after_recorder(bag)   # launch_rig, after the recorder stopped: repair if not closed
    python -m heli_bringup.bagio repair BAG

The file is walked record by record (:func:`_scan_mcap`); the summary is built with the ``mcap``
record classes and the metadata as heli_bringup.bagio writes it, so make_reader, mcap-ros2-support
and rosbags then read exactly the flushed messages.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

from heli_bringup.bagio import (
    MCAP_MAGIC,
    BagError,
    has_footer,
    has_metadata,
    mcap_files,
    qos_v9,
    release_space,
    rosbag2_metadata,
    write_metadata_yaml,
    yaml_text,
)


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
                scan.complete = has_footer(path, size)  # a summary torn by a full disk is not complete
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
        tail = _summary_bytes(scan, cut, yaml_text(info))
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


if __name__ == "__main__":
    raise SystemExit(main())
