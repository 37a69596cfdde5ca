"""Samples lost when the recorder stalls (SIGSTOP, SIGCONT) during a lockstep run.

    source scripts/env.sh && python bench/bench_recorder_stall.py [--trials 3] [--stall 1.0] [--duration 40]
    source scripts/env.sh && python bench/bench_recorder_stall.py --stall-sim 30 --duration 60

Each trial runs ``launch_rig`` (the whole graph in lockstep), waits until the plant has
run ``--at`` s of sim time, stops the recorder process for ``--stall`` wall s, resumes it,
and lets the run finish. Then it counts, per recorded topic with a fixed sample rate,
the samples missing from the bag (stamp gaps of imu/data_raw, imu/mag, ground_truth,
attitude, actuator_cmd, pid_state at 50 Hz of sim time) and prints the recorder's own
loss report (bag sidecar) and the review's verdict. Goal (issue 11): 0 samples lost.
``--stall-sim S``: the recorder stays stopped until launch_rig reports the loop ``S`` sim s further
(its progress lines come every 10 sim s: S a multiple of 10), a stall of the same size in samples
(S x 50 per topic) whatever the loop's speed on a busy machine (``--stall 1`` at 29x is 29 sim s).
``--synthetic-rate HZ``: the recorder alone under a source of three 50 Hz-stamped topics at
HZ each (HZ / 50 = the lockstep speed it stands for), for speeds this machine's graph does
not reach; lost = samples missing from the bag of the 4 * HZ published per topic.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "install" / "heli_bringup" / "lib" / "heli_bringup" / "launch_rig"
PERIODIC = ["/heli/imu/data_raw", "/heli/imu/mag", "/heli/ground_truth", "/heli/attitude", "/heli/actuator_cmd", "/heli/pid_state"]


def child_pid(parent: int, exe: str) -> int | None:
    """pid of the child of ``parent`` whose command line runs ``exe`` (from /proc)."""
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text().rsplit(")", 1)[1].split()
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(stat[1]) == parent and any(c.endswith(f"/{exe}".encode()) for c in cmd):
            return int(d.name)
    return None


def sim_time(log: Path) -> float:
    """Latest 't = X s sim' progress line of launch_rig's output."""
    t = 0.0
    try:
        for line in log.read_text(errors="replace").splitlines():
            if line.startswith("[launch_rig] t = "):
                t = float(line.split()[3])
    except OSError:
        pass
    return t


def gaps(bag: Path) -> dict[str, int]:
    """Samples missing per periodic topic (stamp gaps at 50 Hz)."""
    from heli_bringup import bagio, metrics

    stamps: dict[str, list[int]] = {t: [] for t in PERIODIC}
    for topic, _ty, _log, _pub, data in bagio.iter_raw(bag, PERIODIC):
        stamps[topic].append(bagio.header_stamp_ns(data))
    return {t: metrics.stamp_gaps(s, 20_000_000) for t, s in stamps.items()}


def trial(out: Path, a: argparse.Namespace) -> dict:
    """One run with one stall; the figures of the trial."""
    out.mkdir(parents=True, exist_ok=True)
    log = out / "launch_rig.out"
    with open(log, "wb") as f:
        p = subprocess.Popen([str(LAUNCH), "--duration", str(a.duration), "--out", str(out / "run")], stdout=f,
                             stderr=subprocess.STDOUT)
    stalled = late = False
    try:
        while p.poll() is None:
            if not stalled and not late and sim_time(log) >= a.at + 10.0:
                late = True  # launch_rig's watcher matched /clock late: no progress line at --at (no stall)
            if not stalled and not late and sim_time(log) >= a.at:
                pid = child_pid(p.pid, "recorder")
                if pid is None:
                    raise RuntimeError("recorder process not found")
                t_sim = sim_time(log)
                os.kill(pid, signal.SIGSTOP)
                t0 = time.monotonic()
                try:
                    if a.stall_sim > 0:
                        while p.poll() is None and sim_time(log) < t_sim + a.stall_sim - 0.5:
                            time.sleep(0.005)
                    else:
                        time.sleep(a.stall)
                finally:
                    os.kill(pid, signal.SIGCONT)
                stalled = True
                print(f"  recorder {pid} stopped for {time.monotonic() - t0:.3f} s at t >= {a.at} s sim "
                      f"(until t = {sim_time(log):.1f} s sim)", flush=True)
            time.sleep(0.05)
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
        p.wait(120)
    bag = out / "run" / "bag"
    res = {"rc": p.returncode, "stalled": stalled, "gaps": gaps(bag)}
    for line in log.read_text(errors="replace").splitlines():
        if line.startswith("[launch_rig] loop speed"):
            res["speed"] = line.rsplit(":", 1)[1].strip()
    side = bag / "recorder_health.json"
    if side.exists():
        h = json.loads(side.read_text())
        res["recorder_lost"] = h.get("lost_total")
        res["recorder_level"] = h.get("level")
    mj = out / "run" / "report" / "metrics.json"
    if mj.exists():
        r = json.loads(mj.read_text())
        res["review"] = "PASS" if all(r["checks"].values()) else "FAIL " + "; ".join(r.get("failures", []))
    return res


