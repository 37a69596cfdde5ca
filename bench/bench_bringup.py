"""Lockstep speed of the whole graph: sim seconds per wall second for the fig. 4.13 scenario.

    source scripts/env.sh && python bench/bench_bringup.py [--duration 60] [--out DIR] [--repeat N]
    source scripts/env.sh && python bench/bench_bringup.py --duration 40 --repeat 3 --compare a205a20

Runs ``launch_rig`` (plant lockstep, cekf, pid, recorder as processes) and prints the
sim/wall ratio measured by the launcher from /clock (wall time from the plant's start to
the scenario's end; start-up and the review are excluded), the CPU each node spent per
sample while the loop ran (launch_rig's "loop CPU per node" line: the recorder's share of
the loop's CPU is printed too), plus the review's key figures. Target (issue 7): >= 10x
real time on this machine. ``--repeat N`` runs it N times and prints every run's loop speed
and their median (this shared VM's speed varies run to run).

``--compare REV`` (issue 26: before/after in one run): checks REV out into a temporary git
worktree (``--compare-dir``, kept and reused when it already holds a set-up checkout),
runs its ``scripts/setup.sh`` once, then alternates REV and this tree ``--repeat`` times
each (REV first), each run from a clean environment with its own tree's ``scripts/env.sh``,
and prints both medians and their ratio. Run it on a quiet machine (``uptime`` printed).
The ratio is taken from each run's bag (same measure for both trees): sim s of
/heli/imu/data_raw stamps per wall s of their DDS source timestamps (MCAP publish_time), first
to last sample. The launcher's own "loop speed" line comes from the /clock its watcher saw and
is missing when a fast run ends before the watcher matched /clock (a205a20 at 30x here).

``--recorder-nice N`` (an experiment, not what launch_rig does): every thread of the recorder
at niceness N in every run, so that on busy cores the loop's nodes go first (the recorder is
no hop of the loop; its 5000-deep subscriptions hold what it takes later).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = Path("install") / "heli_bringup" / "lib" / "heli_bringup" / "launch_rig"
# variables a sourced workspace sets: removed before another tree's scripts/env.sh is sourced
# (FASTRTPS_DEFAULT_PROFILES_FILE: this tree's Fast DDS profile, heli_msgs_py.dds; a tree from before it ran without one)
WORKSPACE_ENV = ("PYTHONPATH", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH", "COLCON_PREFIX_PATH", "VIRTUAL_ENV",
                 "LD_LIBRARY_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE", "ROS_DOMAIN_ID", "PS1", "_OLD_VIRTUAL_PATH", "_OLD_VIRTUAL_PS1",
                 "FASTRTPS_DEFAULT_PROFILES_FILE")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="sim s")
    ap.add_argument("--out", default="", help="run folder (default: a temporary one)")
    ap.add_argument("--repeat", type=int, default=1, help="runs (per tree with --compare); prints each run's loop speed and the median")
    ap.add_argument("--cpu-latency-us", type=int, default=0, help="launch_rig --cpu-latency-us (its default 0; -1 = none)")
    ap.add_argument("--no-review", action="store_true", help="launch_rig --no-review (always with --compare)")
    ap.add_argument("--compare", default="", metavar="REV", help="alternate with git revision REV (e.g. a205a20) in a temporary worktree")
    ap.add_argument("--compare-dir", default="", help="worktree for --compare (default: $TMPDIR/heli_bench_<REV>)")
    ap.add_argument("--recorder-nice", type=int, default=0, metavar="N",
                    help="experiment: every thread of the recorder at niceness N in every run (the loop first on busy cores)")
    a = ap.parse_args()
    base = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_bringup_"))
    if a.compare:
        return compare(a, base)
    speeds, rc = [], 0
    for i in range(a.repeat):
        out = base / f"run{i}" if a.out and a.repeat > 1 else base if a.out else base / f"run{i}"
        r, loop, _ = one_run(a.duration, out, a.cpu_latency_us, review=not a.no_review, recorder_nice=a.recorder_nice)
        rc = rc or r
        speeds.append(loop)
    if a.repeat > 1:
        med = statistics.median(speeds)
        print(f"\n=== bench_bringup: {a.repeat} runs ===")
        print(f"loop speed per run  : {', '.join(f'{x:.2f}' for x in speeds)} sim s / wall s")
        print(f"median loop speed   : {med:.2f}   (target >= 10)  -> {'OK' if med >= 10 else 'BELOW TARGET'}")
    return rc


def _median(xs: list[float]) -> float:
    """Median of the finite values (a run without a figure is left out, not sorted in as nan)."""
    ok = [x for x in xs if x == x]
    return statistics.median(ok) if ok else float("nan")


def compare(a: argparse.Namespace, base: Path) -> int:
    """Alternate runs of REV and this tree; print both medians and the ratio."""
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", a.compare], capture_output=True, text=True)
    if rev.returncode != 0:
        print(f"bench_bringup: --compare {a.compare}: not a revision of {ROOT}", file=sys.stderr)
        return 2
    short = rev.stdout.strip()
    tree = Path(a.compare_dir) if a.compare_dir else Path(tempfile.gettempdir()) / f"heli_bench_{short}"
    if not (tree / LAUNCH).exists():
        if not tree.exists():
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), short], check=True)
        print(f"[bench_bringup] setting up {short} in {tree} (scripts/setup.sh)", flush=True)
        subprocess.run(["bash", "scripts/setup.sh"], cwd=tree, env=clean_env(), check=True, stdout=subprocess.DEVNULL)
    _BAG_SPEED[0] = True
    speeds: dict[str, list[float]] = {short: [], "this tree": []}
    cpu: dict[str, list[str]] = {short: [], "this tree": []}
    rc = 0
    for i in range(a.repeat):
        for name, t in ((short, tree), ("this tree", ROOT)):
            print(f"\n--- run {i + 1}/{a.repeat}: {name} ({t}); {uptime()}", flush=True)
            r, loop, line = one_run(a.duration, base / f"{name.replace(' ', '_')}_{i}", a.cpu_latency_us, tree=t,
                                    recorder_nice=a.recorder_nice)
            rc = rc or r
            speeds[name].append(loop)
            cpu[name].append(line)
    print(f"\n=== bench_bringup --compare {short}: {a.repeat} alternated runs each, {a.duration:g} s sim; {uptime()} ===")
    for name, xs in speeds.items():
        print(f"{name:<10}: loop speed (bag) {', '.join(f'{x:.2f}' for x in xs)} -> median {_median(xs):.2f}x real time")
        for c in cpu[name]:
            print(f"{'':<12}CPU s per node: {c}")
    old, new = _median(speeds[short]), _median(speeds["this tree"])
    print(f"ratio (this tree / {short}): {new / old:.2f}   (issue 26 target >= 1.3)")
    return rc


def clean_env() -> dict[str, str]:
    """This environment without a sourced workspace: for sourcing another tree's scripts/env.sh."""
    env = {k: v for k, v in os.environ.items() if k not in WORKSPACE_ENV}
    path = env.get("_OLD_VIRTUAL_PATH") or os.environ.get("_OLD_VIRTUAL_PATH") or env.get("PATH", "")
    env["PATH"] = ":".join(p for p in path.split(":") if p and not p.startswith(str(ROOT)))
    return env


