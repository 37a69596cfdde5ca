"""What the recorder knows about the completeness of its bag — pure Python, no rclpy.

- :class:`SeqTracker`: DDS publication sequence numbers of one topic -> samples lost
  between the writers and the recorder (a writer numbers its samples 1, 2, 3, ...; a gap
  after the first sample the recorder got from a writer is a loss).
- :class:`Health`: per-topic counts (received, lost by sequence gaps, lost by DDS
  sample-lost events, writers seen at once, publishers of another type ignored), write
  failures; its :meth:`Health.level` is the recorder's /diagnostics level and its
  :meth:`Health.as_dict` the bag's health record.
- :class:`Sidecar`: that record as ``<bag>/recorder_health.json``, rewritten in place at
  every flush (pre-allocated, so it can still be written on a full disk); :func:`read`
  finds it again (or in metadata.yaml's custom_data) for the review.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

SIDECAR = "recorder_health.json"
CUSTOM_DATA_KEY = "heli_recorder_health"  # metadata.yaml custom_data key holding the same record
SIDECAR_BYTES = 65536  # pre-allocated size: updates overwrite it in place, no new blocks needed
FORMAT = 1

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels
GAP_WARN_S = 0.5  # wall s: a longer reception gap on a single-source topic is reported (WARN if nothing was lost)
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR"}


class SeqTracker:
    """Sample loss on one topic from the writers' publication sequence numbers.

    rclpy's message info has no writer id, so interleaved writers are told apart by their
    numbers: a sample continues the stream whose last number is the largest one below it;
    a number at or below every stream's last starts a new stream (a new writer, e.g. a
    restarted plant). Each stream's numbers are consecutive unless samples were lost, so
    the gaps summed over the streams count the lost samples. Only exact for a topic with one
    writer at a time (the caller suspends it with :meth:`reset` while several write).
    """

    def __init__(self, max_streams: int = 64) -> None:
        self.max_streams = max_streams
        self.streams: list[int] = []  # last sequence number of each writer seen
        self.lost = 0
        self.samples = 0

    def see(self, seq: int | None) -> int:
        """Account one sample's publication sequence number; return the samples it shows lost."""
        if seq is None or seq <= 0 or seq >= 2**63:
            return 0  # the rmw does not number samples
        self.samples += 1
        best = -1
        for i, last in enumerate(self.streams):
            if last < seq and (best < 0 or last > self.streams[best]):
                best = i
        if best < 0:
            self.streams.append(seq)
            if len(self.streams) > self.max_streams:
                self.streams.pop(0)
            return 0
        gap = seq - self.streams[best] - 1
        self.streams[best] = seq
        self.lost += gap
        return gap

    def reset(self) -> None:
        """Forget the streams (several writers at once, or the writers changed): the next
        sample starts a new baseline; the lost count is kept."""
        self.streams.clear()


def gap_is_loss(matched_writers: int) -> bool:
    """Whether a sequence gap on a single-writer topic counts as lost samples, given the
    writers matched when it is taken: not with several (their numbers interleave; a second
    source joining late starts past 1), yes with one and with none (a stalled recorder's last
    batch is often taken after its one writer has left)."""
    return matched_writers <= 1


@dataclass
class TopicHealth:
    """Counts of one recorded topic."""

    msgtype: str
    received: int = 0
    seq_lost: int = 0  # samples missing from the writers' sequence numbers
    dds_lost: int = 0  # samples DDS reported lost (sample-lost status)
    max_writers: int = 0  # most matched writers of the recorded type at once
    foreign: dict[str, int] = field(default_factory=dict)  # publishers of another type -> count (ignored)
    last_rx_ns: int = 0  # reception (wall ns) of the latest sample
    gap_s: float = 0.0  # the longest time between two receptions, wall s (a link cut, a stall)
    gap_at_ns: int = 0  # reception of the sample that ended it, wall ns
    gap_lost: int = 0  # samples lost in it
    long_gaps: int = 0  # reception gaps of at least the recorder's gap_warn_s

    def on_receive(self, t_ns: int, lost: int = 0, warn_s: float = GAP_WARN_S) -> None:
        """A sample received at ``t_ns`` (wall ns), ``lost`` samples missing before it; a gap of
        ``warn_s`` s or more counts in ``long_gaps``."""
        gap_s = (t_ns - self.last_rx_ns) * 1e-9 if self.last_rx_ns and t_ns > self.last_rx_ns else 0.0
        if gap_s >= warn_s:
            self.long_gaps += 1
        if gap_s > self.gap_s:
            self.gap_s, self.gap_at_ns, self.gap_lost = gap_s, t_ns, lost
        self.last_rx_ns = max(self.last_rx_ns, t_ns)

    @property
    def lost(self) -> int:
        """Samples known lost (the larger of the two detectors: they may see the same loss)."""
        return max(self.seq_lost, self.dds_lost)


