"""Firmware emulator: the Arduino / Raspberry Pi interface of thesis 3.4 on a pseudo-terminal.

``firmware_emulator --link PATH [--rate 50] [--seed N] [--duration S] ...`` opens a pty
(os.openpty), symlinks its slave to PATH and, while a host has the port open (like an
Arduino that resets and boots when its USB port is opened: ``--boot-delay``), streams
table 3.1 lines at ``--rate`` from a known trajectory (:mod:`heli_interface.trajectory`)
through :class:`heli_msgs_py.sen10724_sim.SimulatedSen10724` with the board calibration
``--board-cal`` (the board's "true" imperfections). Received table 3.2 command lines are
validated and logged (``--log-commands``), with counts printed every second.

Fault injection: ``--corrupt-fraction F`` replaces that share of lines (seeded,
deterministic) by a line that is guaranteed invalid (garbage bytes, truncated, overlong,
extra field, non-numeric, out of range); ``--reopen-after S`` closes the pty S seconds
after streaming started (or on SIGUSR1), removes the link for ``--reopen-gap`` s, and
opens a new one.
``--log-truth`` writes, per sample line sent, the index, time, counts and SI truth;
``--stats`` a JSON summary (rewritten every second and at exit).

``--board-lines`` also speaks the rig firmware's ``#`` lines (heli_interface.board; the real
firmware is firmware/ in simavr): a boot line on connect, latched until ``#ARM``, a
``#STATUS`` line every second and on each state change, latched again after 5 ticks without
a valid command. Only the state machine and the lines; it drives no outputs. Without the
switch the emulator is a board that never sends a ``#`` line (the thesis Arduino).

Gimbal pots (issue 23): the emulator always answers the host's ``#JOINTS n`` (``#OK JOINTS n``, or
``#ERR`` for n outside 0..3) and then appends n raw 10-bit counts (A0 pitch, A1 roll, A2 yaw) to every
sample line, read from its trajectory's angles through :class:`heli_msgs_py.pot_sim.SimulatedPots`:
nominal pots by default, ``--pot-errors`` draws the seeded gain / offset / nonlinearity errors
(``--seed``), ``--pot-dropout P`` adds wiper dropouts to a rail. Like a board that boots on each
connect, it forgets n on every connect.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from heli_interface.actuators import DEFAULT_WIRE_ORDER
from heli_interface.protocol import REARM_LINE, CommandFormat, LineFramer, format_sample
from heli_interface.pty_device import Pty
from heli_interface.trajectory import Trajectory
from heli_msgs_py.joints import ADC_JOINTS
from heli_msgs_py.sen10724 import Sen10724Calibration

CORRUPTIONS = ("garbage", "truncated", "overlong", "extra_field", "non_numeric", "out_of_range")


def corrupt(line: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """A guaranteed-invalid variant of a valid sample line, and its kind."""
    kind = CORRUPTIONS[int(rng.integers(len(CORRUPTIONS)))]
    body = line.rstrip(b"\n")
    fields = body.split(b",")
    if kind == "garbage":
        pos = int(rng.integers(len(body) + 1))
        junk = bytes(int(b) for b in rng.integers(0x80, 0x100, int(rng.integers(1, 4))))
        out = body[:pos] + junk + body[pos:]
    elif kind == "truncated":
        last_comma = body.rfind(b",")
        out = body[: int(rng.integers(0, last_comma + 1))]  # at least the last field is gone
        if not out.strip():
            out = b"0"
    elif kind == "overlong":
        out = body + b"," + b"9" * 150
    elif kind == "extra_field":
        out = body + b",17"
    elif kind == "non_numeric":
        i = int(rng.integers(len(fields)))
        fields[i] = b"1x" + fields[i][-2:]
        out = b",".join(fields)
    else:  # out_of_range
        i = int(rng.integers(len(fields)))
        fields[i] = b"70000" if rng.random() < 0.5 else b"-40000"
        out = b",".join(fields)
    return out + b"\n", kind


class EmulatedBoard:
    """The rig firmware's latch and ``#`` lines (``--board-lines``), ticked once per sample."""

    TIMEOUT_TICKS = 5

    def __init__(self) -> None:
        self.state, self.cause = "latched", "boot"
        self.t = self.since = self.good = self.bad = self.rearms = 0
        self.out: list[bytes] = []

    def boot_line(self) -> bytes:
        return b"#HELI_RIG fw=0.0.0-emulator mcu=atmega2560 f_cpu=16000000 proto=1 reset=por\n"

    def status_line(self) -> bytes:
        esc = 1000
        return (f"#STATUS t={self.t} state={self.state} since={self.since} good={self.good} bad={self.bad} "
                f"rearms={self.rearms} wdt=0 esc_us={esc} cause={self.cause}\n").encode()

    def on_line(self, line: bytes, valid_command: bool) -> None:
        if line.rstrip(b"\r") == REARM_LINE:
            self.rearms += 1
            self.state, self.cause, self.since = "armed", "none", 0
            self.out.append(self.status_line())
        elif valid_command:
            self.good += 1
            self.since = 0
        else:
            self.bad += 1

    def tick(self) -> None:
        self.t += 1
        self.since += 1
        if self.state == "armed" and self.since > self.TIMEOUT_TICKS:
            self.state, self.cause = "latched", "timeout"
            self.out.append(self.status_line())
        elif self.t % 50 == 0:
            self.out.append(self.status_line())

    def drain(self) -> bytes:
        data, self.out = b"".join(self.out), []
        return data