def uptime() -> str:
    """The machine's load (speed figures depend on it)."""
    return "load average " + ", ".join(Path("/proc/loadavg").read_text().split()[:3])


def run_launcher(cmd: list[str], cwd: Path, env: dict[str, str] | None, recorder_nice: int = 0) -> subprocess.CompletedProcess:
    """Run launch_rig to its end; ``recorder_nice`` > 0: every thread of the recorder it starts
    is set to that niceness (looked at every 0.1 s: threads made later are caught too)."""
    if not recorder_nice:
        return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env)
    pr = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd, env=env)
    err: list[str] = []
    t_err = threading.Thread(target=lambda: err.append(pr.stderr.read()), daemon=True)
    t_err.start()
    lines: list[str] = []
    stop = threading.Event()
    for line in pr.stdout:
        lines.append(line)
        m = re.search(r"started recorder \(pid (\d+)", line)
        if m:
            threading.Thread(target=renice_threads, args=(int(m.group(1)), recorder_nice, stop), daemon=True).start()
    pr.wait()
    stop.set()
    t_err.join()
    return subprocess.CompletedProcess(cmd, pr.returncode, "".join(lines), "".join(err))


def renice_threads(pid: int, nice: int, stop: threading.Event) -> None:
    """Until ``stop`` or the process is gone: every thread of ``pid`` at niceness >= ``nice``."""
    while not stop.is_set():
        try:
            tids = os.listdir(f"/proc/{pid}/task")
        except OSError:
            return
        for t in tids:
            with contextlib.suppress(OSError):
                if os.getpriority(os.PRIO_PROCESS, int(t)) < nice:
                    os.setpriority(os.PRIO_PROCESS, int(t), nice)
        stop.wait(0.1)


