"""Test-side host of the firmware in simavr (heli_model_sim.avr_board): lines with cycle stamps,
commands in the host's CommandFormat, pulses per PWM period from the pin edges.

No ROS. Times are AVR cycles (16 MHz); one PWM / tick period is 320000 cycles (20 ms).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from heli_interface.actuators import DEFAULT_WIRE_ORDER
from heli_interface.protocol import REARM_LINE, CommandFormat
from heli_model_sim.avr_board import F_CPU, AvrBoard

PERIOD = F_CPU // 50  # cycles per 20 ms
MS = F_CPU // 1000
WIRE_CYCLES_PER_BYTE = round(F_CPU * 10 / 115200)  # host wire: 8N1 at 115200 baud
SAFE_US = np.array([1000.0, 1500.0, 1500.0, 1500.0, 1500.0])
FMT = CommandFormat(tuple(DEFAULT_WIRE_ORDER))


def command(percent: list[float] | np.ndarray) -> bytes:
    """Five percents in DEFAULT_WIRE_ORDER -> one command line."""
    return FMT.format(dict(zip(DEFAULT_WIRE_ORDER, [float(p) for p in percent], strict=True)))


def status_fields(line: bytes) -> dict[str, str]:
    """`#STATUS k=v ...` -> {k: v}."""
    return {k.decode(): v.decode() for k, v in re.findall(rb"(\w+)=(\S+)", line)}


@dataclass
class Host:
    """Drives one AvrBoard: collects board lines (with the cycle of their newline) and edges."""

    board: AvrBoard
    lines: list[tuple[int, bytes]] = field(default_factory=list)
    edges: list[np.ndarray] = field(default_factory=list)
    _partial: bytearray = field(default_factory=bytearray)

    def run(self, cycles: int) -> None:
        """Run the AVR and collect its output."""
        self.board.run_cycles(cycles)
        self.collect()

    def run_until(self, cycle: int) -> None:
        if cycle > self.board.cycle:
            self.run(cycle - self.board.cycle)

    def collect(self) -> None:
        data, stamps = self.board.uart_read_stamped()
        start = 0
        for i in np.flatnonzero(np.frombuffer(data, np.uint8) == 10):
            self._partial += data[start:i]
            self.lines.append((int(stamps[i]), bytes(self._partial)))
            self._partial.clear()
            start = i + 1
        self._partial += data[start:]
        e = self.board.edges()
        if len(e):
            self.edges.append(e)

    def send(self, line: bytes) -> int:
        """Queue a line (newline added when missing); returns the cycle at which its last byte
        has left the host's 115200 baud wire (the board has it at most one byte time later)."""
        if not line.endswith(b"\n"):
            line += b"\n"
        pending = self.board.uart_pending
        self.board.uart_write(line)
        return self.board.cycle + (pending + len(line)) * WIRE_CYCLES_PER_BYTE

    def arm(self) -> int:
        return self.send(REARM_LINE)

    def samples(self) -> list[tuple[int, bytes]]:
        return [(c, ln) for c, ln in self.lines if ln and not ln.startswith(b"#")]

    def statuses(self) -> list[tuple[int, dict[str, str]]]:
        return [(c, status_fields(ln)) for c, ln in self.lines if ln.startswith(b"#STATUS")]

    def last_status(self) -> dict[str, str]:
        """A #STATUS line sent from now on (the board sends one per second and after each
        state change): runs the AVR until it arrives, at most 1.2 s of AVR time."""
        n = len(self.statuses())
        deadline = self.board.cycle + 60 * PERIOD
        while len(self.statuses()) == n and self.board.cycle < deadline:
            self.run(PERIOD)
        st = self.statuses()
        assert len(st) > n, "no #STATUS line from the board within 1.2 s"
        return st[-1][1]

    def all_edges(self) -> np.ndarray:
        self.collect()
        return np.concatenate(self.edges) if self.edges else np.zeros(0, self.board.edges().dtype)

    def pulses(self) -> list[tuple[int, np.ndarray]]:
        """Complete pulses per channel as [(rise cycle, width us)] merged into periods: a list
        of (rise cycle of channel 0, widths (5,) us) for each period where all 5 channels pulsed."""
        return pulses_by_period(self.all_edges())


def channel_pulses(edges: np.ndarray, ch: int) -> np.ndarray:
    """(n, 2) array of (rise cycle, width cycles) of the channel's complete high pulses."""
    e = edges[edges["channel"] == ch]
    out = []
    rise = None
    for c, lvl in zip(e["cycle"].tolist(), e["level"].tolist(), strict=True):
        if lvl == 1:
            rise = c
        elif rise is not None:
            out.append((rise, c - rise))
            rise = None
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def pulses_by_period(edges: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """Group the five channels' pulses by PWM period (rises within 100 us of channel 0's rise)."""
    per = [channel_pulses(edges, ch) for ch in range(5)]
    out = []
    for rise, width in per[0]:
        widths = [width]
        for ch in range(1, 5):
            p = per[ch]
            k = np.flatnonzero(np.abs(p[:, 0] - rise) < 100 * MS // 1000) if len(p) else []
            if len(k) != 1:
                break
            widths.append(p[k[0], 1])
        else:
            out.append((int(rise), np.array(widths, dtype=float) * 1e6 / F_CPU))
    return out


def first_safe_after(periods: list[tuple[int, np.ndarray]], cycle: int, tol_us: float = 1.0) -> tuple[int, int] | None:
    """(rise, fall) cycles of the first period after ``cycle`` whose pulses are all safe, with
    every later period safe too; None if none."""
    idx = None
    for i, (rise, w) in enumerate(periods):
        if rise < cycle:
            continue
        safe = bool(np.all(np.abs(w - SAFE_US) <= tol_us))
        if safe and idx is None:
            idx = i
        elif not safe:
            idx = None
    if idx is None:
        return None
    rise, w = periods[idx]
    return rise, rise + round(w.max() * F_CPU / 1e6)
