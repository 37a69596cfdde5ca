"""Link-cut fail-safe trials with the controller on the station (issue 25), for
tests/test_two_hosts.py and bench/bench_two_hosts.py. Real processes in the two namespaces of
tests/twohost.py:

- rig: firmware_emulator on a pty (the thesis Arduino: sensor lines at 50 Hz, every command line
  it reads logged with its time), ``launch_rig --part rig --split interface --hardware`` (the
  interface alone) and tests/procs/failsafe_probe.py (the operator: ~/clear_failsafe);
- station: ``launch_rig --part station --split interface --hardware`` (estimator, controller,
  recorder_station).

A trial: the outputs live (the ESC running, commands driving the servos), the rig's veth down for
``cut_s``, up again; then wait until the interface gets valid commands again and ignores them
(``ignored_while_latched`` grows), check that the wire stayed neutral, ``~/clear_failsafe``, and
wait for live lines again.

Clock: every time here is the one kernel's CLOCK_REALTIME (namespaces share the clocks). The
latency is measured on the emulator's own command log (each line stamped by ``time.time()`` as
the emulator reads it from the pty): from the last live (non-neutral) line, which is the last
command the interface passed on, to the first neutral line after it, which is the fail-safe on
the wire. Both stamps come from one process, so the figure has no cross-process clock in it; the
cut's moment (this process, the same clock) only finds the trial in the log.
"""

from __future__ import annotations

import csv
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import twohost

from harness import Proc, executable, wait_for

NEUTRAL = "00.0050.0050.0050.0050.00"  # the interface's fail-safe line (ESC idle, servos centred; DEFAULT_WIRE_ORDER)
RUN_ESC = "50.00"  # the ESC field at esc.run_throttle 0.5: armed and ramped
PROBE = Path(__file__).parent / "procs" / "failsafe_probe.py"
FAILSAFE_BUDGET_MS = 120.0  # issue 25: p99 of the fail-safe latency


@dataclass
class Trial:
    cut_s: float
    latency_ms: float | None  # last live line -> first neutral line (emulator's log)
    live_while_latched: int  # live lines between the fail-safe and the clear: resumptions without ~/clear_failsafe
    ignored_after_up: int  # valid commands the latched interface ignored after the link came back
    resumed_after_clear: bool  # live lines again after ~/clear_failsafe
    clear_message: str = ""


@dataclass
class HardwareSplit:
    """The running graph: processes and where they log."""

    th: twohost.TwoHosts
    out: Path
    emulator: Proc
    rig: Proc
    station: Proc
    probe: Proc
    trials: list[Trial] = field(default_factory=list)
    retrips: int = 0  # fail-safe trips outside the trials' cuts (host CPU stalls), cleared by wait_live

    @property
    def cmd_log(self) -> Path:
        return self.out / "emulator_commands.csv"


def start(th: twohost.TwoHosts, out: Path, duration_s: float = 3600.0) -> HardwareSplit:
    """Start the emulator, both halves and the probe; return once the outputs are live."""
    out.mkdir(parents=True, exist_ok=True)
    link = out / "tty"
    emu = th.start(th.rig, "emulator", [executable("heli_interface", "firmware_emulator"), "--link", link,
                                        "--log-commands", out / "emulator_commands.csv"])
    wait_for(lambda: link.exists() or not emu.alive(), 30, "the emulator's pty")
    exe = executable("heli_bringup", "launch_rig")
    common = ["--split", "interface", "--hardware", "--duration", str(duration_s), "--cpu-latency-us", "-1", "--on-error", "report"]
    rig = th.start(th.rig, "launch_rig", [exe, "--part", "rig", *common, "--link", link, "--out", out / "rig",
                                          "--set", "interface:esc.arm_s:=0.1", "--set", "interface:esc.ramp_per_s:=5.0",
                                          "--set", "interface:diagnostics_period:=0.2"])
    station = th.start(th.station, "launch_rig", [exe, "--part", "station", *common, "--out", out / "station"])
    probe = th.start(th.rig, "failsafe_probe", [sys.executable, PROBE])
    hs = HardwareSplit(th, out, emu, rig, station, probe)
    wait_live(hs, 0.0, 120.0)
    return hs


def command_lines(path: Path) -> list[tuple[float, str]]:
    """(wall s, line) of every valid command line the emulator read."""
    out = []
    try:
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                try:
                    if r["status"] == "ok":
                        out.append((float(r["wall_time"]), r["line"]))
                except (KeyError, TypeError, ValueError):
                    continue
    except FileNotFoundError:
        pass
    return out


