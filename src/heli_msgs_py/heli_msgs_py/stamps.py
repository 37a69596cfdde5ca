"""Input stamps checked against the node's clock (DESIGN.md "Health, stamps and fail-safe"); no rclpy.

:class:`StampGate` judges each input sample by its header stamp and the node's current time
(sim time under ``use_sim_time``, else the system clock), both integer nanoseconds:

- ``future_stamp``: stamp > now + window. Rejected; it never becomes the latest stamp, so one
  sample stamped 1000 s ahead cannot make every later sample look out of order.
- ``stale_stamp``: stamp < now - window. Rejected.
- ``out_of_order``: stamp <= the latest accepted stamp. Rejected, unless it is a regression:
- ``stamp_regression``: the clock went back under the node (plant restart, reset, bag replay)
  although no jump callback said so: the latest accepted stamp now lies more than the window
  ahead of the clock while this sample is consistent with it, or ``resync`` consecutive
  in-window samples all lay behind the latest accepted one (that one was a stray). The caller
  resets its filter / controller state; the sample is accepted as the first of a new run.
- ``accept``.

Clock jumps themselves are seen by the node's ``Clock.create_jump_callback``; it calls
:meth:`StampGate.reset` with the rest of its state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # no import at run time: this module stays free of ROS messages
    from heli_msgs_py.diagnostics import EventCounter

ACCEPT = "accept"
FUTURE = "future_stamp"
STALE = "stale_stamp"
OUT_OF_ORDER = "out_of_order"
REGRESSION = "stamp_regression"
REJECTED = (FUTURE, STALE, OUT_OF_ORDER)

WINDOW_RANGE_S = (0.01, 60.0)  # s: the finite range of the nodes' ``stamp_window`` parameter


class StampGate:
    """Accept/reject input stamps against the node clock (module docstring)."""

    def __init__(self, window_ns: int, resync: int = 3) -> None:
        """``window_ns``: accepted |stamp - now| (ns, > 0); ``resync``: consecutive in-window
        samples behind the latest accepted stamp that re-anchor the gate (>= 1)."""
        if window_ns <= 0 or resync < 1:
            raise ValueError(f"window_ns must be > 0 and resync >= 1, got {window_ns}, {resync}")
        self.window_ns = int(window_ns)
        self.resync = int(resync)
        self.latest_ns: int | None = None
        self.before_ns: int | None = None  # latest_ns before the last check (for :meth:`why`)
        self._behind = 0  # consecutive in-window samples behind latest_ns

    def reset(self) -> None:
        """Forget the latest stamp (after a clock jump or a state reset)."""
        self.latest_ns = None
        self._behind = 0

    def check(self, stamp_ns: int, now_ns: int) -> str:
        """Verdict for one sample (one of the module constants); updates the latest stamp."""
        w = self.window_ns
        self.before_ns = self.latest_ns
        if stamp_ns - now_ns > w:
            return FUTURE
        if now_ns - stamp_ns > w:
            return STALE
        last = self.latest_ns
        if last is not None and stamp_ns <= last:
            self._behind += 1
            if last - now_ns > w or self._behind >= self.resync:
                self.latest_ns = stamp_ns
                self._behind = 0
                return REGRESSION
            return OUT_OF_ORDER
        self.latest_ns = stamp_ns
        self._behind = 0
        return ACCEPT

    def screen(self, stamp_ns: int, now_ns: int, events: EventCounter) -> str:
        """:meth:`check`; a verdict other than ACCEPT is counted in ``events`` with its reason."""
        verdict = self.check(stamp_ns, now_ns)
        if verdict != ACCEPT:
            events.count(verdict, self.why(verdict, stamp_ns, now_ns))
        return verdict

    def why(self, verdict: str, stamp_ns: int, now_ns: int) -> str:
        """One-line reason for a rejection or regression (for /diagnostics)."""
        s, n = stamp_ns * 1e-9, now_ns * 1e-9
        if verdict in (FUTURE, STALE):
            return f"stamp {s:.3f} s is {abs(s - n):.3f} s {'ahead of' if verdict == FUTURE else 'behind'} the clock {n:.3f} s (window {self.window_ns * 1e-9:g} s)"  # noqa: E501
        last = "none" if self.before_ns is None else f"{self.before_ns * 1e-9:.3f} s"
        return f"stamp {s:.3f} s, latest accepted {last}, clock {n:.3f} s"
