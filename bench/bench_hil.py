"""Firmware in the loop (issue 22): the closed loop through the serial path and the board-side
fail-safe on the pins, with the rig's firmware .elf in simavr (hil_node). Prints figures and PASS/FAIL.

    source scripts/env.sh && python bench/bench_hil.py [--duration 60] [--trials 20] [--skip-loop] [--skip-failsafe]

1. Closed loop: ``launch_rig --hil --duration D --on-error report`` (fig. 4.13 in real time: hil_node,
   interface_node on its pty, cekf, pid, recorder), reviewed as a simulated run: every step
   |e_ss| < 1 deg and estimator RMS against ground truth < 2 deg (the main job's checks). The
   samples missed are counted apart by whether a CPU stall of this machine (bench/vcpu_stalls.py,
   beside the run) touched their loop, as bench/bench_realtime.py does. hil_node's real-time factor
   (AVR s per wall s, per diagnostics second) and its slips come from its /diagnostics in the bag.
2. Fail-safe on the pins (tests/hil_failsafe.py): ``--trials`` trials of each trigger: interface_node
   SIGKILLed mid-flight, the pty closed (hil_node SIGUSR1), a host that sends only garbage. From
   the last valid command line to the rising edge from which every pulse is safe (servos 1500 us,
   ESC 1000 us), AVR time; p99 < 120 ms; the board still latched while the host is back with valid
   commands, until the re-arm. Trials with a host stall before the trigger (the board latched
   earlier, or a command gap above its 100 ms timeout) are reported apart.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "install" / "heli_bringup" / "lib" / "heli_bringup" / "launch_rig"
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "bench")]
LIMIT_S = 0.120


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def closed_loop(duration: float, out: Path, nice: int, host_timeout: int) -> bool:
    from bench_realtime import late_commands, loop_windows

    from heli_bringup import review

    stalls_file = out.parent / f"{out.name}_vcpu_stalls.json"
    census = subprocess.Popen([sys.executable, str(ROOT / "bench" / "vcpu_stalls.py"), "--duration", str(duration + 40.0),
                               "--out", str(stalls_file)], stdout=subprocess.PIPE, text=True)
    relax = ["--set", f"interface:failsafe.timeout_samples:={host_timeout}", "--set", f"pid:stale_samples:={host_timeout}"]
    p = subprocess.run([str(LAUNCH), "--hil", "--duration", str(duration), "--out", str(out), "--on-error", "report", "--nice", str(nice),
                        *(relax if host_timeout != 5 else [])],
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    census_lines = census.communicate(timeout=duration + 200.0)[0].strip().splitlines()
    print("".join(ln + "\n" for ln in p.stdout.splitlines() if ln.startswith(("[review]", "[launch_rig] FAILED", "[launch_rig] CPU"))))
    mj = out / "report" / "metrics.json"
    if not mj.exists():
        print(f"closed loop: no report (launch_rig rc {p.returncode})")
        return False
    res = json.loads(mj.read_text())
    steady = [s for s in res["steps"] if s["steady"]]
    worst = max((abs(s["ess"]) for s in steady), default=float("nan"))
    rms = res["estimator"].get("cekf", {}).get("angle", {}).get("rms", float("nan"))
    ok_steps = bool(steady) and res["checks"].get("every step: abs(e_ss) < 1.0 deg", False)
    ok_rms = rms < 2.0
    print(f"=== bench_hil closed loop: fig. 4.13, {duration:.0f} s real time, firmware in simavr, nodes at nice {nice}, "
          f"host watchdogs {host_timeout} periods (board: 5) ===")
    print(f"steps               : {len(steady)} steady, worst |e_ss| {worst:.3f} deg (< 1)            {verdict(ok_steps)}")
    print(f"estimator RMS       : {rms:.3f} deg against ground truth (< 2)            {verdict(ok_rms)}")
    print(f"response source     : {res.get('response_source')}; samples {res.get('samples')}")
    lp = res["loop"]
    print(f"missed samples      : {lp.get('missed_samples')} (gaps {lp.get('sample_gaps')}, late commands {lp.get('late_commands')},"
          f" unanswered {lp.get('unanswered_samples')}); latency ms {lp.get('latency_ms')}")
    if stalls_file.exists():
        st = [tuple(x) for iv in json.loads(stalls_file.read_text()).values() for x in iv]
        w = loop_windows(out / "bag")
        late, near = late_commands(w, st)
        print(f"late commands       : {late.sum()}, of them with a CPU stall within 20 ms before or during their loop: "
              f"{(late & near).sum()} (host stalls, apart)")
        for line in census_lines:
            print(f"  {line}")
    run = review.load(out / "bag", progress=False, topics=["/diagnostics"])
    hil = [stv for _, sts in run.diagnostics for stv in sts if stv["name"].endswith(": hil")]
    if hil:
        rtf = np.array([float(s["values"]["real_time_factor"]) for s in hil[2:-1]])
        v = hil[-1]["values"]
        behind = sum(1 for s in hil if s["level"] >= 1 and "behind" in s["message"])
        print(f"hil real-time factor: median {np.median(rtf):.3f}  min {rtf.min():.3f}  (per second, n {rtf.size}); "
              f"slips {v['slips']} ({float(v['slipped_s']):.3f} s of physics time slipped), max lag {float(v['max_lag_ms']):.1f} ms, "
              f"'behind' WARN in {behind} of {len(hil)} diagnostics periods")
    other = {k for k, ok in res["checks"].items() if not ok}
    print(f"review checks failed: {sorted(other) or 'none'}")
    return ok_steps and ok_rms


def failsafe(trials: int, tmp: Path) -> bool:
    import hil_failsafe as hf

    from harness import Procs, RosProbe, pick_domain_id

    dom = pick_domain_id()
    os.environ.update({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(dom), "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"})
    results: dict[str, list] = {}
    for trigger in ("sigkill", "pty_closed", "garbage"):
        d = tmp / trigger
        d.mkdir(parents=True, exist_ok=True)
        procs = Procs(domain_id=dom, log_dir=d)
        probe = RosProbe() if trigger == "sigkill" else None
        try:
            board = hf.start_board(procs, d)
            results[trigger] = hf.kill_trials(procs, probe, d, trials) if probe else hf.raw_trials(board, d, trigger, trials)
        except Exception as e:  # noqa: BLE001 - report and go on with the next trigger
            print(f"{trigger}: trials failed: {e!r}; logs in {d}")
            results[trigger] = []
        finally:
            if probe:
                probe.close()
            procs.stop_all()
    print(f"=== bench_hil fail-safe on the pins: {trials} trials per trigger, AVR time ===")
    ok_all = True
    for trigger, ts in results.items():
        clean = [t for t in ts if not t.host_stall and t.live_before]
        lat = [t.latency_s for t in clean if t.latency_s is not None]
        missing = sum(1 for t in clean if t.latency_s is None)
        latched = all(t.latched_until_rearm for t in clean)
        p99 = hf.p99(lat)
        ok = bool(lat) and len(clean) >= 0.5 * trials and p99 < LIMIT_S and missing == 0 and latched
        ok_all &= ok
        stalled = [t for t in ts if t.host_stall or not t.live_before]
        print(f"{trigger:11s}: safe after last valid command p50 {np.median(lat) * 1e3 if lat else float('nan'):.1f}  "
              f"p99 {p99 * 1e3:.1f}  max {max(lat) * 1e3 if lat else float('nan'):.1f} ms (n {len(lat)}, < 120 ms); "
              f"latched until re-arm {sum(t.latched_until_rearm for t in clean)}/{len(clean)}; "
              f"host-stalled trials apart {len(stalled)}  {verdict(ok)}")
        if stalled:
            print("             stalled: " + ", ".join(f"{t.latency_s * 1e3:.1f} ms" if t.latency_s else "n/a" for t in stalled))
    return ok_all


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="closed loop: s of real time")
    ap.add_argument("--trials", type=int, default=20, help="fail-safe trials per trigger")
    ap.add_argument("--nice", type=int, default=-5, help="launch_rig --nice for the graph's nodes (0: none)")
    ap.add_argument("--host-timeout-samples", type=int, default=25,
                    help="interface failsafe.timeout_samples and pid stale_samples for the loop run (5 = the defaults): this VM "
                         "stops its CPUs for up to ~0.4 s (bench/vcpu_stalls.py), as the emulator e2e test says; the board's own "
                         "100 ms watchdog (firmware) stays")
    ap.add_argument("--skip-loop", action="store_true")
    ap.add_argument("--skip-failsafe", action="store_true")
    ap.add_argument("--out", default="", help="folder for the run and the logs (default: a temporary one)")
    a = ap.parse_args()
    tmp = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_hil_"))
    tmp.mkdir(parents=True, exist_ok=True)
    print(f"bench_hil: {tmp}; load: {os.getloadavg()}")
    ok = True
    if not a.skip_loop:
        ok &= closed_loop(a.duration, tmp / "run", a.nice, a.host_timeout_samples)
    if not a.skip_failsafe:
        ok &= failsafe(a.trials, tmp / "failsafe")
    print(f"load at the end: {os.getloadavg()}")
    print(f"bench_hil: {verdict(ok)}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