def synthetic_trial(out: Path, a: argparse.Namespace) -> dict:
    """The recorder alone with tests/procs/stream_pub.py publishing imu_raw, attitude and
    actuator_cmd at ``--synthetic-rate`` Hz each (a lockstep run at rate/50 x real time)."""
    from heli_msgs_py import dds

    out.mkdir(parents=True, exist_ok=True)
    env = dds.ros_env(dds.free_domain_id())
    rec_exe = ROOT / "install" / "heli_bringup" / "lib" / "heli_bringup" / "recorder"
    bag = out / "bag"
    n = int(a.synthetic_rate * 4)
    with open(out / "recorder.log", "wb") as f:
        rec = subprocess.Popen([str(rec_exe), "--ros-args", "-p", f"output:={bag}"], stdout=f, stderr=subprocess.STDOUT, env=env)
    with open(out / "source.log", "wb") as f:
        src = subprocess.Popen([sys.executable, str(ROOT / "tests" / "procs" / "stream_pub.py"), "--n", str(n), "--rate",
                                str(a.synthetic_rate), "--topics", "imu_raw,attitude,actuator_cmd"], stdout=f, stderr=subprocess.STDOUT,
                               env=env)
    from heli_bringup import recorder_health

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        h = recorder_health.read(bag) or {}
        if (h.get("topics", {}).get(PERIODIC[0], {}).get("received") or 0) >= a.synthetic_rate:
            break
        time.sleep(0.05)
    os.kill(rec.pid, signal.SIGSTOP)
    time.sleep(a.stall)
    os.kill(rec.pid, signal.SIGCONT)
    src.wait(120)
    rec.send_signal(signal.SIGINT)
    rec.wait(60)
    g = {t: v for t, v in gaps(bag).items() if t in ("/heli/imu/data_raw", "/heli/attitude", "/heli/actuator_cmd")}
    from heli_bringup import bagio

    counts = {t: sum(1 for _ in bagio.iter_raw(bag, [t])) for t in g}
    h = recorder_health.read(bag) or {}
    return {"rc": rec.returncode, "gaps": {t: g[t] + (n - counts[t] - g[t]) for t in g}, "recorder_lost": h.get("lost_total"),
            "recorder_level": h.get("level"), "speed": f"{a.synthetic_rate / 50:.0f}x (synthetic)"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--synthetic-rate", type=float, default=0.0,
                    help="instead of launch_rig: the recorder alone and a source of 3 topics at this rate (Hz; 750 = 15x)")
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--stall", type=float, default=1.0, help="wall s the recorder is stopped")
    ap.add_argument("--stall-sim", type=float, default=0.0,
                    help="instead of --stall: keep the recorder stopped until the loop ran this many more sim s")
    ap.add_argument("--at", type=float, default=10.0, help="sim s at which the stall starts")
    ap.add_argument("--duration", type=float, default=40.0, help="sim s of each run")
    ap.add_argument("--out", default="", help="folder for the runs (default: a temporary one)")
    a = ap.parse_args()
    base = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_recorder_stall_"))
    lost, bad = [], []
    for i in range(a.trials):
        r = synthetic_trial(base / f"trial{i}", a) if a.synthetic_rate > 0 else trial(base / f"trial{i}", a)
        n = sum(r["gaps"].values())
        lost.append(n)
        if n or r.get("recorder_lost") or r.get("review", "PASS") != "PASS":  # a loss, or a short bag (review)
            bad.append(i)
        print(f"trial {i}: rc {r['rc']}, {'' if r.get('stalled', True) else 'NO STALL (no progress line), '}loop {r.get('speed')}, "
              f"samples lost {n} {r['gaps']}, recorder reported lost "
              f"{r.get('recorder_lost')} ({r.get('recorder_level')}), review {r.get('review')}", flush=True)
    size = f"{a.stall_sim:g} sim s" if a.stall_sim > 0 else f"{a.stall} s"
    print(f"\n=== bench_recorder_stall: {a.trials} trials, {size} stall ===")
    print(f"samples lost per trial (all periodic topics): {lost}   (goal 0) -> {'OK' if not any(lost) else 'LOSS'}")
    print(f"trials with a loss, a recorder-reported loss or a review FAIL (a short bag): {len(bad)} of {a.trials} {bad}"
          f" -> {'PASS' if not bad else 'FAIL'}")
    print(f"runs in {base}")
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
