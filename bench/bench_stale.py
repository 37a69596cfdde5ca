"""Real-time 'attitude stale' (issue 24, session 9): where an attitude's lateness comes from, and that rate mode plays no part.

For each gains variant (``--gains FILE``, e.g. ``tune --controller pid``'s gains.yaml with the D term on the body rates,
and the main job's default gains) and each injected stall (none; the plant process stopped ``--stall-plant`` s; the
estimator stopped ``--stall-est`` s; the whole graph -- plant, estimator, controller, recorder -- stopped ``--stall-all``
s at once, what this VM's host does to both CPUs, bench/vcpu_stalls.py; SIGSTOP / SIGCONT) one real-time
``launch_rig --realtime --duration D --on-error report`` run; the stall starts ``--at`` wall s after the plant started.
The plant and whole-graph stalls run once more per variant with ``--set plant:realtime_max_catch_up:=OLD``
(``--old-catch-up``, 25: the catch-up before 7b7fd8c), which reproduces session 9's stop.
Per run, from the bag (DDS publish times, wall): the estimator's hop (imu/data_raw -> attitude) and the controller's
(attitude -> actuator_cmd) p99 / max, the largest wall gap between two attitudes, the plant's lateness against its
schedule, the plant's realtime slips, and the controller's stale events (its log).

PASS lines (exit 1 on a FAIL):
- no stall: no stale event (a run at this machine's load may still meet a host CPU stall: the hops say which);
- plant stall: no stale event and the plant's log shows its slip: the plant slips sim time (plant_node
  realtime_max_catch_up; before, its burst of the owed samples put /clock ahead of the estimator's answers and the
  controller stopped);
- whole-graph stall: no stale event, the plant's slip logged (no /clock while the graph is stopped; the plant slips
  after it);
- every injected stall: each process to stop was found in the launcher's log (else FAIL: nothing was stopped);
- with the old catch-up, plant and whole-graph stalls: the controller stops (the burst puts /clock ahead);
- estimator stall longer than the stale window (3 x 20 ms): the controller stops (its fail-safe, on an attitude that
  really is late);
- the same verdicts for every gains variant.

    python bench/bench_stale.py --gains DIR/gains.yaml [--duration 20] [--at 8] [--stall-plant 0.3] [--stall-est 0.1]
                                [--stall-all 0.15] [--old-catch-up 25] [--repeat 1] [--out /tmp/bench_stale]
    python bench/bench_stale.py --analyse RUN_DIR ...      (the same figures for existing run folders)
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LOOP = ("/heli/imu/data_raw", "/heli/attitude", "/heli/actuator_cmd")


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _stamp(cdr: bytes) -> int:
    sec, nsec = struct.unpack_from("<iI", cdr, 4)  # header.stamp right after the CDR encapsulation
    return sec * 1_000_000_000 + nsec


def analyse(run: Path) -> dict:
    """Hop figures (ms) of one run folder from its bag's publish times, and the controller's stale events from pid.log."""
    from heli_bringup import bagio

    pub: dict[str, dict[int, int]] = {t: {} for t in LOOP}
    for topic, _, _, pt, data in bagio.iter_raw(run / "bag"):
        if topic in pub:
            pub[topic][_stamp(data)] = pt
    raw, att, cmd = (pub[t] for t in LOOP)
    ks = sorted(raw)
    est = np.array([att[k] - raw[k] for k in ks if k in att]) * 1e-6
    ctl = np.array([cmd[k] - att[k] for k in ks if k in att and k in cmd]) * 1e-6
    late = np.array([raw[k] - raw[ks[0]] - (k - ks[0]) for k in ks], dtype=float) * 1e-6 if ks else np.zeros(0)
    if late.size:
        late -= np.median(late[:50])  # against the schedule of the run's first second (slips included)
    gaps = np.diff(sorted(att.values())) * 1e-6 if len(att) > 1 else np.zeros(0)
    logs = run / "logs"
    pid_log = (logs / "pid.log").read_text(errors="replace") if (logs / "pid.log").exists() else ""
    plant_log = (logs / "plant.log").read_text(errors="replace") if (logs / "plant.log").exists() else ""

    def q(x: np.ndarray, p: float) -> float:
        return float(np.percentile(x, p)) if x.size else float("nan")

    return {"samples": len(ks), "est_p99": q(est, 99), "est_max": q(est, 100), "ctl_p99": q(ctl, 99), "ctl_max": q(ctl, 100),
            "att_gap_max": q(gaps, 100), "plant_late_max": q(late, 100),
            "slips": len(re.findall(r"sim time slipped", plant_log)),
            "stale": re.findall(r"attitude stale \(([^)]*)\)", pid_log),
            "rates": "rates from imu/data" in pid_log}


def line(name: str, r: dict) -> str:
    return (f"{name}: {r['samples']} samples, estimator hop p99/max {r['est_p99']:.1f}/{r['est_max']:.1f} ms, controller hop "
            f"{r['ctl_p99']:.1f}/{r['ctl_max']:.1f} ms, largest attitude gap {r['att_gap_max']:.1f} ms, plant late max "
            f"{r['plant_late_max']:.1f} ms, plant slips {r['slips']}, D on {'rates' if r['rates'] else 'the attitude'}; "
            f"stale: {'; '.join(r['stale']) or 'none'}")


GRAPH = ("plant", "cekf", "pid", "recorder")


def run_one(out: Path, gains: Path | None, who: str, stall_s: float, at_s: float, duration: float, catch_up: int = 0) -> dict:
    """One real-time run; ``who`` (plant, cekf, all or '') stopped for ``stall_s`` s ``at_s`` wall s after the plant
    started; ``catch_up`` > 0: the plant's realtime_max_catch_up."""
    cmd = [str(ROOT / "scripts" / "heli-run"), "heli_bringup", "launch_rig", "--realtime", "--duration", str(duration),
           "--on-error", "report", "--no-review", "--out", str(out), *(["--params-file", str(gains)] if gains else []),
           *(["--set", f"plant:realtime_max_catch_up:={catch_up}"] if catch_up else [])]
    out.parent.mkdir(parents=True, exist_ok=True)
    log_path = out.parent / f"{out.name}.log"
    with open(log_path, "w") as log:
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        pids: dict[str, int] = {}
        deadline = time.monotonic() + 120
        while "plant" not in pids and p.poll() is None and time.monotonic() < deadline:
            pids = {m[0]: int(m[1]) for m in re.findall(r"started (\w+) \(pid (\d+)", log_path.read_text(errors="replace"))}
            time.sleep(0.1)
        t_plant = time.monotonic()
        want = (GRAPH if who == "all" else (who,)) if who else ()
        targets = [pids[n] for n in want if n in pids]
        missing = [n for n in want if n not in pids]  # not in the launcher's log: not stopped (the verdict FAILs)
        if targets:
            time.sleep(max(at_s - (time.monotonic() - t_plant), 0.0))  # the injection's moment, not a wait for a condition
            for pid in targets:
                os.kill(pid, signal.SIGSTOP)
            try:
                time.sleep(stall_s)  # the injected stall itself
            finally:
                for pid in reversed(targets):
                    os.kill(pid, signal.SIGCONT)
        p.wait(timeout=duration * 3 + 120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
            p.wait(timeout=30)
    return {**analyse(out), "not_stopped": missing}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gains", type=Path, help="a tuned gains file (tune's gains.yaml); the default gains run beside it")
    ap.add_argument("--duration", type=float, default=20.0, help="sim s per run (default 20)")
    ap.add_argument("--at", type=float, default=8.0, help="wall s after the plant's start when the stall starts (default 8)")
    ap.add_argument("--stall-plant", type=float, default=0.3, help="s the plant is stopped (default 0.3; 0: not run)")
    ap.add_argument("--stall-est", type=float, default=0.1, help="s the estimator is stopped (default 0.1; 0: not run)")
    ap.add_argument("--stall-all", type=float, default=0.15, help="s the whole graph is stopped (default 0.15; 0: not run)")
    ap.add_argument("--old-catch-up", type=int, default=25, help="the plant and graph stalls again with this realtime_max_catch_up "
                    "(default 25, the catch-up before 7b7fd8c; 0: not run)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_stale"))
    ap.add_argument("--analyse", nargs="+", type=Path, metavar="RUN_DIR", help="only print the figures of these run folders")
    a = ap.parse_args()
    if a.analyse:
        for r in a.analyse:
            print(line(str(r), analyse(r)), flush=True)
        return 0
    if a.gains is None or not a.gains.is_file():
        print(f"FAIL: --gains FILE needed (a tune's gains.yaml), got {a.gains}", flush=True)
        return 1
    variants = {"tuned": a.gains.resolve(), "default": None}
    cases = [("none", "", 0.0, 0)] + ([("plant", "plant", a.stall_plant, 0)] if a.stall_plant > 0 else []) \
        + ([("estimator", "cekf", a.stall_est, 0)] if a.stall_est > 0 else []) \
        + ([("graph", "all", a.stall_all, 0)] if a.stall_all > 0 else [])
    if a.old_catch_up:
        cases += [(f"{c}-catchup{a.old_catch_up}", w, st, a.old_catch_up) for c, w, st, _ in cases if c in ("plant", "graph")]
    ok = True
    verdicts: dict[tuple[str, str], list[bool]] = {}
    for i in range(a.repeat):
        for case, who, st, catch_up in cases:
            for name, gains in variants.items():  # alternated: both variants see the same hour's load
                tag = f"{case}_{name}_{i}"
                load0 = uptime()
                r = run_one(a.out / tag, gains, who, st, a.at, a.duration, catch_up)
                print(line(tag, r) + f"; {load0}", flush=True)
                stale = bool(r["stale"])
                what = {"plant": "plant", "all": "graph", "cekf": "estimator"}.get(who, "")
                if case == "estimator":
                    good, want = stale, f"the controller stops on the {st * 1e3:.0f} ms late attitude (fail-safe)"
                elif catch_up:
                    good, want = stale, (f"with realtime_max_catch_up {catch_up} ({what} stopped {st * 1e3:.0f} ms) the "
                                         "controller stops: the plant's burst puts /clock ahead of the attitudes")
                elif what:  # the stall was there and slipped: a run without it would pass 'no stale' by itself
                    good, want = not stale and r["slips"] >= 1, f"no stale attitude ({what} stopped {st * 1e3:.0f} ms: sim time slips)"
                else:
                    good, want = not stale, "no stale attitude"
                if r["not_stopped"]:
                    good, want = False, f"{want}; not stopped (no pid in the launcher's log): {', '.join(r['not_stopped'])}"
                verdicts.setdefault((case, name), []).append(stale)
                ok &= good
                print(f"{'PASS' if good else 'FAIL'} {tag}: {want}", flush=True)
    for case, *_ in cases:
        same = verdicts[(case, "tuned")] == verdicts[(case, "default")]
        ok &= same
        print(f"{'PASS' if same else 'FAIL'} {case}: tuned rate-mode and default gains stale alike "
              f"(tuned {verdicts[(case, 'tuned')]}, default {verdicts[(case, 'default')]})", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
