"""Faults around launch_rig's children (issue 11, clean shutdown): a child that dies or a
/diagnostics ERROR while the loop runs -> the launcher names it and exits 1, stopping the
rest in order; SIGTERM to the launcher -> the graph stops in order, exit 0."""

from __future__ import annotations

import os
import re
import signal

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from faults.launcher_runs import clock_counter, cmdline, domain, graph_pids, launch_argv, wait_until

from heli_msgs_py import diagnostics as diag
from heli_msgs_py import topics as T

pytestmark = pytest.mark.node

ORDER = ["plant", "pid", "cekf", "recorder"]  # plant first (the loop quiesces), recorder last (the bag closes)


def _running(procs, probe, out):
    clocks = clock_counter(probe.node)
    rig = procs.start("launch_rig", launch_argv(out))
    wait_until(lambda: clocks[0] >= 20 or not rig.alive(), 120, "samples flowing (20 /clock)")
    assert rig.alive(), rig.log()
    return rig


def _stopped(log: str) -> list[tuple[str, str]]:
    """(node, exit code) of the launcher's 'stopped' lines, in order."""
    return [(ln.split()[2].rstrip(":"), ln.split()[-1]) for ln in log.splitlines() if ln.startswith("[launch_rig] stopped ")]


def test_faults_launcher_child_killed_is_named(procs, probe, tmp_path):
    rig = _running(procs, probe, tmp_path / "run")
    victim = next(p for p in graph_pids(domain(), rig.popen.pid) if "controller_node" in cmdline(p))
    os.kill(victim, signal.SIGKILL)
    assert rig.wait(60.0) == 1, rig.log()
    log = rig.log()
    assert "FAILED: node pid (heli_controller/controller_node) died with exit code -9" in log, log
    assert _stopped(log) == [("plant", "0"), ("cekf", "0"), ("recorder", "0")], log  # the rest, in order, cleanly
    assert "[launch_rig] had exited pid: exit code -9" in log, log


def test_faults_launcher_error_in_diagnostics_fails_the_run(procs, probe, tmp_path):
    """An ERROR status on /diagnostics while the loop runs (here from an independent
    publisher) stops the run: named, exit 1, the graph stopped in order."""
    rig = _running(procs, probe, tmp_path / "run")
    pub = probe.publisher(DiagnosticArray, T.DIAGNOSTICS)
    sent = [0]

    def injected_and_stopped() -> bool:
        # sent again, under a new status name each time, until the launcher acts: one message could
        # precede the launcher's match of this writer, or its first /clock (an ERROR counts from the
        # loop's start, once per status name and episode)
        if rig.alive():
            sent[0] += 1
            st = diag.status(f"rogue: controller {sent[0]}", "test", diag.ERROR, "output stopped (injected)", {})
            pub.publish(diag.array(0, [st]))
        return not rig.alive()

    wait_until(injected_and_stopped, 60.0, "launch_rig to stop on the injected ERROR", poll=0.5)
    assert rig.wait(10.0) == 1, rig.log()
    log = rig.log()
    assert re.search(r"FAILED: rogue: controller \d+ reported ERROR: output stopped \(injected\)", log), log
    assert _stopped(log) == [(n, "0") for n in ORDER], log


def test_faults_launcher_sigterm_stops_graph_in_order(procs, probe, tmp_path):
    rig = _running(procs, probe, tmp_path / "run")
    children = graph_pids(domain(), rig.popen.pid)
    os.kill(rig.popen.pid, signal.SIGTERM)
    assert rig.wait(60.0) == 0, rig.log()
    log = rig.log()
    assert "SIGTERM: stopping the graph" in log and "FAILED" not in log, log
    assert _stopped(log) == [(n, "0") for n in ORDER], log
    assert not [p for p in children if p in graph_pids(domain(), rig.popen.pid)]
