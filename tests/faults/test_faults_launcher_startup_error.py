"""A /diagnostics status already in ERROR before the loop starts (a rig interface whose device
is missing, a controller with a bad config) and still in ERROR the start-up grace
(heli_bringup.error_watch.STARTUP_ERROR_GRACE_S) after the loop's first /clock fails the run:
named "since before the loop started", exit 1. One that clears within the grace does not.
The statuses come from the test's own publisher, sent from before the plant's first /clock
and through the run."""

from __future__ import annotations

import re

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from faults.launcher_runs import clock_counter, launch_argv

from harness import wait_for
from heli_bringup.error_watch import STARTUP_ERROR_GRACE_S
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import topics as T

pytestmark = pytest.mark.node

STAYS = "rogue: board link"
STAYS_MSG = "device /dev/ttyHELI_MISSING not found (injected)"
RECOVERS = "rogue: controller config"


def _watcher_matched(probe, pub) -> bool:
    """launch_rig's watcher (node /heli/launch_rig) reads /diagnostics and our writer matched a reader."""
    readers = probe.node.get_subscriptions_info_by_topic(T.DIAGNOSTICS)
    return any(i.node_name == "launch_rig" for i in readers) and pub.get_subscription_count() >= 1


def _start(procs, probe, out, *extra, duration=1000.0):
    """launch_rig started and its watcher matched to our /diagnostics writer before any /clock."""
    clocks = clock_counter(probe.node)
    pub = probe.publisher(DiagnosticArray, T.DIAGNOSTICS)
    rig = procs.start("launch_rig", launch_argv(out, *extra, duration=duration))
    wait_for(lambda: _watcher_matched(probe, pub) or not rig.alive(), 60.0, "launch_rig's /diagnostics reader")
    assert rig.alive(), rig.log()
    assert clocks[0] == 0, "the plant ticked before the ERROR could be sent: nothing tested"
    return rig, pub, clocks


def _stays_line() -> str:
    return (rf"{re.escape(STAYS)} has been in ERROR since before the loop started \(\d+\.\d s before it\), "
            rf"still {STARTUP_ERROR_GRACE_S:g} s after: {re.escape(STAYS_MSG)}")


def test_faults_launcher_error_from_before_the_loop_that_stays_stops_the_run(procs, probe, tmp_path):
    rig, pub, clocks = _start(procs, probe, tmp_path / "run")

    def sent_until_stopped() -> bool:
        if rig.alive():
            pub.publish(diag.array(0, [diag.status(STAYS, "test", diag.ERROR, STAYS_MSG, {})]))
        return not rig.alive()

    wait_for(sent_until_stopped, 120.0, "launch_rig to stop on the persisting start-up ERROR", poll=0.2)
    assert rig.wait(10.0) == 1, rig.log()
    log = rig.log()
    assert re.search("FAILED: " + _stays_line(), log), log
    assert clocks[0] > 0, log  # the loop ran: the ERROR outlived its start


def test_faults_launcher_startup_error_report_mode_waits_the_grace(procs, probe, tmp_path):
    """--on-error report on a 2 s scenario (lockstep: over in well under the grace): the end waits
    for the grace; the status that clears within it is not reported, the one that stays is
    printed once and fails the run."""
    rig, pub, _ = _start(procs, probe, tmp_path / "run", "--on-error", "report", duration=2.0)
    waiting = "scenario ended with a status in ERROR since before the loop started"

    def sent_until_done() -> bool:
        if rig.alive():
            # RECOVERS is in ERROR until the scenario has ended (after the loop started, within the grace)
            ok = waiting in rig.log()
            pub.publish(diag.array(0, [diag.status(STAYS, "test", diag.ERROR, STAYS_MSG, {}),
                                       diag.status(RECOVERS, "test", diag.OK if ok else diag.ERROR,
                                                   "configured" if ok else "bad gains (injected)", {})]))
        return not rig.alive()

    wait_for(sent_until_done, 120.0, "launch_rig to finish the short scenario", poll=0.2)
    assert rig.wait(10.0) == 1, rig.log()
    log = rig.log()
    assert waiting in log, log
    assert len(re.findall(_stays_line() + r" \(--on-error report: the run goes on, and fails\)", log)) == 1, log
    assert re.search("FAILED: " + _stays_line(), log), log
    assert RECOVERS not in log, log
