"""Fault: SIGKILL of launch_rig while the lockstep loop runs (issue 11 item 8).

Before: the four nodes lived on with PPID 1. Now every child gets SIGTERM from the kernel
(PR_SET_PDEATHSIG) and the nodes also watch the launcher's pid (HELI_PARENT_PID), so no
process of the graph is left and the recorder still closes its bag."""

from __future__ import annotations

import os
import signal

import pytest
from faults.launcher_runs import clock_counter, cmdline, domain, graph_pids, launch_argv, wait_until
from mcap.reader import make_reader

pytestmark = pytest.mark.node


def test_faults_launcher_sigkill_leaves_no_process(procs, probe, tmp_path):
    clocks = clock_counter(probe.node)
    out = tmp_path / "run"
    rig = procs.start("launch_rig", launch_argv(out))
    wait_until(lambda: clocks[0] >= 20 or not rig.alive(), 120, "samples flowing (20 /clock)")
    assert rig.alive(), rig.log()
    pids = graph_pids(domain(), rig.popen.pid)
    assert len(pids) >= 4, [cmdline(p) for p in pids]  # recorder, cekf, pid, plant
    os.kill(rig.popen.pid, signal.SIGKILL)
    assert rig.wait(10.0) == -signal.SIGKILL
    left = []
    try:
        wait_until(lambda: not graph_pids(domain(), rig.popen.pid), 20, "every process of the graph to exit")
    except TimeoutError:
        left = [f"{p}: {cmdline(p)}" for p in graph_pids(domain(), rig.popen.pid)]
        for p in graph_pids(domain(), rig.popen.pid):
            os.kill(p, signal.SIGKILL)
    assert not left, f"processes left after the launcher's SIGKILL: {left}"
    # orderly, not killed: the recorder closed its bag (readable by the standard mcap reader)
    rec_log = (out / "logs" / "recorder.log").read_text(errors="replace")
    assert "bag closed" in rec_log and "Traceback" not in rec_log, rec_log[-3000:]
    with open(out / "bag" / "bag.mcap", "rb") as f:
        n = sum(1 for _ in make_reader(f).iter_messages())
    assert n > 0
