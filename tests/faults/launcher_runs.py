"""Helpers for the launcher fault tests (tests/faults/test_faults_launcher_*.py) and
bench/bench_launcher_kill.py: start launch_rig, wait until samples flow, find its processes."""

from __future__ import annotations

import os
import time
from pathlib import Path

from heli_bringup.process_guard import processes_with_env
from heli_msgs_py import topics as T
from heli_msgs_py.executor import PARENT_PID_ENV

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_RIG = ROOT / "install" / "heli_bringup" / "lib" / "heli_bringup" / "launch_rig"


def launch_argv(out: Path, *extra: str, duration: float = 1000.0) -> list[str]:
    """launch_rig, lockstep, no review, CPUs left alone (a long scenario unless ``duration``)."""
    return [str(LAUNCH_RIG), "--duration", str(duration), "--out", str(out), "--no-review", "--cpu-latency-us", "-1", *extra]


def graph_pids(domain: int, launcher_pid: int) -> list[int]:
    """Live processes started by that launcher (its children and their children): their
    environment holds the run's ROS_DOMAIN_ID and HELI_PARENT_PID = the launcher's pid."""
    return processes_with_env({"ROS_DOMAIN_ID": str(domain), PARENT_PID_ENV: str(launcher_pid)})


def clock_counter(node) -> list[int]:
    """A /clock subscription on ``node`` (an rclpy node); returns a one-element list of the count."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    n = [0]

    def cb(_m) -> None:
        n[0] += 1

    node.create_subscription(Clock, T.CLOCK, cb, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    return n


def wait_until(cond, timeout: float, what: str, poll: float = 0.05):
    """Poll ``cond`` until truthy (returned) or raise TimeoutError after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not (v := cond()):
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(poll)
    return v


def cmdline(pid: int) -> str:
    """Command line of ``pid`` ('' if gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return ""


def domain() -> int:
    return int(os.environ["ROS_DOMAIN_ID"])
