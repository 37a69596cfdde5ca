"""Interface timing figures (thesis tables 4.1 / 4.2 and the N1/N2/N3 echo test, 4.2.2.2).

All times are integer nanoseconds on one clock (the node's clock for stamps, monotonic
wall time for durations).

- read duration: time to obtain one sample (serial: first byte of the line read ->
  parsed; I2C: the bus transactions), per sample;
- period jitter: sample period minus the nominal period;
- sensor-to-command latency: command arrival time minus the stamp of the sample it
  answers (``actuator_cmd.header.stamp``);
- delay in samples (N3 - N1): how many newer samples had been read when the command
  answering sample k arrived; 0 = it answered k before k+1 (the thesis' "OK").
"""

from __future__ import annotations

from collections import deque

import numpy as np


class TimingStats:
    """Rolling window (``window`` samples / commands) plus totals."""

    def __init__(self, nominal_period_ns: int, window: int = 500, history: int = 64) -> None:
        self.nominal = int(nominal_period_ns)
        self.read_ns: deque[int] = deque(maxlen=window)
        self.period_ns: deque[int] = deque(maxlen=window)
        self.latency_ns: deque[int] = deque(maxlen=window)
        self.delay: deque[int] = deque(maxlen=window)
        self._stamps: deque[int] = deque(maxlen=history)  # recent sample stamps, oldest first
        self._index: dict[int, int] = {}
        self._n = 0
        self._last_stamp: int | None = None
        self.commands_total = 0
        self.commands_on_time = 0
        self.commands_unmatched = 0

    def reset_period(self) -> None:
        """Forget the last stamp (after a reopen: the gap is not jitter)."""
        self._last_stamp = None

    def on_sample(self, stamp_ns: int, read_ns: int) -> None:
        """Record one sample: its stamp and how long reading it took."""
        self.read_ns.append(int(read_ns))
        if self._last_stamp is not None:
            self.period_ns.append(int(stamp_ns) - self._last_stamp)
        self._last_stamp = int(stamp_ns)
        if len(self._stamps) == self._stamps.maxlen:
            self._index.pop(self._stamps[0], None)
        self._stamps.append(int(stamp_ns))
        self._index[int(stamp_ns)] = self._n
        self._n += 1

    def on_command(self, stamp_ns: int, arrival_ns: int) -> int | None:
        """Record a command stamped with a sample stamp; return its delay in samples (None: unknown stamp)."""
        self.commands_total += 1
        k = self._index.get(int(stamp_ns))
        if k is None:
            self.commands_unmatched += 1
            return None
        d = (self._n - 1) - k
        self.delay.append(d)
        self.latency_ns.append(int(arrival_ns) - int(stamp_ns))
        if d == 0:
            self.commands_on_time += 1
        return d

    def summary(self) -> dict[str, float | int]:
        """Figures for /diagnostics (us / ms, window statistics)."""
        out: dict[str, float | int] = {"samples": self._n}
        if self.read_ns:
            r = np.asarray(self.read_ns) / 1e3
            out.update(read_us_mean=float(r.mean()), read_us_max=float(r.max()))
        if self.period_ns:
            p = np.asarray(self.period_ns, dtype=float)
            j = (p - self.nominal) / 1e3
            out.update(period_ms_mean=float(p.mean() / 1e6), jitter_us_std=float(j.std()), jitter_us_max_abs=float(np.abs(j).max()))
        if self.latency_ns:
            lat = np.asarray(self.latency_ns) / 1e6
            out.update(latency_ms_mean=float(lat.mean()), latency_ms_p95=float(np.percentile(lat, 95)), latency_ms_max=float(lat.max()))
        if self.delay:
            d = np.asarray(self.delay)
            out.update(on_time_share=float(np.mean(d == 0)), late_1_share=float(np.mean(d == 1)), late_2plus_share=float(np.mean(d >= 2)))
        out.update(commands_total=self.commands_total, commands_on_time=self.commands_on_time, commands_unmatched=self.commands_unmatched)
        return out