class Emulator:
    """Streams samples, receives commands, counts everything."""

    def __init__(self, args: argparse.Namespace) -> None:
        from heli_msgs_py.sen10724_sim import SensorNoise, SimulatedSen10724

        self.args = args
        board = Sen10724Calibration.load_yaml(args.board_cal) if args.board_cal else Sen10724Calibration()
        self.sensor = SimulatedSen10724(board, SensorNoise(), seed=args.seed, noise_enabled=args.noise)
        self.traj = Trajectory()
        self.rng = np.random.default_rng(args.seed + 1)
        self.fmt = CommandFormat(tuple(args.channel_order.split(",")), args.separator)
        self.framer = LineFramer()
        self.period = 1.0 / args.rate
        self.index = 0  # sample lines sent
        self.stats: dict[str, object] = {
            "samples_sent": 0,
            "corrupted": 0,
            "corrupted_by_kind": {k: 0 for k in CORRUPTIONS},
            "tx_dropped": 0,
            "commands_ok": 0,
            "commands_bad": 0,
            "connects": 0,
            "reopens": 0,
            "reopen_wall_times": [],
            "close_wall_times": [],
            "last_command": "",
        }
        self.cmd_log = open(args.log_commands, "w", buffering=1) if args.log_commands else None  # noqa: SIM115
        self.truth_log = open(args.log_truth, "w", buffering=1) if args.log_truth else None  # noqa: SIM115
        if self.truth_log:
            self.truth_log.write("index,t,kind,ax,ay,az,gx,gy,gz,mx,my,mz,wx,wy,wz,fx,fy,fz,bx,by,bz\n")
        if self.cmd_log:
            self.cmd_log.write("wall_time,last_sample_index,status,line\n")
        self.stop = False
        self.reopen_requested = False  # SIGUSR1: close and reopen the pty now
        self.board = EmulatedBoard() if args.board_lines else None
        from heli_msgs_py.pot_sim import rig_pots

        self.pots = rig_pots(ADC_JOINTS, args.seed, args.pot_errors, args.pot_dropout, args.noise)
        self.joint_fields = 0  # set by the host's '#JOINTS n'

    # --- samples ----------------------------------------------------------------------
    def send_sample(self, pty: Pty, t: float) -> None:
        w, f, m = self.traj.truth(t)
        raw = self.sensor.sample(self.period, w, f, m)
        adc: list[int] = []
        if self.joint_fields:
            rpy = self.traj.rpy(t)
            truth = {"gimbal_roll": float(rpy[0]), "gimbal_pitch": float(rpy[1]), "gimbal_yaw": float(rpy[2])}
            adc = self.pots.read(t, truth)[: self.joint_fields]
        line = format_sample(raw, unsigned=self.args.unsigned, adc=adc)
        if self.board is not None:
            self.board.tick()
            with contextlib.suppress(BlockingIOError, OSError):
                os.write(pty.master, self.board.drain())
        kind = "ok"
        if self.args.corrupt_fraction > 0 and self.rng.random() < self.args.corrupt_fraction:
            line, kind = corrupt(line, self.rng)
        try:
            os.write(pty.master, line)
        except (BlockingIOError, OSError):
            self.stats["tx_dropped"] += 1  # host not reading: the line is lost, not counted as sent
            return
        if kind != "ok":
            self.stats["corrupted"] += 1
            self.stats["corrupted_by_kind"][kind] += 1
        self.stats["samples_sent"] += 1
        if self.truth_log:
            vals = ",".join(str(int(x)) for x in raw) + "," + ",".join(f"{x:.9g}" for x in (*w, *f, *m))
            self.truth_log.write(f"{self.index},{t:.6f},{kind},{vals}\n")
        self.index += 1

    # --- commands -----------------------------------------------------------------------
    def read_commands(self, pty: Pty) -> None:
        try:
            data = os.read(pty.master, 4096)
        except (BlockingIOError, OSError):
            return
        for ln in self.framer.feed(data):
            if ln.startswith(b"#JOINTS"):
                self.on_joints_line(pty, ln)
                continue
            try:
                self.fmt.parse(ln)
                status = "ok"
                self.stats["commands_ok"] += 1
            except ValueError:
                status = "bad"
                self.stats["commands_bad"] += 1
            if self.board is not None:
                self.board.on_line(ln, status == "ok")
                self.stats["board_state"] = self.board.state
            text = ln.decode("ascii", "replace")
            self.stats["last_command"] = text
            if self.cmd_log:
                self.cmd_log.write(f"{time.time():.6f},{self.index - 1},{status},{text}\n")

    def on_joints_line(self, pty: Pty, ln: bytes) -> None:
        """The host's ``#JOINTS n``: reply like the firmware and send n ADC fields from now on."""
        arg = ln.rstrip(b"\r")[len(b"#JOINTS"):].strip()
        if arg.isdigit() and 0 <= int(arg) <= len(ADC_JOINTS):
            self.joint_fields = int(arg)
            reply = b"#OK JOINTS %d\n" % self.joint_fields
        else:
            reply = b"#ERR bad JOINTS argument\n"
        self.stats["joint_fields"] = self.joint_fields
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(pty.master, reply)

    def write_stats(self) -> None:
        if not self.args.stats:
            return
        tmp = Path(self.args.stats + ".tmp")
        tmp.write_text(json.dumps(self.stats))
        os.replace(tmp, self.args.stats)

    # --- main loop ----------------------------------------------------------------------
    def run(self) -> int:
        a = self.args
        link = Path(a.link)
        pty = Pty(link)
        print(f"firmware_emulator: {pty.slave_name} -> {link}, {a.rate} Hz", flush=True)
        t0 = time.monotonic()
        stream_t0: float | None = None  # trajectory time origin (first connect)
        connected_at: float | None = None
        next_sample = 0.0
        reopened = False
        last_print = t0
        while not self.stop:
            now = time.monotonic()
            if a.duration > 0 and now - t0 >= a.duration:
                break
            if now - last_print >= 1.0:
                last_print = now
                s = self.stats
                print(
                    f"firmware_emulator: sent {s['samples_sent']} ({s['corrupted']} corrupted), "
                    f"commands {s['commands_ok']} ok {s['commands_bad']} bad",
                    flush=True,
                )
                self.write_stats()
            timed = a.reopen_after > 0 and not reopened and stream_t0 is not None and now - stream_t0 >= a.reopen_after
            if timed or self.reopen_requested:
                reopened = reopened or timed
                self.reopen_requested = False
                pty.close()
                self.stats["close_wall_times"].append(time.time())
                print("firmware_emulator: pty closed (fault injection)", flush=True)
                time.sleep(a.reopen_gap)
                pty = Pty(link)
                self.framer.reset()
                connected_at = None
                self.stats["reopens"] += 1
                self.stats["reopen_wall_times"].append(time.time())
                print(f"firmware_emulator: pty reopened {pty.slave_name} -> {link}", flush=True)
                self.write_stats()
                continue
            self.read_commands(pty)  # also drains the last lines of a host that just closed the port
            if not pty.host_connected():
                connected_at = None
                self.joint_fields = 0  # the board boots on the next connect: no ADC fields until the host's '#JOINTS n'
                time.sleep(0.005)
                continue
            if connected_at is None:
                connected_at = now
                self.stats["connects"] += 1
                self.framer.reset()
                if self.board is not None:
                    self.board.out.append(self.board.boot_line())
            streaming = now - connected_at >= a.boot_delay and (a.max_samples <= 0 or self.index < a.max_samples)
            if streaming:
                if stream_t0 is None:
                    stream_t0 = now
                    next_sample = now
                if now >= next_sample:
                    self.send_sample(pty, now - stream_t0)
                    next_sample += self.period
                    if next_sample < now - self.period:  # fell far behind (suspended): resynchronise
                        next_sample = now + self.period
            wait = (next_sample - time.monotonic()) if streaming else 0.005
            pty.poller.poll(max(0, min(int(wait * 1000), 5)))
        self.write_stats()
        pty.close()
        return 0


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="firmware_emulator", description=__doc__.split("\n\n")[0])
    p.add_argument("--link", required=True, help="path of the symlink to the pty slave (the node's serial.port)")
    p.add_argument("--rate", type=float, default=50.0, help="sample rate, Hz")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=0.0, help="exit after S seconds (0: run until SIGINT/SIGTERM)")
    p.add_argument("--max-samples", type=int, default=0, help="stop streaming after N sample lines (0: no limit)")
    p.add_argument("--board-cal", default="", help="YAML (key 'calibration') of the board's true bias/scale/axes")
    p.add_argument("--noise", action=argparse.BooleanOptionalAction, default=True, help="sensor noise on/off")
    p.add_argument("--unsigned", action="store_true", help="send counts as unsigned 0..65535 (Arduino %%u)")
    p.add_argument("--channel-order", default=",".join(DEFAULT_WIRE_ORDER), help="command field order (table 3.2)")
    p.add_argument("--separator", default="", help="command field separator (default none)")
    p.add_argument("--boot-delay", type=float, default=0.2, help="s between the host opening the port and the first sample")
    p.add_argument("--corrupt-fraction", type=float, default=0.0)
    p.add_argument("--reopen-after", type=float, default=0.0, help="close + reopen the pty S s after streaming started (0: never)")
    p.add_argument("--reopen-gap", type=float, default=0.5, help="s without a device during the reopen")
    p.add_argument("--log-commands", default="", help="CSV of received command lines")
    p.add_argument("--log-truth", default="", help="CSV of sent samples with the SI truth")
    p.add_argument("--stats", default="", help="JSON counters file")
    p.add_argument("--board-lines", action="store_true", help="speak the rig firmware's '#' lines (boot, #STATUS, #ARM latch)")
    p.add_argument("--pot-errors", action="store_true", help="gimbal pots with seeded gain/offset/nonlinearity errors (else nominal)")
    p.add_argument("--pot-dropout", type=float, default=0.0, help="per-sample probability of a pot wiper dropout to a rail")
    a = p.parse_args(argv)
    if not 0.0 <= a.corrupt_fraction <= 1.0 or a.rate <= 0:
        p.error("--corrupt-fraction must be in [0, 1] and --rate > 0")
    return a


def main(argv: list[str] | None = None) -> int:
    emu = Emulator(parse_args(argv))

    def _stop(signum: int, frame: object) -> None:
        emu.stop = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)

    def _reopen(signum: int, frame: object) -> None:
        emu.reopen_requested = True

    signal.signal(signal.SIGUSR1, _reopen)
    return emu.run()


if __name__ == "__main__":
    sys.exit(main())
