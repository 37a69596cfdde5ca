"""The node-shell kit, clock-offset part (pure, no rclpy): the offset between the clock that stamps
a shell's inputs (the rig computer's) and the shell's own clock (the station's), measured, shown in
/diagnostics, then compensated in the stamp checks or refused (issue 25; README "Two machines").

Only on the wall-clock path (``use_sim_time`` false: hardware, or a real-time graph without sim
time). Under sim time every stamp and the node clock come from /clock: there is no offset to
measure, and :class:`ClockOffset` (``enabled=False``) passes every input with correction 0.

Measurement: per input v = stamp - reception (ns, the node clock at reception). v = offset -
latency, so a window's largest v is the offset less the smallest transport latency seen (one
clock: a little below 0). The offset is decided on the first ``settle`` inputs (the second largest
v: one stray stamp ahead does not move it), by magnitude:

- ``synced``: |offset| <= ``clock_offset_tolerance``: correction 0, the stamp rules as before.
- ``compensated``: up to ``clock_offset_limit``: the stamp checks (window, staleness) use the node
  clock + the offset. Afterwards a v a little above the correction (<= tolerance: a smaller
  latency, a slow drift) raises it; a growing latency never lowers it, so a late input still
  goes stale.
- ``refused``: beyond the limit: every input is dropped and the shell reports ERROR naming the
  offset; each further ``settle`` inputs measure it again (the clocks may have been synchronised).

While measuring, an input within the tolerance is judged as before (correction 0); one beyond
it is dropped (``clock_offset_measuring``, counted: WARN). :meth:`ClockOffset.reset` (a time jump
of the node clock, a parameter change) measures anew.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from heli_msgs_py.spec import Spec, in_range

if TYPE_CHECKING:  # no import at run time: this module stays free of ROS messages
    from heli_msgs_py.diagnostics import EventCounter

SETTLE = 10  # inputs that decide the offset (0.2 s at 50 Hz)
TOLERANCE_S = 0.02  # s: default |offset| taken as synchronised clocks (no correction)
LIMIT_S = 1.0  # s: default largest |offset| compensated; beyond it inputs are refused
LIMIT_RANGE_S = (0.0, 60.0)

SIM_TIME = "sim_time"
MEASURING = "measuring"
SYNCED = "synced"
COMPENSATED = "compensated"
REFUSED = "refused"
DROP_MEASURING = "clock_offset_measuring"  # event names of the inputs dropped
DROP_REFUSED = "clock_offset_refused"
DROPS = (DROP_MEASURING, DROP_REFUSED)


def specs(inputs: str) -> list[Spec]:
    """The ``clock_offset_tolerance`` and ``clock_offset_limit`` parameters of a shell (s)."""
    return [
        Spec("clock_offset_tolerance", TOLERANCE_S, f"s (wall-clock path): a measured offset of the {inputs} stamps' clock "
             "up to this is taken as synchronised clocks (no correction)", in_range(0.0, 1.0)),
        Spec("clock_offset_limit", LIMIT_S, f"s (wall-clock path): a measured offset of the {inputs} stamps' clock up to this is "
             "compensated in the stamp checks; beyond it the inputs are refused (ERROR naming the offset)", in_range(*LIMIT_RANGE_S)),
    ]


def _s(ns: float) -> str:
    return f"{ns * 1e-9:+.3f} s"


class ClockOffset:
    """Offset of the inputs' stamp clock against the node clock (module docstring)."""

    def __init__(self, tolerance_s: float = TOLERANCE_S, limit_s: float = LIMIT_S, enabled: bool = True,
                 settle: int = SETTLE, inputs: str = "input") -> None:
        if settle < 2:
            raise ValueError(f"settle must be >= 2, got {settle}")
        self.enabled = enabled
        self.settle = settle
        self.inputs = inputs
        self.configure(tolerance_s, limit_s)

    def configure(self, tolerance_s: float, limit_s: float) -> None:
        """New tolerance and limit (s): measure anew."""
        self.tolerance_ns = round(tolerance_s * 1e9)
        self.limit_ns = round(limit_s * 1e9)
        self.reset()

    def reset(self) -> None:
        """Forget the offset: the next ``settle`` inputs decide it again."""
        self.state = MEASURING if self.enabled else SIM_TIME
        self.correction_ns = 0
        self.offset_ns: int | None = None  # the decided (or refused) offset
        self._seen: list[int] = []
        self._held = 0  # inputs held while measuring
        self.window_max_ns: int | None = None  # largest v since the last take_window()

    def observe(self, stamp_ns: int, recv_ns: int) -> str | None:
        """Measure one input (its stamp, the node clock at reception, ns). None: judge it with the
        node clock + :attr:`correction_ns`; else the event it is dropped with (:data:`DROPS`)."""
        if not self.enabled:
            return None
        v = stamp_ns - recv_ns
        if self.window_max_ns is None or v > self.window_max_ns:
            self.window_max_ns = v
        if self.state in (MEASURING, REFUSED):
            self._seen.append(v)
            if len(self._seen) >= self.settle:
                self._decide(sorted(self._seen)[-2])
            elif self.state == MEASURING:
                if abs(v) <= self.tolerance_ns:
                    return None
                self._held += 1
                return DROP_MEASURING
            if self.state == REFUSED:
                return DROP_REFUSED
            return None
        if self.state == COMPENSATED and 0 < v - self.correction_ns <= self.tolerance_ns:
            self.correction_ns = v
            self.offset_ns = v
        return None

    def screen(self, stamp_ns: int, recv_ns: int, events: EventCounter) -> int | None:
        """:meth:`observe` as a shell uses it: the node clock to judge the input by (``recv_ns`` +
        :attr:`correction_ns`), or None when it is dropped (counted in ``events`` with :meth:`why`)."""
        held = self.observe(stamp_ns, recv_ns)
        if held:
            events.count(held, self.why())
            return None
        return recv_ns + self.correction_ns

    def _decide(self, offset_ns: int) -> None:
        self._seen.clear()
        self._held = 0
        self.offset_ns = offset_ns
        if abs(offset_ns) <= self.tolerance_ns:
            self.state, self.correction_ns = SYNCED, 0
        elif abs(offset_ns) <= self.limit_ns:
            self.state, self.correction_ns = COMPENSATED, offset_ns
        else:
            self.state, self.correction_ns = REFUSED, 0

    @property
    def refused(self) -> bool:
        """Inputs refused: the shell reports ERROR with :meth:`why`."""
        return self.state == REFUSED

    @property
    def holding(self) -> bool:
        """Measuring with inputs held: the shell reports WARN with :meth:`why` (not its output-stopped ERROR)."""
        return self.state == MEASURING and self._held > 0

    def why(self) -> str:
        """One line on the offset and what the shell does with it (diagnostics, drop reasons)."""
        if self.state == SIM_TIME:
            return "not measured: sim time (stamps and the node clock both from /clock)"
        if self.offset_ns is None:
            return (f"measuring the clock offset of the {self.inputs} stamps ({len(self._seen)} of {self.settle} inputs): "
                    f"inputs further than {self.tolerance_ns * 1e-9:g} s from the node clock held")
        off = f"clock offset {_s(self.offset_ns)} of the {self.inputs} stamps against this node's clock"
        if self.state == SYNCED:
            return f"{off}: within clock_offset_tolerance {self.tolerance_ns * 1e-9:g} s, not compensated"
        if self.state == COMPENSATED:
            return f"{off}: compensated in the stamp checks (clock_offset_limit {self.limit_ns * 1e-9:g} s)"
        return (f"{off} is beyond clock_offset_limit {self.limit_ns * 1e-9:g} s: inputs refused "
                "(synchronise the two computers' clocks, chrony or PTP, or raise clock_offset_limit)")

    def take_window(self, roll: bool = True) -> dict[str, object]:
        """/diagnostics values (ms; the offset includes minus the smallest transport latency);
        ``roll``: a new window for ``clock_offset_window_ms`` (largest stamp - reception since the last roll)."""
        w = self.window_max_ns
        if roll:
            self.window_max_ns = None
        nan = math.nan
        return {
            "clock_offset_state": self.state,
            "clock_offset_ms": nan if self.offset_ns is None else self.offset_ns * 1e-6,
            "clock_offset_correction_ms": self.correction_ns * 1e-6,
            "clock_offset_window_ms": nan if w is None else w * 1e-6,
        }
