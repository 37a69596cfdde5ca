"""Real-time mode at 50 Hz: latency, misses and memory of every node over a long run.

    source scripts/env.sh && python bench/bench_realtime.py [--duration 600] [--sample 5] [--out DIR] [--cpu-latency-us 0]

Runs ``launch_rig --realtime --duration D`` (the whole graph as processes), samples the
resident set size (VmRSS) of each node process (children of launch_rig, named by their
``__node:=`` argument) every ``--sample`` s, then prints from the review: sensor-to-command
latency p50/p99/max (recorder wall clock; target p99 < 5 ms) and missed samples
(target 0), and per node the RSS after warm-up (first 10 % of the run), at the end, the
maximum, and the least-squares slope in MiB/min (target: no growth).

Beside the run, bench/vcpu_stalls.py records every interval in which a CPU of this
machine did not run (a VM whose vCPUs the host stops); the latency is then also given for
the samples whose loop (imu sent -> command sent) no such stall touched, and the missed
samples are split by whether a stall fell within the sample period before the miss.
The run holds a PM QoS CPU latency request of 0 us (launch_rig --cpu-latency-us) unless
``--cpu-latency-us -1``.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "install" / "heli_bringup" / "lib" / "heli_bringup" / "launch_rig"


def children(ppid: int) -> dict[str, int]:
    """{node name: pid} of the processes whose parent is ``ppid``."""
    out: dict[str, int] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            if int(stat.rsplit(")", 1)[1].split()[1]) != ppid:
                continue
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError, IndexError):
            continue
        names = [c.decode()[len("__node:="):] for c in cmd if c.startswith(b"__node:=")]
        if names:
            out[names[0]] = int(d.name)
    return out


def rss_mib(pid: int) -> float | None:
    """VmRSS of ``pid`` in MiB."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def sleep_jitter(seconds: float = 10.0, period: float = 0.02) -> tuple[float, float, float]:
    """Baseline of this machine: lateness (ms p50, p99, max) of a bare 50 Hz sleep loop,
    no ROS, nothing else of ours running. No node can wake more punctually than this."""
    import numpy as np

    t0 = time.monotonic()
    late = []
    for k in range(round(seconds / period)):
        due = t0 + (k + 1) * period
        while (left := due - time.monotonic()) > 0:
            time.sleep(left)
        late.append((time.monotonic() - due) * 1e3)
    return float(np.median(late)), float(np.percentile(late, 99)), float(np.max(late))


def loop_windows(bag: Path) -> np.ndarray:
    """(N, 3) int64 per answered sample, in stamp order: stamp, imu send ns, command send ns
    (DDS source timestamps, wall clock): the pairs the review's latency is computed from."""
    from heli_bringup import metrics as M
    from heli_bringup import review
    from heli_msgs_py import topics as T

    imu_topic, cmd_topic = T.absolute(T.IMU_RAW), T.absolute(T.ACTUATOR_CMD)
    run = review.load(bag, progress=False, topics=[imu_topic, cmd_topic])
    sst, sl, _ = run.series[imu_topic].arrays()
    cst, cl, _ = run.series[cmd_topic].arrays()
    ic, isamp = M.match_stamps(cst, sst)
    w = np.stack([sst[isamp], sl[isamp], cl[ic]], axis=1).reshape(-1, 3)
    return w[np.argsort(w[:, 0], kind="stable")]


def touched(windows: np.ndarray, stalls: list[tuple[int, int]], before_ns: int = 0) -> np.ndarray:
    """Per window [imu send - before_ns, command send]: does any stall interval overlap it?"""
    if not stalls or windows.size == 0:
        return np.zeros(len(windows), dtype=bool)
    iv = np.array(sorted(stalls), dtype=np.int64)
    ends_max = np.maximum.accumulate(iv[:, 1])
    lo, hi = windows[:, 1] - before_ns, windows[:, 2]
    # last stall starting before hi; overlap if the running max end of those reaches past lo
    j = np.searchsorted(iv[:, 0], hi, side="left") - 1
    return (j >= 0) & (ends_max[np.clip(j, 0, None)] > lo)


