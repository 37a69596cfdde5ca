"""Helpers of the recorder's node and fault tests: start a recorder process, read its
/diagnostics, start independent publishers (tests/procs/stream_pub.py), read a bag back."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray

from heli_bringup import bagio
from heli_bringup import recorder_health as H
from heli_msgs_py.diagnostics import values_of

PROCS = Path(__file__).resolve().parent / "procs"
STREAM_PUB = PROCS / "stream_pub.py"
IMU = "/heli/imu/data_raw"
NS_PER_SAMPLE = 20_000_000


def start_recorder(procs, bag: Path, *params: str, wrap: list[str] | None = None):
    """The recorder on ``bag`` with fast flushes and diagnostics (+ ``name:=value`` params);
    ``wrap``: a command prefix (e.g. a shell that sets a ulimit, then ``exec``)."""
    args = ["-p", f"output:={bag}", "-p", "flush_period:=0.2", "-p", "diagnostics_period:=0.2"]
    for p in params:
        args += ["-p", p]
    if wrap:
        from harness import executable

        return procs.start("recorder", [*wrap, executable("heli_bringup", "recorder"), "--ros-args", *args])
    return procs.node("heli_bringup", "recorder", *args)


def stream(procs, name: str, *args: str):
    """tests/procs/stream_pub.py as its own process."""
    return procs.python(name, STREAM_PUB, "--name", name, *args)


class RecorderDiag:
    """The recorder's /diagnostics as the probe receives them."""

    def __init__(self, probe) -> None:
        self.probe = probe
        self.arrays = probe.collect(DiagnosticArray, "/diagnostics")

    def statuses(self) -> list[Any]:
        """Every recorder status so far, oldest first."""
        with self.probe.lock:
            arrays = list(self.arrays)
        return [st for arr in arrays for st in arr.status if st.hardware_id == "recorder"]

    def latest(self) -> Any | None:
        """The newest recorder status (None before the first)."""
        s = self.statuses()
        return s[-1] if s else None

    def counts(self) -> dict[str, int]:
        """Messages per topic in the latest status."""
        st = self.latest()
        if st is None:
            return {}
        return {k[len("count "):]: int(v) for k, v in values_of(st).items() if k.startswith("count ")}


def level(st) -> int:
    """DiagnosticStatus level as an int."""
    lv = st.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


def stamps(bag: Path, topic: str = IMU) -> list[int]:
    """header.stamp (ns) of every message of ``topic`` in the bag, in file order."""
    return [bagio.header_stamp_ns(d) for t, _ty, _log, _pub, d in bagio.iter_raw(bag, [topic]) if t == topic]


def health(bag: Path) -> dict[str, Any]:
    """The bag's health record (recorder_health.read); fails the test if there is none."""
    rec = H.read(bag)
    assert rec is not None, f"no recorder health record in {bag}"
    return rec


def child_pid(parent: int, exe: str) -> int | None:
    """pid of the child of ``parent`` whose command line runs ``.../exe`` (from /proc), or None."""
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            argv = (d / "cmdline").read_bytes().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        if ppid == parent and any(a.endswith(f"/{exe}".encode()) for a in argv):
            return int(d.name)
    return None
