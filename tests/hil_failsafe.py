"""The board-side fail-safe measured on the PWM pins of the rig's firmware in simavr (hil_node's
log_dir: rx.csv, pulses.csv, board.csv), for tests/test_heli_model_sim_hil.py and
bench/bench_hil.py. All times are AVR time (cycles / 16 MHz). No ROS.

A trial: the host arms the board, drives it with valid, non-neutral commands (servos off centre,
ESC above idle), then a trigger (interface_node SIGKILLed, the pty closed, a host that sends only
garbage). Measured from the last valid command line queued for the board before the trigger to
the rising edge of the first pulse, per channel, from which on every pulse is safe (servos
1500 us, ESC 1000 us) up to the next re-arm line; the latency is the largest over the channels.
The last valid command is the last valid line queued before the board reported itself latched
(a SIGKILLed host's last lines may reach the board after the moment the trigger was pulled). A
trial whose commands before the trigger had a gap above the board's timeout (a host CPU stall:
the board latched before the trigger) is flagged ``host_stall`` and reported apart.
"""

from __future__ import annotations

import ast
import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

F_CPU = 16_000_000
SAFE_US = (1000.0, 1500.0, 1500.0, 1500.0, 1500.0)  # esc, 4 servos (DEFAULT_WIRE_ORDER)
SAFE_TOL_US = 2.0
BOARD_TIMEOUT_S = 0.1  # CMD_TIMEOUT_TICKS = 5 ticks of 20 ms (firmware/src/config.h)


@dataclass
class Logs:
    rx: list[tuple[int, str, str, float]]  # (cycle queued, status, line, wall time s)
    pulses: np.ndarray  # (N, 3): channel, rise cycle, width us
    board: list[tuple[int, str]]  # (cycle, '#' line)


def read_logs(d: Path) -> Logs:
    """hil_node's log_dir (written while it runs; partial last lines are skipped)."""
    rx = []
    with open(d / "rx.csv", newline="") as f:
        for r in csv.DictReader(f):
            try:
                rx.append((int(r["cycle"]), r["status"], r["line"], float(r["wall_time"])))
            except (TypeError, ValueError):
                continue
    rows = []
    with open(d / "pulses.csv") as f:
        next(f, None)
        for line in f:
            p = line.strip().split(",")
            if len(p) == 3:
                try:
                    rows.append((int(p[0]), int(p[1]), float(p[2])))
                except ValueError:
                    continue
    board = []
    with open(d / "board.csv") as f:
        next(f, None)
        for line in f:
            c, _, rest = line.rstrip("\n").partition(",")
            try:
                board.append((int(c), ast.literal_eval(rest)))
            except (ValueError, SyntaxError):
                continue
    return Logs(rx, np.array(rows, dtype=float).reshape(-1, 3), board)


@dataclass
class Trial:
    trigger: str
    last_valid_cycle: int
    safe_cycle: int | None  # None: not safe by the next re-arm / end of the log
    latency_s: float | None
    latched_until_rearm: bool  # every pulse safe from safe_cycle to the next re-arm (host back, sending valid commands)
    valid_after: int  # valid command lines the board got between the trigger and the next re-arm
    host_stall: bool
    live_before: bool  # every channel showed a non-safe pulse in the 0.2 s before the last valid command (it was armed)


def is_safe(ch: int, width_us: float) -> bool:
    return abs(width_us - SAFE_US[ch]) <= SAFE_TOL_US


