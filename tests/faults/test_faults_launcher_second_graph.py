"""Fault: a second graph in a ROS domain that already has one (issue 11 item 9, last sentence).

Before: two launchers in one ROS_DOMAIN_ID both ran and recorded each other's messages.
Now the second one starts nothing and exits 3 with one line saying why: another launch_rig
holds the domain (its lock), or live graph nodes answer there (discovery, then a
parameter-service call), while a node killed a moment ago (a stale discovery entry) does
not count. The first run is unaffected and stops on SIGINT with exit 0, in order."""

from __future__ import annotations

import signal

import pytest
from faults.launcher_runs import clock_counter, domain, graph_pids, launch_argv, wait_until
from mcap.reader import make_reader

pytestmark = pytest.mark.node


def _refusal(procs, out, name: str) -> str:
    # a longer discovery window than the default 3 s: this shared machine's load can delay discovery
    second = procs.start(name, launch_argv(out, "--discovery-window", "8"))
    assert second.wait(60.0) == 3, second.log()
    lines = [ln for ln in second.log().splitlines() if ln.strip()]
    assert len(lines) == 1 and "refused" in lines[0] and f"ROS_DOMAIN_ID={domain()}" in lines[0], lines
    assert not (out / "logs").exists() and not graph_pids(domain(), second.popen.pid)  # started nothing
    return lines[0]


def test_faults_launcher_second_launcher_in_domain_refused(procs, probe, tmp_path):
    clocks = clock_counter(probe.node)
    first = procs.start("launch_rig", launch_argv(tmp_path / "first"))
    wait_until(lambda: clocks[0] >= 20 or not first.alive(), 120, "samples flowing in the first run")
    assert first.alive(), first.log()
    line = _refusal(procs, tmp_path / "second", "launch_rig_second")
    assert "another launch_rig" in line
    n = clocks[0]
    wait_until(lambda: clocks[0] > n + 20, 60, "the first run's loop still going")
    first.signal(signal.SIGINT)
    assert first.wait(60.0) == 0, first.log()
    log = first.log()
    stopped = [ln.split()[2].rstrip(":") for ln in log.splitlines() if ln.startswith("[launch_rig] stopped ")]
    assert stopped == ["plant", "pid", "cekf", "recorder"], log  # the loop quiesces first, the bag closes last
    assert all(ln.endswith("exit code 0") for ln in log.splitlines() if ln.startswith("[launch_rig] stopped ")), log
    with open(tmp_path / "first" / "bag" / "bag.mcap", "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) > 0


def test_faults_launcher_graph_nodes_in_domain_refused_stale_ones_not(procs, probe, tmp_path):
    """Nodes not started by a launcher (no lock) are found by discovery; once killed with
    SIGKILL (stale in discovery for their lease) they no longer block a run."""
    pid = procs.node("heli_controller", "pid_node", "-r", "__ns:=/heli", "-r", "__node:=pid")
    wait_until(lambda: ("pid", "/heli") in probe.node.get_node_names_and_namespaces(), 30, "pid_node discovered")
    line = _refusal(procs, tmp_path / "refused", "launch_rig_refused")
    assert "/heli/pid" in line and "running graph" in line
    pid.signal(signal.SIGKILL)
    pid.wait(10.0)
    assert ("pid", "/heli") in probe.node.get_node_names_and_namespaces()  # still in discovery (lease)
    ok = procs.start("launch_rig_after_kill", launch_argv(tmp_path / "after", duration=2.0))
    assert ok.wait(180.0) == 0, ok.log()
    assert "ran 2.00 s of sim time" in ok.log()
