"""Census of the times this machine's CPUs do not run a ready process (no ROS involved).

    python bench/vcpu_stalls.py [--duration 15] [--out stalls.json] [--threshold-ms 4]

One process per CPU, pinned to it, sleeps 1 ms at a time and records every wake-up that
comes more than ``--threshold-ms`` after the previous one: an interval in which that CPU
ran nothing of its own for a ready, high-priority-enough sleeper (on a VM: the hypervisor
did not run the vCPU). Intervals are in wall-clock ns (time.time_ns, the clock of DDS
source timestamps), so bench_realtime can tell which loop samples a stall touched.
Prints per CPU: count, total, share of wall time, longest; and how many overlap on all CPUs.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time


def watch(cpu: int, duration: float, threshold_ns: int, q: mp.Queue) -> None:
    """Record (start_ns, end_ns) of every over-long sleep on ``cpu``."""
    os.sched_setaffinity(0, {cpu})
    out = []
    last = time.time_ns()
    end = last + int(duration * 1e9)
    while last < end:
        time.sleep(0.001)
        now = time.time_ns()
        if now - last > threshold_ns:
            out.append((last + 1_000_000, now))  # the 1 ms asked for is not a stall
        last = now
    q.put((cpu, out))


def census(duration: float, threshold_ms: float = 4.0) -> dict[int, list[tuple[int, int]]]:
    """{cpu: [(start_ns, end_ns), ...]} over ``duration`` s, all CPUs at once."""
    cpus = sorted(os.sched_getaffinity(0))
    q: mp.Queue = mp.Queue()
    procs = [mp.Process(target=watch, args=(c, duration, int(threshold_ms * 1e6), q), daemon=True) for c in cpus]
    for p in procs:
        p.start()
    res = dict(q.get() for _ in procs)
    for p in procs:
        p.join()
    return res


def summary(stalls: dict[int, list[tuple[int, int]]], duration: float) -> list[str]:
    """Lines: per CPU count / total / share / longest, and stalls common to all CPUs."""
    lines = []
    for cpu, iv in sorted(stalls.items()):
        tot = sum(e - s for s, e in iv) * 1e-6
        longest = max((e - s for s, e in iv), default=0) * 1e-6
        share = tot / (10 * duration)  # ms / (duration s * 1000) * 100 %
        lines.append(f"cpu{cpu}: {len(iv)} stalls, {tot:.0f} ms in all ({share:.1f} % of wall time), longest {longest:.1f} ms")
    lists = list(stalls.values())
    if len(lists) > 1:
        common = [(s, e) for s, e in lists[0] if all(any(s2 < e and s < e2 for s2, e2 in other) for other in lists[1:])]
        lines.append(f"on every CPU at once: {len(common)} of cpu{min(stalls)}'s stalls (the whole VM stopped)")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=15.0, help="s")
    ap.add_argument("--threshold-ms", type=float, default=4.0, help="a wake-up later than this after the last one is a stall")
    ap.add_argument("--out", default="", help="JSON file for the intervals")
    a = ap.parse_args()
    st = census(a.duration, a.threshold_ms)
    if a.out:
        with open(a.out, "w") as f:
            json.dump({str(k): v for k, v in st.items()}, f)
    print("\n".join(summary(st, a.duration)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
