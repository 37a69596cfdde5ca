"""Lockstep speed of the whole graph: sim seconds per wall second for the fig. 4.13 scenario.

    source scripts/env.sh && python bench/bench_bringup.py [--duration 60] [--out DIR] [--repeat N]

Runs ``launch_rig`` (plant lockstep, cekf, pid, recorder as processes) and prints the
sim/wall ratio measured by the launcher from /clock (wall time from the plant's start to
the scenario's end; start-up and the review are excluded), plus the review's key figures.
Target (issue 7): >= 10x real time on this machine. ``--repeat N`` runs it N times and
prints every run's loop speed and their median (this shared VM's speed varies run to run).
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "install" / "heli_bringup" / "lib" / "heli_bringup" / "launch_rig"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="sim s")
    ap.add_argument("--out", default="", help="run folder (default: a temporary one)")
    ap.add_argument("--repeat", type=int, default=1, help="runs; prints each run's loop speed and the median")
    ap.add_argument("--cpu-latency-us", type=int, default=0, help="launch_rig --cpu-latency-us (its default 0; -1 = none)")
    a = ap.parse_args()
    speeds, rc = [], 0
    for i in range(a.repeat):
        base = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_bringup_"))
        out = base / f"run{i}" if a.out and a.repeat > 1 else base if a.out else base / "run"
        r, loop = one_run(a.duration, out, a.cpu_latency_us)
        rc = rc or r
        speeds.append(loop)
    if a.repeat > 1:
        med = statistics.median(speeds)
        print(f"\n=== bench_bringup: {a.repeat} runs ===")
        print(f"loop speed per run  : {', '.join(f'{x:.2f}' for x in speeds)} sim s / wall s")
        print(f"median loop speed   : {med:.2f}   (target >= 10)  -> {'OK' if med >= 10 else 'BELOW TARGET'}")
    return rc


def one_run(duration: float, out: Path, cpu_latency_us: int = 0) -> tuple[int, float]:
    """One launch_rig run; prints its figures; (exit code, loop speed)."""
    a = argparse.Namespace(duration=duration)
    t0 = time.monotonic()
    p = subprocess.run([str(LAUNCH), "--duration", str(a.duration), "--out", str(out), "--cpu-latency-us", str(cpu_latency_us)],
                       capture_output=True, text=True)
    total = time.monotonic() - t0
    sys.stdout.write(p.stdout)
    sys.stderr.write(p.stderr[-4000:])
    m = re.search(r"ran ([\d.]+) s of sim time in ([\d.]+) s wall \(([\d.]+)x real time\)", p.stdout)
    if not m:
        print(f"bench_bringup: no speed line from launch_rig (rc {p.returncode})", file=sys.stderr)
        return 1, float("nan")
    sim_s, wall_s, ratio = map(float, m.groups())
    ml = re.search(r"loop speed \(.*\): ([\d.]+)x real time", p.stdout)
    loop = float(ml.group(1)) if ml else float("nan")
    print("\n=== bench_bringup: lockstep speed ===")
    print(f"sim time            : {sim_s:.2f} s")
    print(f"wall time           : {wall_s:.2f} s from the plant's start   (whole command incl. review: {total:.1f} s)")
    print(f"speed, whole run    : {ratio:.2f} sim s / wall s (incl. the plant's start-up and DDS discovery)")
    print(f"speed, loop         : {loop:.2f} sim s / wall s while samples flow   (target >= 10)  -> "
          f"{'OK' if loop >= 10 else 'BELOW TARGET'}")
    mj = out / "report" / "metrics.json"
    if mj.exists():
        res = json.loads(mj.read_text())
        lp = res.get("loop", {})
        print(f"missed samples      : {lp.get('missed_samples')}   latency p50/p99 ms: "
              f"{lp.get('latency_ms', {}).get('p50')}/{lp.get('latency_ms', {}).get('p99')}")
        print(f"checks              : {res.get('checks')}")
    print(f"launch_rig rc       : {p.returncode}; run folder {out}")
    return (0 if p.returncode == 0 else 1), loop


if __name__ == "__main__":
    sys.exit(main())
