"""Latched fail-safe of interface_node, watching both directions (DESIGN.md "Health, stamps
and fail-safe"; issue 11). Pure state machine on monotonic wall times (ns), no ROS.

The node reports valid sensor samples (:meth:`Watchdog.on_sample`), valid commands
(:meth:`Watchdog.on_command`) and link errors (:meth:`Watchdog.on_link_error`), and calls
:meth:`Watchdog.check` at least until :meth:`Watchdog.deadline_ns` (a supervisor thread), so
a trip never waits for a sample that does not come. ``timeout = timeout_samples * period``
(default 5 x 20 ms = 100 ms at 50 Hz).

States (``outputs`` = what goes on the wire):

- ``waiting``: start. Neutral servos, idle throttle. Not latched (the controller may start
  after the interface). -> ``active`` on a valid command while valid samples are fresh
  (younger than the timeout) and the link is up.
- ``active``: commands drive the servos; the ESC arms (idle for ``esc.arm_s``) and ramps.
  -> ``tripped`` when (a) no valid sample for the timeout (silence, garbage-only lines,
  a dead bus), (b) no valid command for the timeout, (c) a link error (port vanished,
  read or write error).
- ``tripped``: LATCHED fail-safe. Neutral + idle, ESC disarmed. Commands are ignored
  (counted). A reconnect does not leave it. -> ``cleared`` by :meth:`clear` (the operator's
  ``~/clear_failsafe``), accepted only while the link is up and samples are fresh.
- ``cleared``: still neutral + idle. -> ``active`` on the next fresh valid command, which
  starts a new arming sequence (ESC idle for ``esc.arm_s``, then the ramp). A link error
  or a sample timeout here latches again (-> ``tripped``).

``start_latched`` starts in ``tripped`` (an operator must clear before the first command acts).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

WAITING, ACTIVE, TRIPPED, CLEARED = "waiting", "active", "tripped", "cleared"
NS_PER_S = 1_000_000_000


@dataclass
class Watchdog:
    """Fail-safe state machine; ``output_enabled`` says whether commands reach the actuators."""

    timeout_samples: int = 5
    period_s: float = 0.02
    start_latched: bool = False
    state: str = WAITING
    trips: int = 0
    reason: str = ""  # why the latest trip happened
    trip_causes: Counter = field(default_factory=Counter)  # sample_timeout / command_timeout / link_error / start_latched
    ignored_while_latched: int = 0
    last_sample_ns: int | None = None
    last_command_ns: int | None = None
    samples_since_command: int = 0
    trip_ns: int | None = None

    def __post_init__(self) -> None:
        self.set_timing(self.timeout_samples, self.period_s)
        if self.start_latched:
            self._latch(0, "start_latched", "started latched (failsafe.start_latched): clear before the first command acts")

    def set_timing(self, timeout_samples: int, period_s: float) -> None:
        """Change N and the period (live parameters); the running deadlines follow at once."""
        if timeout_samples < 2:  # 1 would trip between a sample and the command answering it
            raise ValueError(f"timeout_samples must be >= 2, got {timeout_samples}")
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.timeout_samples, self.period_s = int(timeout_samples), float(period_s)

    @property
    def timeout_ns(self) -> int:
        """N periods, ns."""
        return round(self.timeout_samples * self.period_s * NS_PER_S)

    @property
    def output_enabled(self) -> bool:
        """True when commands drive the actuators."""
        return self.state == ACTIVE

    @property
    def latched(self) -> bool:
        """True while the fail-safe holds (tripped, or cleared but no fresh command yet)."""
        return self.state in (TRIPPED, CLEARED)

    def samples_fresh(self, now_ns: int) -> bool:
        """A valid sample arrived within the timeout."""
        return self.last_sample_ns is not None and now_ns - self.last_sample_ns <= self.timeout_ns

    def _latch(self, now_ns: int, cause: str, reason: str) -> None:
        self.state = TRIPPED
        self.trips += 1
        self.trip_causes[cause] += 1
        self.reason = reason
        self.trip_ns = now_ns

    # --- inputs -----------------------------------------------------------------------------
    def on_sample(self, now_ns: int) -> None:
        """A valid sensor sample was read at ``now_ns``."""
        self.last_sample_ns = now_ns
        self.samples_since_command += 1

    def on_command(self, now_ns: int, link_up: bool = True) -> tuple[bool, str]:
        """A valid command arrived; return (may drive the outputs, why not)."""
        if self.state == TRIPPED:
            self.ignored_while_latched += 1
            return False, f"fail-safe latched ({self.reason}): call ~/clear_failsafe"
        if self.state in (WAITING, CLEARED):
            if not link_up:
                return False, "link down"
            if not self.samples_fresh(now_ns):
                return False, "no fresh valid sample"
            self.state = ACTIVE
        self.last_command_ns = now_ns
        self.samples_since_command = 0
        return True, ""

    def on_link_error(self, now_ns: int, why: str) -> bool:
        """The link failed (port vanished, read / write error); return True if this trips."""
        if self.state in (ACTIVE, CLEARED):
            self._latch(now_ns, "link_error", f"link error: {why}")
            return True
        return False

    # --- time ---------------------------------------------------------------------------------
    def deadline_ns(self) -> int | None:
        """The time at which :meth:`check` trips if nothing valid arrives (None: nothing to watch)."""
        if self.state == ACTIVE:
            return min(self.last_sample_ns or 0, self.last_command_ns or 0) + self.timeout_ns
        if self.state == CLEARED and self.last_sample_ns is not None:
            return self.last_sample_ns + self.timeout_ns
        return None

    def check(self, now_ns: int) -> str | None:
        """Trip if a timeout expired; return the reason of a new trip, else None."""
        if self.state not in (ACTIVE, CLEARED):
            return None
        t = self.timeout_ns
        ms = t / 1e6
        if self.last_sample_ns is None or now_ns - self.last_sample_ns > t:
            self._latch(now_ns, "sample_timeout", f"no valid sample for {ms:.0f} ms ({self.timeout_samples} periods)")
            return self.reason
        if self.state == ACTIVE and (self.last_command_ns is None or now_ns - self.last_command_ns > t):
            self._latch(now_ns, "command_timeout", f"no valid command for {ms:.0f} ms ({self.timeout_samples} periods)")
            return self.reason
        return None

    # --- operator -----------------------------------------------------------------------------
    def clear(self, now_ns: int, link_up: bool = True) -> tuple[bool, str]:
        """Operator acknowledgement (``~/clear_failsafe``); return (success, message)."""
        if self.state == CLEARED:
            return True, "already cleared, waiting for a fresh command (the ESC re-arms)"
        if self.state != TRIPPED:
            return False, f"fail-safe not tripped (state {self.state})"
        if not link_up:
            return False, "cannot clear: link down"
        if not self.samples_fresh(now_ns):
            return False, "cannot clear: no fresh valid sample"
        self.state = CLEARED
        return True, "fail-safe cleared: outputs resume on the next fresh command, the ESC re-arms from idle"


def stamp_verdict(stamp_ns: int, latest_sample_ns: int | None, max_age_ns: int, max_lead_ns: int) -> str | None:
    """Is a command stamp inside the window around the latest sample stamp?

    A command answers a sample and carries its stamp (DESIGN.md, actuator_cmd), so a valid
    stamp lies in ``[latest - max_age, latest + max_lead]``. Returns None when it does, else
    the kind of rejection: ``no_sample`` (no sample read yet), ``stale`` (answers a sample
    older than ``max_age``; stamp 0 and -2^31 s land here) or ``future`` (ahead of the latest
    sample by more than ``max_lead``; 2^31-1 s lands here).
    """
    if latest_sample_ns is None:
        return "no_sample"
    if stamp_ns < latest_sample_ns - max_age_ns:
        return "stale"
    if stamp_ns > latest_sample_ns + max_lead_ns:
        return "future"
    return None
