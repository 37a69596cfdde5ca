"""interface_node on an independent pty (:mod:`faults.interface_pty`) with a controller in the
test process: the pieces shared by tests/faults/test_faults_interface_*.py and
bench/bench_failsafe.py."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

from diagnostic_msgs.msg import DiagnosticArray
from faults.interface_pty import NEUTRAL, PtyDevice, Streamer
from sensor_msgs.msg import Imu, JointState

from harness import Procs, RosProbe, wait_for
from heli_msgs_py import topics
from heli_msgs_py.convert import command_msg
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.timeutil import stamp_to_ns

U_LIVE = (0.1, 0.2, -0.3, 0.05)
# U_LIVE through the default servo travel (centre 90 deg, 40 deg per unit): 94, 98, 78, 92 deg
SERVO_LIVE = "52.2254.4443.3351.11"
CLEAR = f"{topics.NAMESPACE}/{topics.INTERFACE_NODE}/clear_failsafe"
NODE = f"{topics.NAMESPACE}/{topics.INTERFACE_NODE}"
OK, WARN, ERROR = 0, 1, 2


def is_live(line: str) -> bool:
    """A command line with the servos at U_LIVE (any ESC value)."""
    return len(line) == 25 and line[5:] == SERVO_LIVE


def esc_percent(line: str) -> float:
    """The ESC field of a line (default wire order: ESC first)."""
    return float(line[:5])


def start_interface(procs: Procs, link: Path, *params: str, name: str = "interface_node") -> Any:
    """interface_node on ``link`` with fast /diagnostics; ``params`` are extra ``key:=value``."""
    args = ["-p", f"serial.port:={link}", "-p", "diagnostics_period_s:=0.2"]
    for p in params:
        args += ["-p", p]
    return procs.node("heli_interface", "interface_node", *args, name=name)


class EchoController:
    """Answers every imu/data_raw sample with actuator_cmd stamped with the sample stamp (like pid_node)."""

    def __init__(self, probe: RosProbe, u: tuple[float, ...] = U_LIVE) -> None:
        self.u = u
        self.send = True
        self.sent = 0
        self.samples = 0
        self.latest_stamp: int | None = None
        self.last_sent_ns = 0
        self.extra: list[Callable[[int], JointState]] = []  # injected commands, built from the sample stamp
        self.pub = probe.publisher(JointState, topics.ACTUATOR_CMD)
        probe.node.create_subscription(Imu, topics.IMU_RAW, self._on_imu, 10)

    def inject(self, make: Callable[[int], JointState]) -> None:
        """Publish ``make(sample stamp)`` with the next answer (same thread, same publisher)."""
        self.extra.append(make)

    def _on_imu(self, m: Imu) -> None:
        stamp = stamp_to_ns(m.header.stamp)
        self.latest_stamp = stamp
        self.samples += 1
        while self.extra:
            self.pub.publish(self.extra.pop(0)(stamp))
        if self.send:
            self.pub.publish(command_msg(stamp, self.u))
            self.sent += 1
            self.last_sent_ns = time.monotonic_ns()


class Diags:
    """The node's /diagnostics as seen by the probe."""

    def __init__(self, probe: RosProbe) -> None:
        self.probe = probe
        self.msgs = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)

    def latest(self, suffix: str) -> tuple[int, str, dict[str, str]] | None:
        """(level, message, values) of the newest status whose name ends with ``suffix``."""
        with self.probe.lock:
            msgs = list(self.msgs[-20:])
        for arr in reversed(msgs):
            for st in arr.status:
                if st.name.endswith(suffix):
                    lvl = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
                    return lvl, st.message, values_of(st)
        return None

    def wait(self, suffix: str, pred: Any, timeout: float, what: str) -> tuple[int, str, dict[str, str]]:
        """Wait for a status that satisfies ``pred(level, message, values)``."""
        return wait_for(lambda: (s := self.latest(suffix)) is not None and pred(*s) and s, timeout, what)

    def clear_if_tripped(self, probe: RosProbe, seen: dict[str, int]) -> None:
        """A legitimate trip while the test wants live outputs (this loaded shared machine can
        delay a command by more than N periods): clear it so the test goes on."""
        s = self.latest(": fail-safe")
        if s and s[2].get("state") == "tripped" and int(s[2]["trips"]) > seen.get("trips", 0):
            seen["trips"] = int(s[2]["trips"])
            from std_srvs.srv import Trigger

            probe.call(Trigger, CLEAR, Trigger.Request())


def go_live(dev: PtyDevice, diags: Diags, probe: RosProbe, after: int = 0, esc_at_least: float = -1.0, timeout: float = 30.0) -> int:
    """Wait until the wire carries live lines (index >= ``after``) with the ESC at >= ``esc_at_least``
    percent; return the index of the first live line. Clears a legitimate trip on the way."""
    seen: dict[str, int] = {}

    def cond() -> int | None:
        lines = dev.lines()
        first = next((i for i in range(after, len(lines)) if is_live(lines[i][1])), None)
        if first is not None and is_live(lines[-1][1]) and esc_percent(lines[-1][1]) >= esc_at_least:
            return first + 1  # +1: index 0 is a valid answer
        diags.clear_if_tripped(probe, seen)
        return None

    return wait_for(cond, timeout, f"live command lines (ESC >= {esc_at_least} %)") - 1


def first_neutral_after(dev: PtyDevice, t_ns: int) -> tuple[int, str] | None:
    """The first neutral line that arrived after ``t_ns``."""
    return next(((t, ln) for t, ln in dev.lines() if t > t_ns and ln == NEUTRAL), None)


class PtyRig(NamedTuple):
    """What :func:`interface_on_pty` starts: the pty's link path, the device and its streamer, the
    /diagnostics view, the echo controller and the interface_node process."""

    link: Path
    dev: PtyDevice
    st: Streamer
    diags: Diags
    ctl: EchoController
    node: Any


@contextmanager
def interface_on_pty(procs: Procs, probe: RosProbe, tmp_path: Path, *params: str, period_s: float = 0.02) -> Iterator[PtyRig]:
    """interface_node (``params``: extra ``key:=value``) on a new pty streaming a valid sample every
    ``period_s`` s, with the echo controller answering; the streamer and the pty stop on the way out."""
    link = tmp_path / "tty"
    dev = PtyDevice(link)
    st = Streamer(dev, period_s)
    try:
        diags = Diags(probe)
        ctl = EchoController(probe)
        yield PtyRig(link, dev, st, diags, ctl, start_interface(procs, link, *params))
    finally:
        st.stop()
        dev.close()