def one_run(duration: float, out: Path, cpu_latency_us: int = 0, tree: Path = ROOT, review: bool = False,
            recorder_nice: int = 0) -> tuple[int, float, str]:
    """One launch_rig run of ``tree`` (this one: in this environment; another: from a clean one
    with its scripts/env.sh); prints its figures; (exit code, loop speed, CPU per node line)."""
    argv = [str(tree / LAUNCH), "--duration", str(duration), "--out", str(out), "--cpu-latency-us", str(cpu_latency_us)]
    argv += [] if review else ["--no-review"]
    if tree == ROOT:
        cmd, env = argv, None
    else:
        cmd = ["bash", "-c", 'source scripts/env.sh && exec "$@"', "bash", *argv]
        env = clean_env()
    t0 = time.monotonic()
    p = run_launcher(cmd, tree, env, recorder_nice)
    total = time.monotonic() - t0
    sys.stdout.write(p.stdout)
    sys.stderr.write(p.stderr[-4000:])
    m = re.search(r"ran ([\d.]+) s of sim time in ([\d.]+) s wall \(([\d.]+)x real time\)", p.stdout)
    if not m:
        print(f"bench_bringup: no speed line from launch_rig (rc {p.returncode})", file=sys.stderr)
        return 1, float("nan"), ""
    sim_s, wall_s, ratio = map(float, m.groups())
    ml = re.search(r"loop speed \(.*\): ([\d.]+)x real time", p.stdout)
    loop = float(ml.group(1)) if ml else float("nan")
    bag_loop = bag_speed(out / "bag")
    mc = re.search(r"CPU s per node: (.*)", p.stdout)
    per = {k: float(v) for k, v in re.findall(r"(\w+) ([\d.]+) us/sample", p.stdout)}
    print("\n=== bench_bringup: lockstep speed ===")
    print(f"sim time            : {sim_s:.2f} s")
    print(f"wall time           : {wall_s:.2f} s from the plant's start   (whole command: {total:.1f} s)")
    print(f"speed, whole run    : {ratio:.2f} sim s / wall s (incl. the plant's start-up and DDS discovery)")
    print(f"speed, loop         : {loop:.2f} sim s / wall s while samples flow   (target >= 10)  -> "
          f"{'OK' if loop >= 10 else 'BELOW TARGET'}")
    print(f"speed, loop (bag)   : {bag_loop:.2f} sim s / wall s (imu/data_raw stamps per their DDS source times)")
    print(f"CPU s per node      : {mc.group(1) if mc else '?'}   (start-up included)")
    if per:
        tot = sum(per.values())
        print("loop CPU per sample: " + ", ".join(f"{k} {v:.0f} us" for k, v in per.items())
              + f"; all {tot:.0f} us (start-up excluded)")
        if "recorder" in per and tot > 0:
            print(f"recorder's share    : {100 * per['recorder'] / tot:.0f} % of the loop's CPU")
    mj = out / "report" / "metrics.json"
    if mj.exists():
        res = json.loads(mj.read_text())
        lp = res.get("loop", {})
        print(f"missed samples      : {lp.get('missed_samples')}   latency p50/p99 ms: "
              f"{lp.get('latency_ms', {}).get('p50')}/{lp.get('latency_ms', {}).get('p99')}")
        print(f"checks              : {res.get('checks')}")
    print(f"launch_rig rc       : {p.returncode}; run folder {out}")
    line = (mc.group(1) if mc else "?") + ("; loop us/sample: " + ", ".join(f"{k} {v:.0f}" for k, v in per.items()) if per else "")
    return (0 if p.returncode == 0 else 1), (bag_loop if tree != ROOT or bag_speed_wanted() else loop), line


_BAG_SPEED = [False]  # --compare: the runs' speed is the bag's (the same measure for both trees)


def bag_speed_wanted() -> bool:
    return _BAG_SPEED[0]


def bag_speed(bag: Path) -> float:
    """Sim s per wall s while samples flow, from a run's bag: (last - first) imu/data_raw header
    stamp over (last - first) DDS source timestamp (MCAP publish_time); nan without a bag."""
    try:
        from heli_bringup import bagio

        first = last = None
        for _t, _ty, _log, pub, data in bagio.iter_raw(bag, ["/heli/imu/data_raw"]):
            st = bagio.header_stamp_ns(data)
            if first is None:
                first = (st, pub)
            last = (st, pub)
    except Exception:  # noqa: BLE001 - no bag / unreadable: no figure
        return float("nan")
    if first is None or last is None or last[1] <= first[1]:
        return float("nan")
    return (last[0] - first[0]) / (last[1] - first[1])


if __name__ == "__main__":
    sys.exit(main())