class Health:
    """Everything the recorder reports about its bag's completeness."""

    def __init__(self, single_writer: set[str] | None = None) -> None:
        self.topics: dict[str, TopicHealth] = {}
        self.single_writer = set(single_writer or ())  # topics the contract gives exactly one source
        self.write_error = ""  # first failure writing the bag (disk full, ...): recording stopped
        self.planned_duration_s = 0.0
        self.closed = False
        self.flushed: dict[str, int] = {}  # messages per topic on disk at the last flush
        self.flushed_offset = 0  # bytes of the .mcap at the last flush
        self.gap_warn_s = GAP_WARN_S
        self.node = "recorder"  # the recorder's node name (a split graph's half: recorder_rig / recorder_station)

    def topic(self, name: str, msgtype: str) -> TopicHealth:
        """The record of ``name`` (created on first use)."""
        th = self.topics.get(name)
        if th is None:
            th = self.topics[name] = TopicHealth(msgtype)
        return th

    @property
    def lost_total(self) -> int:
        """Samples known lost over all topics."""
        return sum(t.lost for t in self.topics.values())

    def longest_gap(self) -> dict[str, Any] | None:
        """The longest reception gap of a single-source topic: {topic, s, at_ns, lost}; None before two samples."""
        cand = [(t.gap_s, n, t) for n, t in self.topics.items() if n in self.single_writer and t.gap_s > 0]
        if not cand:
            return None
        s_, n, t = max(cand, key=lambda c: (c[0], c[1]))
        return {"topic": n, "s": round(s_, 4), "at_ns": t.gap_at_ns, "lost": t.gap_lost, "count": t.long_gaps}

    def multi_source(self) -> dict[str, int]:
        """Single-source topics (DESIGN.md: one sensor source) that had several writers at once."""
        return {n: t.max_writers for n, t in self.topics.items() if n in self.single_writer and t.max_writers > 1}

    def problems(self) -> list[tuple[int, str]]:
        """(level, one-line reason) of everything not OK, worst first."""
        out: list[tuple[int, str]] = []
        if self.write_error:
            out.append((ERROR, f"bag write failed, recording stopped: {self.write_error}"))
        lost = {n: t.lost for n, t in self.topics.items() if t.lost}
        gap = self.longest_gap()
        if lost:
            detail = ", ".join(f"{n} {k}" for n, k in sorted(lost.items()))
            out.append((ERROR, f"{sum(lost.values())} samples lost before the bag: {detail}"
                        + (f"; {gap_text(gap)}" if gap and gap["s"] >= self.gap_warn_s else "")))
        elif gap and gap["s"] >= self.gap_warn_s:
            out.append((WARN, f"{gap_text(gap)} (nothing lost: the writers resent it)"))
        multi = self.multi_source()
        if multi:
            out.append((ERROR, "several writers on a single-source topic (another graph in this ROS domain?): "
                        + ", ".join(f"{n} {k}" for n, k in sorted(multi.items()))))
        foreign = {n: t.foreign for n, t in self.topics.items() if t.foreign}
        if foreign:
            out.append((WARN, "publishers of another type ignored: " + "; ".join(
                f"{n} ({', '.join(f'{k} x{v}' for k, v in sorted(f.items()))})" for n, f in sorted(foreign.items()))))
        return out

    def level(self) -> int:
        """OK / WARN / ERROR (0 / 1 / 2) from :meth:`problems`."""
        return max((lv for lv, _ in self.problems()), default=OK)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready record (the sidecar, metadata custom_data)."""
        probs = self.problems()
        return {
            "format": FORMAT,
            "level": LEVEL_NAMES[max((lv for lv, _ in probs), default=OK)],
            "problems": [r for _, r in probs],
            "node": self.node,
            "lost_total": self.lost_total,
            "longest_gap": self.longest_gap(),
            "write_error": self.write_error,
            "planned_duration_s": self.planned_duration_s,
            "closed": self.closed,
            "flushed_offset": self.flushed_offset,
            "flushed": dict(sorted(self.flushed.items())),
            "topics": {n: {"type": t.msgtype, "received": t.received, "lost": t.lost, "seq_lost": t.seq_lost,
                           "dds_lost": t.dds_lost, "max_writers": t.max_writers, "foreign_publishers": dict(t.foreign),
                           "gap_s": round(t.gap_s, 4), "gap_lost": t.gap_lost, "long_gaps": t.long_gaps}
                       for n, t in sorted(self.topics.items())},
        }


RECORDER_HARDWARE_ID = "recorder"  # hardware_id of every recorder's /diagnostics status


def status_name(node: str) -> str:
    """The recorder's /diagnostics status name: ``heli rig recorder`` for the single-host graph's
    ``recorder``, ``heli rig recorder_station`` / ``heli rig recorder_rig`` for a split graph's halves."""
    return f"heli rig {node}"


