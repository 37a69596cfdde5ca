"""SIGINT trials on the lockstep graph, shared by tests/faults/test_faults_shutdown_sigint.py
and bench/bench_sigint.py.

One trial: the four processes of ``launch_rig``'s lockstep graph (recorder, cekf, pid, then
plant, with launch_rig's own command lines from heli_bringup.launcher.graph) started as
a shell would start them (``node &`` in a script: SIGINT inherited as ignored, set with
``preexec_fn``) or normally; once samples flow, SIGINT to one of them after a random
number of further /clock messages (a random moment of the running loop), then SIGINT to
the others in the launcher's stop order. Every process must exit 0 with no traceback in
its log.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from heli_bringup import launcher
from heli_msgs_py import dds
from heli_msgs_py import topics as T

GRAPH = (T.RECORDER_NODE, T.ESTIMATOR_NODE, T.CONTROLLER_NODE, T.PLANT_NODE)  # start order
STOP_ORDER = (T.PLANT_NODE, T.CONTROLLER_NODE, T.ESTIMATOR_NODE, T.RECORDER_NODE)  # launch_rig's


@dataclass
class Outcome:
    """What one process of a trial did."""

    name: str
    rc: int | None
    traceback: bool
    log: Path

    @property
    def clean(self) -> bool:
        """Exit 0 and no traceback."""
        return self.rc == 0 and not self.traceback


@dataclass
class Trial:
    """One trial's result: the interrupted node, when, and every process's outcome."""

    target: str
    ignore_sigint: bool
    clocks_before: int
    outcomes: dict[str, Outcome] = field(default_factory=dict)

    @property
    def target_clean(self) -> bool:
        return self.outcomes[self.target].clean

    def describe(self) -> str:
        mode = "SIGINT ignored (shell &)" if self.ignore_sigint else "normal"
        per = ", ".join(f"{o.name} rc {o.rc}{' TRACEBACK' if o.traceback else ''}" for o in self.outcomes.values())
        return f"{mode}: SIGINT to {self.target} after {self.clocks_before} /clock: {per}"


def graph_specs(bag: Path) -> dict[str, launcher.NodeSpec]:
    """launch_rig's lockstep graph (a long scenario: it runs until stopped)."""
    nodes, src = launcher.graph(launcher.parse(["--duration", "100000"]), bag)
    return {s.name: s for s in [*nodes, src]}


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def start(spec: launcher.NodeSpec, env: dict[str, str], log: Path, ignore_sigint: bool) -> subprocess.Popen:
    """Start one node in its own process group; SIGINT ignored in the child if asked (as ``&``
    in a non-interactive shell does)."""
    with open(log, "wb") as f:
        return subprocess.Popen(spec.argv(), stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                start_new_session=True, preexec_fn=_ignore_sigint if ignore_sigint else None)


def run_trial(watch, domain: int, work: Path, target: str, ignore_sigint: bool, rng: random.Random,
              max_extra_clocks: int = 60, timeout: float = 60.0) -> Trial:
    """One trial (module docstring). ``watch`` is a BackgroundNode in ``domain`` (the tests'
    probe); ``work`` an empty folder for the bag and the logs."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    clocks = [0]

    def on_clock(_m) -> None:
        clocks[0] += 1

    sub = watch.node.create_subscription(Clock, T.CLOCK, on_clock, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    env = dds.ros_env(domain, extra={"RCUTILS_COLORIZED_OUTPUT": "0"})
    specs = graph_specs(work / "bag")
    procs: dict[str, subprocess.Popen] = {}
    logs = {n: work / f"{n}.log" for n in GRAPH}
    trial = Trial(target, ignore_sigint, 0)
    try:
        for name in GRAPH:
            procs[name] = start(specs[name], env, logs[name], ignore_sigint)
        _wait(lambda: clocks[0] >= 5 or _dead(procs), timeout, "samples flowing (5 /clock)")
        if dead := _dead(procs):
            raise AssertionError(f"{dead} exited before the trial: {logs[dead].read_text(errors='replace')[-3000:]}")
        n0 = clocks[0] + rng.randint(0, max_extra_clocks)  # a random moment of the running loop
        _wait(lambda: clocks[0] >= n0, timeout, f"{n0} /clock")
        trial.clocks_before = clocks[0]
        order = [target, *(n for n in STOP_ORDER if n != target)]
        for name in order:
            p = procs[name]
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGINT)
            try:
                rc = p.wait(20.0)
            except subprocess.TimeoutExpired:
                rc = None  # did not stop: killed below, counted as not clean
            trial.outcomes[name] = Outcome(name, rc, False, logs[name])
    finally:
        for p in procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait(10.0)
        watch.node.destroy_subscription(sub)
    for o in trial.outcomes.values():
        o.traceback = "Traceback" in o.log.read_text(errors="replace")
    return trial


def _dead(procs: dict[str, subprocess.Popen]) -> str:
    return next((n for n, p in procs.items() if p.poll() is not None), "")


def _wait(cond, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.01)