def analyse(logs: Logs, trigger: str, trigger_cycle: int, next_arm_cycle: int | None = None) -> Trial:
    """One trial: the trigger happened at (about) ``trigger_cycle`` (AVR cycle: the bench reads it
    from hil_node's stats or the rx log); the host re-armed at ``next_arm_cycle`` (None: the next
    'arm' line in rx.csv after the trigger, or the log's end)."""
    arm_before = max((c for c, st, *_ in logs.rx if st == "arm" and c <= trigger_cycle), default=0)
    # the last valid command is the board's: the last valid line queued before it reported latched
    # (a SIGKILLed host's last lines may still be on their way when the trigger is taken)
    latch = min((c for c, ln in logs.board if c > trigger_cycle - 0.25 * F_CPU and c > arm_before and "state=latched" in ln),
                default=None)
    until = latch if latch is not None else trigger_cycle
    valid = [c for c, st, *_ in logs.rx if st == "ok" and arm_before <= c < until]
    if not valid:
        raise ValueError("no valid command between the arm and the trigger")
    last = valid[-1]
    if next_arm_cycle is None:
        next_arm_cycle = min((c for c, st, *_ in logs.rx if st == "arm" and c > last), default=None)
    end = next_arm_cycle if next_arm_cycle is not None else int(logs.pulses[:, 1].max()) + 1
    # a host stall: a gap above the board's timeout between the arm and the last valid command, or
    # the board itself reporting latched in between (it latched before the trigger)
    run = valid
    gaps = np.diff(run) / F_CPU if len(run) > 1 else np.zeros(0)
    latched_early = any(arm_before < c <= last and "state=latched" in ln for c, ln in logs.board) or (
        latch is not None and latch < trigger_cycle - 0.15 * F_CPU)
    stall = bool(gaps.size and gaps.max() > BOARD_TIMEOUT_S) or latched_early
    safe_at = []
    p = logs.pulses
    for ch in range(5):
        sel = p[(p[:, 0] == ch) & (p[:, 1] > last) & (p[:, 1] < end)]
        if sel.size == 0:
            safe_at.append(None)
            continue
        ok = np.array([is_safe(ch, w) for w in sel[:, 2]])
        bad = np.flatnonzero(~ok)
        first = 0 if bad.size == 0 else int(bad[-1]) + 1  # from the last unsafe pulse on, all safe
        safe_at.append(int(sel[first, 1]) if first < len(sel) else None)
    safe = None if any(s is None for s in safe_at) else max(safe_at)
    valid_after = sum(1 for c, st, *_ in logs.rx if st == "ok" and trigger_cycle < c < end)
    w = p[(p[:, 1] > last - 0.2 * F_CPU) & (p[:, 1] <= last)]
    live = all(any(not is_safe(ch, x) for x in w[w[:, 0] == ch][:, 2]) for ch in range(5))
    latched = safe is not None and next_arm_cycle is not None and valid_after > 0
    return Trial(trigger, last, safe, None if safe is None else (safe - last) / F_CPU, latched, valid_after, stall, live)


def arm_cycles(logs: Logs) -> list[int]:
    return [c for c, st, *_ in logs.rx if st == "arm"]


def cycle_at(logs: Logs, wall_s: float) -> int:
    """The AVR cycle at wall time ``wall_s`` (time.time()), from the rx log's (cycle, wall) pairs."""
    pairs = [(w, c) for c, _, _, w in logs.rx if w <= wall_s]
    if not pairs:
        raise ValueError("no host line before that time")
    w, c = pairs[-1]
    return c + int((wall_s - w) * F_CPU)


class RawHost:
    """A host of this test's own on hil_node's pty (no interface_node): lines out, the board's
    bytes drained."""

    def __init__(self, link: Path) -> None:
        import serial

        self.ser = serial.Serial(str(link), 115200, timeout=0)

    def wait_board(self, timeout: float = 10.0) -> None:
        """Until the board has sent a whole line (it is up: bytes sent before its UART runs are lost)."""
        import time

        deadline = time.monotonic() + timeout
        buf = b""
        while buf.count(b"\n") < 2:
            buf += self.ser.read(4096)
            if time.monotonic() > deadline:
                raise TimeoutError("no line from the board")
            time.sleep(0.005)

    def send(self, line: bytes) -> None:
        self.ser.write(line + b"\n")
        self.ser.read(4096)

    def close(self) -> None:
        self.ser.close()


def drive(host: RawHost, line: bytes, seconds: float, period: float = 0.02) -> None:
    """Send ``line`` every ``period`` s for ``seconds`` (wall clock, deadline-paced)."""
    import time

    t0 = time.monotonic()
    k = 0
    while (now := time.monotonic()) < t0 + seconds:
        due = t0 + k * period
        if now >= due:
            host.send(line)
            k += 1
        else:
            time.sleep(min(due - now, period))


LIVE = b"30.0060.0060.0040.0055.00"  # ESC 1300 us, servos 1600 / 1600 / 1400 / 1550 us: nothing at its safe value
GARBAGE = b"\x8bxx.y#?60.0060.0040.0055"


# ----------------------------------------------------------------------------- trial runners
# (real processes: hil_node with the .elf, interface_node; the harness's Procs / RosProbe)


def start_board(procs, tmp: Path, name: str = "hil"):
    """hil_node with its logs in ``tmp`` and its pty at tmp/tty."""
    from harness import wait_for

    p = procs.node("heli_model_sim", "hil_node", "-p", f"link:={tmp / 'tty'}", "-p", f"log_dir:={tmp}",
                   "-p", "diagnostics_period:=0.25", "-p", "reopen_gap_s:=0.3", name=name)
    wait_for(lambda: (tmp / "tty").exists() or not p.alive(), 30, "hil_node's pty")
    assert p.alive(), p.log()
    return p


def _open_host(link: Path, timeout: float = 10.0) -> RawHost:
    import time

    deadline = time.monotonic() + timeout
    while True:
        try:
            return RawHost(link)
        except Exception:  # noqa: BLE001 - the pty is being reopened
            if time.monotonic() > deadline:
                raise
            time.sleep(0.02)