def probe_states(hs: HardwareSplit) -> list[tuple[float, str, int, str]]:
    """(wall s, state, ignored_while_latched, esc_state) of each fail-safe status the probe saw."""
    out = []
    for ln in hs.probe.log().splitlines():
        p = ln.split()
        if len(p) == 6 and p[0] == "fs":
            try:
                out.append((int(p[1]) / 1e9, p[2], int(p[4]), p[5]))
            except ValueError:
                continue
    return out


def wait_live(hs: HardwareSplit, after: float, timeout: float = 30.0) -> float:
    """Until the ESC runs and 0.3 s of live lines came after wall time ``after``; -> the first one's time.
    A fail-safe that trips meanwhile (a host CPU stall of the loaded machine starves the loop for
    > 100 ms, at start-up or while the ESC re-arms) is cleared again, as the operator would, and
    counted in ``hs.retrips``; the trials' own latch (before their clear) is never touched here."""
    def live() -> float | None:
        lines = [(t, ln) for t, ln in command_lines(hs.cmd_log) if t > after]
        run = [t for t, ln in lines if ln.startswith(RUN_ESC) and ln != NEUTRAL]
        if not run or any(ln == NEUTRAL for t, ln in lines if t > run[0]):
            return None
        return run[0] if run[-1] - run[0] >= 0.3 else None

    deadline = time.monotonic() + timeout
    while True:
        for p in (hs.rig, hs.station, hs.emulator):
            assert p.alive(), p.log()[-3000:]
        t = live()
        if t is not None:
            return t
        st = probe_states(hs)
        if st and st[-1][1] == "tripped" and st[-1][0] > after + 0.25:  # not a status sent before the clear
            hs.retrips += 1
            _clear(hs)
            after = time.time()
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for live outputs with the ESC running "
                                 "(emulator's command log)")
        time.sleep(0.05)


def _clear(hs: HardwareSplit, timeout: float = 10.0) -> str:
    n = hs.probe.log().count("\nclear ")
    hs.probe.signal(signal.SIGUSR1)
    line = wait_for(lambda: [ln for ln in hs.probe.log().splitlines() if ln.startswith("clear ")][n:], timeout,
                    "~/clear_failsafe's answer")[0]
    return line.split(" ", 3)[3] if line.split()[2] == "True" else f"REFUSED: {line}"


def trial(hs: HardwareSplit, cut_s: float) -> Trial:
    """One link cut of ``cut_s`` s (module docstring)."""
    th = hs.th
    t_cut = time.time()
    th.link_down(th.rig)
    try:
        time.sleep(cut_s)  # the fault's length, not a wait for something
    finally:
        th.link_up(th.rig)
    t_up = time.time()
    ignored0 = max((ig for t, _, ig, _ in probe_states(hs) if t < t_cut), default=0)
    # the station's commands reach the latched interface again (fresh stamps: counted as ignored)
    wait_for(lambda: any(t > t_up and ig > ignored0 for t, _, ig, _ in probe_states(hs)), 30,
             "commands ignored by the latched interface after the link came back", poll=0.05)
    t_clear = time.time()
    msg = _clear(hs)
    resumed = True
    try:
        wait_live(hs, time.time(), 30.0)
    except AssertionError:
        resumed = False
    lines = command_lines(hs.cmd_log)
    first_neutral = next((k for k, (t, ln) in enumerate(lines) if t > t_cut and ln == NEUTRAL), None)
    latency = None
    live_latched = 0
    if first_neutral is not None and first_neutral > 0:
        last_live = max(k for k in range(first_neutral) if lines[k][1] != NEUTRAL)
        latency = (lines[first_neutral][0] - lines[last_live][0]) * 1e3
        live_latched = sum(1 for t, ln in lines[first_neutral:] if t < t_clear and ln != NEUTRAL)
    ignored = max((ig for t, _, ig, _ in probe_states(hs) if t < t_clear), default=0) - ignored0
    tr = Trial(cut_s, latency, live_latched, ignored, resumed, msg)
    hs.trials.append(tr)
    return tr


def stop(hs: HardwareSplit, timeout: float = 60.0) -> tuple[int, int]:
    """SIGINT the station half (the controller stops first), then the rig half; their exit codes."""
    hs.station.signal(signal.SIGINT)
    rc_station = hs.station.wait(timeout)
    hs.rig.signal(signal.SIGINT)
    return rc_station, hs.rig.wait(timeout)


def station_gap(hs: HardwareSplit, topic: str = "") -> dict | None:
    """The station recorder's longest reception gap (its health record, after the stop), or with
    ``topic`` that topic's record (``gap_s``, ``long_gaps``: the gaps >= 0.5 s)."""
    from heli_bringup import recorder_health

    rec = recorder_health.read(hs.out / "station" / "bag")
    if rec is None:
        return None
    return (rec.get("topics") or {}).get(topic) if topic else rec.get("longest_gap")


def p99(x: list[float]) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(x, float), 99)) if x else float("nan")
