"""The review's first stage: a rosbag2 MCAP bag decoded into per-topic series (no rclpy).

    run = load(bag)                      # Run: series, counts, /diagnostics, health record
    status_value(run, "estimator.type")  # a value the nodes published in /diagnostics

Reads a closed bag, or one without metadata.yaml after a SIGKILL (the .mcap alone); messages
are decoded with the rosbags typestore (heli_bringup.bagio). Stamps and send times in ns.
"""

from __future__ import annotations

import math
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from heli_bringup import bagio, recorder_health
from heli_msgs_py import topics as T
from heli_msgs_py.quaternion import to_euler_zyx

A = T.absolute

@dataclass
class Series:
    """One topic's samples: header stamps (ns), send times (ns, DDS source timestamp =
    MCAP publish_time, wall clock), values (N, k)."""

    stamp: list[int] = field(default_factory=list)
    log: list[int] = field(default_factory=list)
    values: list[list[float]] = field(default_factory=list)
    names: list[str] = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(stamp ns int64, log ns int64, values float (N, k))."""
        v = np.asarray(self.values, dtype=float) if self.values else np.zeros((0, max(len(self.names), 1)))
        return np.asarray(self.stamp, dtype=np.int64), np.asarray(self.log, dtype=np.int64), v

    def __len__(self) -> int:
        return len(self.stamp)


@dataclass
class Run:
    """Everything the review needs from a bag."""

    bag: Path
    series: dict[str, Series] = field(default_factory=lambda: defaultdict(Series))
    counts: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    diagnostics: list[tuple[int, list[dict[str, Any]]]] = field(default_factory=list)
    clock_ns: list[int] = field(default_factory=list)
    closed: bool = True
    nonfinite: dict[str, int] = field(default_factory=lambda: defaultdict(int))  # samples with NaN/inf, left out
    health: dict[str, Any] | None = None  # the recorder's health record (recorder_health.read)
    read_error: str = ""  # why the bag could not be read (from its start)


def _stamp(h) -> int:
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)


def _vec(v) -> list[float]:
    return [float(v.x), float(v.y), float(v.z)]


def _total_messages(bag: Path) -> int | None:
    if not bagio.has_metadata(bag):
        return None
    import yaml

    meta = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())
    return int(meta["rosbag2_bagfile_information"]["message_count"])


SKIP = {A(T.MAG), A(T.IMU_DATA)}  # not needed by the report


def load(bag: str | Path, progress: bool | None = None, topics: list[str] | None = None) -> Run:
    """Decode the bag's messages (of ``topics``, default all) into per-topic series (tqdm bar on long bags)."""
    from tqdm import tqdm

    bag = Path(bag)
    run = Run(bag=bag, closed=bagio.has_metadata(bag), health=recorder_health.read(bag))
    try:
        total = _total_messages(bag)
    except Exception as e:  # a broken metadata.yaml: read the .mcap alone
        run.read_error = f"metadata.yaml unreadable: {e}"
        total = None
    files = bagio.mcap_files(bag)
    if not files:
        run.read_error = f"no .mcap file in {bag}"
        return run
    try:
        if files[0].stat().st_size < 8 or files[0].read_bytes()[:8] != bagio.MCAP_MAGIC:
            run.read_error = f"{files[0]} is not an MCAP file"
            return run
    except OSError as e:
        run.read_error = str(e)
        return run
    if progress is None:
        progress = sys.stderr.isatty() and (total is None or total > 20_000)
    bar = tqdm(total=total, unit="msg", desc="review", disable=not progress, file=sys.stderr)
    for topic, msgtype, log_ns, pub_ns, data in bagio.iter_raw(bag, topics):
        bar.update(1)
        run.counts[topic] += 1
        if topic in SKIP:
            continue
        try:
            m = bagio.deserialize(data, msgtype)
        except Exception:  # a message that does not decode is counted, not fatal
            run.counts["<undecodable>"] += 1
            continue
        s = run.series[topic]
        if msgtype == "rosgraph_msgs/msg/Clock":
            run.clock_ns.append(int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec))
            continue
        if msgtype == "diagnostic_msgs/msg/DiagnosticArray":
            run.diagnostics.append(
                (log_ns, [{"name": st.name, "hardware_id": st.hardware_id, "level": int(st.level), "message": st.message,
                           "values": {kv.key: kv.value for kv in st.values}} for st in m.status])
            )
            continue
        if msgtype == "sensor_msgs/msg/Imu":
            vals = _vec(m.angular_velocity) + _vec(m.linear_acceleration)
        elif msgtype == "geometry_msgs/msg/QuaternionStamped":
            q = m.quaternion
            vals = [float(q.w), float(q.x), float(q.y), float(q.z)]
        elif msgtype == "geometry_msgs/msg/Vector3Stamped":
            vals = _vec(m.vector)
        elif msgtype == "sensor_msgs/msg/JointState":
            names = list(m.name)
            if not s.names:
                s.names = names
            if names != s.names:  # reorder to the first message's order; skip foreign layouts
                if set(names) != set(s.names):
                    continue
                pos = dict(zip(names, m.position, strict=False))
                vals = [float(pos[n]) for n in s.names]
            else:
                vals = [float(x) for x in m.position]
            if len(vals) != len(s.names):
                continue
        else:
            continue
        if not all(math.isfinite(x) for x in vals):
            run.nonfinite[topic] += 1  # counted (the review fails), left out of the figures
            continue
        s.stamp.append(_stamp(m.header))
        s.log.append(int(pub_ns or log_ns))  # send time; reception time if the bag has none
        s.values.append(vals)
    bar.close()
    return run



def seconds(stamp_ns: np.ndarray) -> np.ndarray:
    """ns stamps -> s (float)."""
    return np.asarray(stamp_ns, dtype=np.int64) * 1e-9


def truth_rpy(run: Run) -> tuple[np.ndarray, np.ndarray] | None:
    """(stamps ns, rpy rad (N,3)) of ground_truth, or None."""
    s = run.series.get(A(T.GROUND_TRUTH))
    if not s or not len(s):
        return None
    st, _, q = s.arrays()
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return st, to_euler_zyx(q, check=False)


def status_value(run: Run, key: str) -> str | None:
    """The first /diagnostics value named ``key`` (any node), or None."""
    for _log, statuses in run.diagnostics:
        for st in statuses:
            if key in st["values"]:
                return str(st["values"][key])
    return None


def estimator_type(run: Run) -> str | None:
    """The estimator node's ``estimator.type`` (eskf, cekf, ...) from its /diagnostics, or None
    (the 'cekf' rows of the report are that node's attitude, whatever filter it ran)."""
    return status_value(run, "estimator.type")