def raw_trials(board_proc, tmp: Path, trigger: str, n: int) -> list[Trial]:
    """``n`` trials with this process as the host: arm, 1 s of LIVE commands, the trigger
    ('garbage': garbage lines only for 0.3 s; 'pty_closed': hil_node closes its pty, SIGUSR1),
    then the host back with LIVE commands for 0.4 s without a re-arm."""
    import signal
    import time

    from harness import wait_for

    host = _open_host(tmp / "tty")
    host.wait_board()
    t_trig: list[float] = []
    try:
        for _ in range(n):
            host.send(b"#ARM")
            drive(host, LIVE, 1.0)
            t_trig.append(time.time())
            if trigger == "garbage":
                drive(host, GARBAGE, 0.3)
            else:
                n = _stats(tmp).get("reopens", 0)
                board_proc.signal(signal.SIGUSR1)
                host.close()
                wait_for(lambda n=n: _stats(tmp).get("reopens", 0) > n, 10, "hil_node's pty reopened")
                host = _open_host(tmp / "tty")
            drive(host, LIVE, 0.4)
        host.send(b"#ARM")  # closes the last trial's window
        drive(host, b"00.0050.0050.0050.0050.00", 0.2)
    finally:
        host.close()
    return _analyse_all(tmp, trigger, t_trig)


def _analyse_all(tmp: Path, trigger: str, t_trig: list[float]) -> list[Trial]:
    from harness import wait_for

    def flushed() -> Logs | None:  # hil_node flushes its logs every diagnostics period
        lg = read_logs(tmp)
        return lg if lg.rx and lg.pulses.size and lg.pulses[:, 1].max() > lg.rx[-1][0] + 0.1 * F_CPU else None

    logs = wait_for(flushed, 10, "the pulse log past the last host line")
    return [analyse(logs, trigger, cycle_at(logs, t)) for t in t_trig]


def _stats(tmp: Path) -> dict:
    import json

    try:
        return json.loads((tmp / "stats.json").read_text())
    except (OSError, ValueError):
        return {}


def ok_lines(tmp: Path) -> int:
    """Valid command lines the board got so far (rx.csv)."""
    with open(tmp / "rx.csv", newline="") as f:
        return sum(1 for r in csv.DictReader(f) if r.get("status") == "ok")


def kill_trials(procs, probe, tmp: Path, n: int) -> list[Trial]:
    """``n`` trials with interface_node as the host, commanded by ``probe`` (answers each sample
    with a non-neutral U): ~/clear_failsafe arms the board, 1.5 s of flight, SIGKILL of
    interface_node, then a new interface_node (host back, commands flowing, no arm): the board
    must stay latched."""
    import signal
    import time

    from sensor_msgs.msg import Imu
    from std_srvs.srv import Trigger

    from harness import wait_for
    from heli_msgs_py import topics
    from heli_msgs_py.convert import command_msg, imu_to_numpy

    pub = probe.publisher(type(command_msg(0, [0, 0, 0, 0])), topics.ACTUATOR_CMD)
    u = [0.15, 0.3, -0.3, 0.2]
    probe.node.create_subscription(Imu, topics.IMU_RAW, lambda m: pub.publish(command_msg(imu_to_numpy(m)[0], u)), 10)
    clear = f"{topics.NAMESPACE}/{topics.INTERFACE_NODE}/clear_failsafe"
    args = ("-p", f"serial.port:={tmp / 'tty'}", "-p", "esc.arm_s:=0.1", "-p", "esc.ramp_per_s:=5.0",
            "-p", "failsafe.timeout_samples:=25", "-p", "diagnostics_period_s:=0.25")
    t_trig: list[float] = []
    iface = procs.node("heli_interface", "interface_node", *args, name="interface0")
    for i in range(n):
        # the operator's arm (the board latched: booted, or after the previous kill)
        res = wait_for(lambda: (r := probe.call(Trigger, clear, Trigger.Request(), resend_s=2.0)) and "board re-armed" in r.message and r,
                       30, "~/clear_failsafe to re-arm the board", poll=0.3)
        assert res.success
        n0 = ok_lines(tmp)
        wait_for(lambda n0=n0: ok_lines(tmp) >= n0 + 75, 20, "1.5 s of flight (75 commands after the arm)")
        t_trig.append(time.time())
        iface.signal(signal.SIGKILL)
        iface.wait(10)
        iface = procs.node("heli_interface", "interface_node", *args, name=f"interface{i + 1}")
    n0 = ok_lines(tmp)
    wait_for(lambda: ok_lines(tmp) >= n0 + 50, 30, "the last restarted host flying (50 commands, no arm)")
    res = wait_for(lambda: (r := probe.call(Trigger, clear, Trigger.Request(), resend_s=2.0)) and "board re-armed" in r.message and r,
                   30, "the closing re-arm", poll=0.3)
    n0 = ok_lines(tmp)
    wait_for(lambda: ok_lines(tmp) >= n0 + 10, 10, "10 commands after the closing arm")
    iface.signal(signal.SIGINT)
    iface.wait(10)
    return _analyse_all(tmp, "sigkill", t_trig)


def p99(x: list[float]) -> float:
    return float(np.percentile(np.asarray(x, float), 99)) if x else float("nan")
