"""Processes left after a SIGKILL of launch_rig while the lockstep loop runs (issue 11 figure).

    source scripts/env.sh && python bench/bench_launcher_kill.py [--trials 5]

Each trial starts launch_rig (lockstep, long scenario, no review), waits until samples flow
(/clock), SIGKILLs the launcher and counts the processes of its graph (environment holds the
run's ROS_DOMAIN_ID and HELI_PARENT_PID = the launcher's pid, from /proc) still alive 20 s
later, and how long the last one took to go. Goal: 0 left.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from faults.launcher_runs import clock_counter, graph_pids, launch_argv, wait_until  # noqa: E402

from heli_msgs_py.background import BackgroundNode  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--deadline", type=float, default=20.0, help="s after the SIGKILL")
    a = ap.parse_args()
    domain = int(os.environ["ROS_DOMAIN_ID"])
    watch = BackgroundNode("bench_launcher_kill")
    clocks = clock_counter(watch.node)
    left_total, times = 0, []
    try:
        for i in range(a.trials):
            with tempfile.TemporaryDirectory(prefix="bench_kill_") as d:
                n0 = clocks[0]
                p = subprocess.Popen(launch_argv(Path(d) / "run"), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     start_new_session=True)
                wait_until(lambda n0=n0, p=p: clocks[0] >= n0 + 20 or p.poll() is not None, 120, "samples flowing")
                before = graph_pids(domain, p.pid)
                t0 = time.monotonic()
                os.kill(p.pid, signal.SIGKILL)
                p.wait()
                while graph_pids(domain, p.pid) and time.monotonic() - t0 < a.deadline:
                    time.sleep(0.02)
                left = graph_pids(domain, p.pid)
                dt = time.monotonic() - t0
                for q in left:
                    os.kill(q, signal.SIGKILL)
                left_total += len(left)
                if not left:
                    times.append(dt)
                print(f"trial {i}: {len(before)} graph processes before the SIGKILL, {len(left)} left after "
                      f"{a.deadline:.0f} s" + ("" if left else f" (all gone {dt:.2f} s after it)"), flush=True)
    finally:
        watch.close()
    print("\n=== bench_launcher_kill ===")
    print(f"processes left after a launcher SIGKILL: {left_total} in {a.trials} trials (goal 0)")
    if times:
        print(f"time until the last one exited: max {max(times):.2f} s, mean {sum(times) / len(times):.2f} s")
    return 0 if left_total == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