def foreign_recorder(name: str, hardware_id: str, own_node: str | None) -> bool:
    """Is a /diagnostics status that of another recorder than ``own_node`` (None: this half has none)?
    A bag's completeness is its own recorder's: another recorder's loss (the station's, watching the
    rig over the link) is not this run's ERROR."""
    return hardware_id == RECORDER_HARDWARE_ID and (own_node is None or name != status_name(own_node))


def gap_text(gap: dict[str, Any]) -> str:
    """One line naming a reception gap and its length."""
    lost = f", {gap['lost']} samples lost in it" if gap.get("lost") else ""
    more = f"; {gap['count']} gaps of that topic >= the warning length" if gap.get("count", 0) > 1 else ""
    return f"reception gap of {gap['s']:.2f} s on {gap['topic']} (ended {gap['at_ns'] / 1e9:.3f} s wall){lost}{more}"


class Sidecar:
    """``<bag>/recorder_health.json``: the health record, overwritten in place.

    The file is created at full size (``SIDECAR_BYTES``, JSON then spaces) when recording
    starts, so later updates need no new disk blocks and still succeed on a full disk; each
    update is one ``pwrite`` at offset 0. :func:`read` parses the first JSON value, so a
    shorter record over a longer one's tail still reads."""

    def __init__(self, bag: str | Path, size: int = SIDECAR_BYTES) -> None:
        self.path = Path(bag) / SIDECAR
        self.size = size
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        os.pwrite(self._fd, b" " * size, 0)

    def write(self, record: dict[str, Any]) -> None:
        """Overwrite the record (raises OSError if even that fails)."""
        data = json.dumps(record, separators=(",", ":")).encode()
        os.pwrite(self._fd, data + b" " * max(self.size - len(data), 1), 0)

    def sync(self) -> None:
        """fsync the record."""
        os.fsync(self._fd)

    def close(self) -> None:
        """Close the file."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def read(bag: str | Path) -> dict[str, Any] | None:
    """The recorder's health record of a bag folder: the sidecar, else metadata.yaml's
    custom_data; None if the bag has neither (an older or foreign bag)."""
    p = Path(bag)
    side = p / SIDECAR if p.is_dir() else p.parent / SIDECAR
    try:
        text = side.read_text(errors="replace").lstrip()
        if text:
            rec, _ = json.JSONDecoder().raw_decode(text)
            if isinstance(rec, dict):
                return rec
    except (OSError, ValueError):
        pass
    meta = p / "metadata.yaml"
    if meta.exists():
        import yaml

        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            raw = (info.get("custom_data") or {}).get(CUSTOM_DATA_KEY)
            if raw:
                rec = json.loads(raw)
                return rec if isinstance(rec, dict) else None
        except (OSError, ValueError, KeyError, TypeError, yaml.YAMLError):
            return None
    return None
