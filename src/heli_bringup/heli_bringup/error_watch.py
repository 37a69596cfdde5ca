"""Which /diagnostics ERRORs fail a launch_rig run (no rclpy: the launcher's Watcher feeds it).

An *episode* is one status name's stay at level ERROR: it opens at the first ERROR of that
name and closes at its next non-ERROR status. Relative to the loop's start ``loop_t0``
(monotonic s: the first /clock in simulation, the interface's imu/data_raw publisher on
hardware):

- an episode that opened at or after ``loop_t0`` is reported at once ("NAME reported ERROR: MSG");
- an episode that opened before ``loop_t0`` may be a start-up state (a serial board still
  booting, a hiccup on the first sample) and counts only if it is still open
  ``STARTUP_ERROR_GRACE_S`` after ``loop_t0`` (or closed later than that): "NAME has been in
  ERROR since before the loop started ...: MSG" with the latest message;
- an episode that closed before ``loop_t0`` (or within the grace) is not reported.

Each episode is reported once.

Why ``STARTUP_ERROR_GRACE_S`` = 5 wall s (from the nodes' diagnostics code): every node
publishes /diagnostics once per ``diagnostics_period`` (1 s in each YAML; steady clock in
plant, cekf and pid, wall timer in interface_node) and judges the level over that period, so a
recovery shows at its second publication after the loop runs at the latest (<= 2 s). In
simulation the plant, cekf and pid say WARN ("waiting ...") until their first input; they
reach ERROR only on inputs they cannot answer (cekf/pid "output stopped", non-finite state,
stale attitude; plant "commands stopped answering"), so before the first /clock only a hiccup
on sample 0 could. On hardware interface_node is in ERROR while its link is down (port
missing, or reopening: backoff <= 0.5 s), with no valid sample for more than the fail-safe
timeout since the link came up (a board that boots after its port opens: an Arduino resets on
open, ~1-2 s) and with its fail-safe latched (``failsafe.start_latched``: until an operator
clears it). 2 periods + a board's boot + margin for a loaded 2-core machine = 5 s. Measured
here: normal runs (lockstep sim, and interface_node on the firmware emulator) publish no ERROR
before the loop starts, so the grace only absorbs the hiccups above.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from heli_bringup.recorder_health import ERROR  # diagnostic_msgs/DiagnosticStatus levels as ints

STARTUP_ERROR_GRACE_S = 5.0  # wall s after loop start for an ERROR from before it to clear (module docstring)


@dataclass
class Episode:
    """One status name's stay at ERROR (monotonic s)."""

    name: str
    since: float  # first ERROR of the episode
    first_message: str
    message: str  # latest ERROR message
    until: float | None = None  # first non-ERROR status after it; None while open
    reported: bool = False


class ErrorEpisodes:
    """ERROR episodes per status name, from (time, name, level, message) events; thread safe
    (the watcher's callback thread adds, the launcher's loop asks)."""

    def __init__(self, grace_s: float = STARTUP_ERROR_GRACE_S) -> None:
        self.grace_s = grace_s
        self.episodes: list[Episode] = []
        self._open: dict[str, Episode] = {}
        self._lock = threading.Lock()

    def add(self, t: float, name: str, level: int, message: str) -> None:
        """One status at monotonic time ``t`` s with its ``level`` (0 OK .. 3 STALE)."""
        with self._lock:
            ep = self._open.get(name)
            if level == ERROR:
                if ep is None:
                    ep = self._open[name] = Episode(name, t, message, message)
                    self.episodes.append(ep)
                else:
                    ep.message = message
            elif ep is not None:
                ep.until = t
                del self._open[name]

    def _counts(self, ep: Episode, loop_t0: float, now: float) -> bool:
        if ep.since >= loop_t0:
            return True
        end = loop_t0 + self.grace_s
        return now >= end and (ep.until is None or ep.until > end)

    def due(self, loop_t0: float, now: float) -> list[str]:
        """Descriptions of the episodes that fail the run and were not returned before
        (``now``: monotonic s); marks them reported."""
        out = []
        with self._lock:
            for ep in self.episodes:
                if ep.reported or not self._counts(ep, loop_t0, now):
                    continue
                ep.reported = True
                if ep.since >= loop_t0:
                    out.append(f"{ep.name} reported ERROR: {ep.first_message}")
                else:
                    out.append(f"{ep.name} has been in ERROR since before the loop started ({loop_t0 - ep.since:.1f} s before it), "
                               f"still {self.grace_s:g} s after: {ep.message}")
        return out

    def open_now(self) -> str:
        """'; in ERROR now: NAME: MSG, ...' of the open episodes ('' if none): why a loop may never start."""
        with self._lock:
            eps = [f"{ep.name}: {ep.message}" for ep in self._open.values()]
        return "; in ERROR now: " + ", ".join(eps) if eps else ""

    def pending(self, loop_t0: float, now: float) -> bool:
        """True while an episode from before ``loop_t0`` is open and its grace is not over:
        the run's end waits for it (a short lockstep run may end within the grace)."""
        with self._lock:
            return now < loop_t0 + self.grace_s and any(ep.since < loop_t0 for ep in self._open.values())
