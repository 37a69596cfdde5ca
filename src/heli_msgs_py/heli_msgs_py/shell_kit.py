"""The node-shell kit: what the role shells (controller_node, the estimator node) share, pure part
(no rclpy; the clock-jump watch is heli_msgs_py.shell_clock).

One place for each constant: the default and range of ``stamp_window`` (s) and of
``diagnostics_period`` (s, steady clock), the parameter specs built from them, and the health
rules of one diagnostics window (:func:`loop_health`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

from heli_msgs_py import diagnostics as diag
from heli_msgs_py import stamps
from heli_msgs_py.spec import Spec, in_range

STAMP_WINDOW = 1.0  # s: default accepted |input stamp - node clock|
DIAGNOSTICS_PERIOD = 1.0  # s (steady clock): default period of /diagnostics
DIAGNOSTICS_PERIOD_RANGE = (0.05, 60.0)  # s, steady clock


def stamp_window_spec(inputs: str) -> Spec:
    """The ``stamp_window`` parameter of a shell whose ``inputs`` are checked against its clock."""
    return Spec("stamp_window", STAMP_WINDOW, f"s: {inputs} stamps further than this ahead of or behind the node clock are rejected",
                in_range(*stamps.WINDOW_RANGE_S))


def diagnostics_period_spec(name: str = "diagnostics_period") -> Spec:
    """The period of /diagnostics (s, steady clock: it keeps coming while sim time stands still)."""
    return Spec(name, DIAGNOSTICS_PERIOD, "period of /diagnostics (s, steady clock: also while sim time stands still)",
                in_range(*DIAGNOSTICS_PERIOD_RANGE))


def idle_s(last_input_monotonic: float | None) -> float:
    """Wall s since the last input (time.monotonic()), inf when none came yet."""
    return math.inf if last_input_monotonic is None else time.monotonic() - last_input_monotonic


def loop_health(received: int, answered: int, answered_total: int, idle: float, inputs: str, waiting_for: str,
                rejected: Mapping[str, int], rejecting: str, restarted: Mapping[str, int], phase: str = "running") -> tuple[Any, str]:
    """(level, message) of a role shell over one diagnostics window (README.md "Diagnostics levels"),
    after the shell's own ERROR rules (non-finite output, stale input):
    ERROR when ``received`` inputs came in the window and none was ``answered``; WARN while nothing was
    answered yet (``waiting_for``), while no input came for ``idle`` s, while rejecting (``rejecting``:
    the message) or after restarts; else OK with ``phase``. ``inputs``: the plural noun of one input."""
    if received and not answered:
        return diag.ERROR, f"output stopped: {received} {inputs}, none answered (rejected {dict(rejected)})"
    if answered_total == 0:
        return diag.WARN, f"waiting for {waiting_for}"
    if not received:
        return diag.WARN, f"waiting: no {inputs.rstrip('s')} for {idle:.1f} s"
    if rejected:
        return diag.WARN, rejecting
    if restarted:
        return diag.WARN, f"{phase}, restarted {dict(restarted)}"
    return diag.OK, phase


class ReaderWait:
    """A node's start held until its publishers have matched readers (launch_rig's start counts:
    interface_node's start_subscribers, hil_node's start_truth_subscribers). ``wanted``: (topic,
    publisher, readers) -- anything with ``get_subscription_count()`` -- those asking for 0 left
    out; with none left it is not waiting at all. Times are monotonic wall ns."""

    def __init__(self, wanted: list[tuple[str, Any, int]]) -> None:
        self.wanted = [w for w in wanted if w[2] > 0]
        self.since_ns: int | None = time.monotonic_ns() if self.wanted else None
        self.timed_out = False  # the timeout was reported (once)

    @property
    def waiting(self) -> bool:
        return self.since_ns is not None

    def held_s(self) -> float:
        """s waited so far (0 once started)."""
        return 0.0 if self.since_ns is None else (time.monotonic_ns() - self.since_ns) / 1e9

    def text(self) -> str:
        """'<matched> of <wanted> <topic> readers, ...' now."""
        return ", ".join(f"{pub.get_subscription_count()} of {n} {topic} readers" for topic, pub, n in self.wanted)

    def poll(self, timeout_s: float) -> str:
        """One look: 'matched' the first time every publisher has its readers (the wait ends;
        :meth:`held_s` before the call is how long it took), 'timeout' the first time the wait is
        over ``timeout_s``, else '' (also once started)."""
        if self.since_ns is None:
            return ""
        if all(pub.get_subscription_count() >= n for _, pub, n in self.wanted):
            self.since_ns = None
            return "matched"
        if not self.timed_out and self.held_s() > timeout_s:
            self.timed_out = True
            return "timeout"
        return ""