def late_commands(windows: np.ndarray, stalls: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Per loop window: was its command late (sent after the next sample went out), and did a
    CPU stall touch it (within 20 ms before or during the loop)?"""
    nxt = np.full(len(windows), np.iinfo(np.int64).max)
    nxt[:-1] = windows[1:, 1]
    return windows[:, 2] > nxt, touched(windows, stalls, before_ns=20_000_000)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=600.0, help="s of (real) time")
    ap.add_argument("--sample", type=float, default=5.0, help="RSS sampling period, s")
    ap.add_argument("--out", default="", help="run folder (default: a temporary one)")
    ap.add_argument("--baseline", type=float, default=10.0, help="s of the bare sleep-loop jitter baseline (0: skip)")
    ap.add_argument("--cpu-latency-us", type=int, default=0,
                    help="launch_rig --cpu-latency-us (PM QoS request held for the run; -1 = none)")
    a = ap.parse_args()
    base = sleep_jitter(a.baseline) if a.baseline > 0 else None
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_realtime_")) / "run"
    stalls_file = out.parent / f"{out.name}_vcpu_stalls.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    census = subprocess.Popen([sys.executable, str(ROOT / "bench" / "vcpu_stalls.py"), "--duration", str(a.duration + 20.0),
                               "--out", str(stalls_file)], stdout=subprocess.PIPE, text=True)
    p = subprocess.Popen([str(LAUNCH), "--realtime", "--duration", str(a.duration), "--out", str(out),
                          "--cpu-latency-us", str(a.cpu_latency_us), "--on-error", "report"],  # a stale moment is measured, not fatal
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    series: dict[str, list[tuple[float, float]]] = defaultdict(list)
    t0 = time.monotonic()
    lines: list[str] = []
    import threading

    reader = threading.Thread(target=lambda: lines.extend(iter(p.stdout.readline, "")), daemon=True)
    reader.start()
    while p.poll() is None:
        now = time.monotonic() - t0
        for name, pid in children(p.pid).items():
            r = rss_mib(pid)
            if r is not None:
                series[name].append((now, r))
        time.sleep(a.sample)
    reader.join(timeout=5)
    census_lines = census.communicate(timeout=a.duration + 120.0)[0].strip().splitlines()
    sys.stdout.write("".join(lines))
    print(f"\n=== bench_realtime: {a.duration:.0f} s at 50 Hz, real-time pacing ===")
    mj = out / "report" / "metrics.json"
    if mj.exists():
        res = json.loads(mj.read_text())
        lp = res.get("loop", {})
        la = lp.get("latency_ms", {})
        p99 = la.get("p99")
        if base:
            print(f"machine baseline    : bare 50 Hz sleep loop lateness p50 {base[0]:.3f} p99 {base[1]:.3f} max {base[2]:.3f} ms")
        print(f"latency (ms)        : p50 {la.get('p50')}  p99 {p99}  max {la.get('max')}  n {la.get('n')}"
              f"   (target p99 < 5) -> {'OK' if p99 is not None and p99 < 5 else 'FAIL'}")
        print(f"missed samples      : {lp.get('missed_samples')} (gaps {lp.get('sample_gaps')}, reported {lp.get('reported_misses')},"
              f" late commands {lp.get('late_commands')}, unanswered {lp.get('unanswered_samples')})")
        print(f"checks              : {res.get('checks')}")
        print("CPU stalls beside the run (bench/vcpu_stalls.py, >= 4 ms without running a ready sleeper):")
        for line in census_lines:
            print(f"  {line}")
        if stalls_file.exists() and (out / "bag").exists():
            st = [tuple(x) for iv in json.loads(stalls_file.read_text()).values() for x in iv]
            w = loop_windows(out / "bag")
            lat = (w[:, 2] - w[:, 1]) * 1e-6
            hit = touched(w, st)
            free = lat[~hit]
            if free.size:
                print(f"latency, loops no stall touched: p50 {np.percentile(free, 50):.3f}  p99 {np.percentile(free, 99):.3f}"
                      f"  max {free.max():.3f} ms  (n {free.size} of {lat.size}; {hit.sum()} touched, their p50"
                      f" {np.percentile(lat[hit], 50) if hit.any() else float('nan'):.3f} ms)")
            # a late command (answer after the next sample went out): was a stall in its period?
            late, near = late_commands(w, st)
            print(f"late commands       : {late.sum()}, of them with a CPU stall within 20 ms before or during"
                  f" their loop: {(late & near).sum()}")
    m = re.search(r"ran ([\d.]+) s of sim time in ([\d.]+) s wall", "".join(lines))
    if m:
        print(f"sim / wall          : {m.group(1)} s / {m.group(2)} s")
    print("RSS per node (MiB)  : after warm-up, end, max, slope MiB/min")
    for name, pts in sorted(series.items()):
        t = np.array([x for x, _ in pts])
        r = np.array([y for _, y in pts])
        warm = t >= 0.1 * t[-1] if t.size else t
        if warm.sum() >= 2:
            slope = float(np.polyfit(t[warm] / 60.0, r[warm], 1)[0])
            print(f"  {name:10s}: {r[warm][0]:8.1f} {r[-1]:8.1f} {r.max():8.1f} {slope:+8.3f}  ({warm.sum()} samples)")
        else:
            print(f"  {name:10s}: too few samples ({len(pts)})")
    print(f"launch_rig rc       : {p.returncode}; run folder {out}")
    return 0 if p.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
