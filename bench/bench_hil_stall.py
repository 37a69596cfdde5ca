"""Firmware in the loop under injected stalls: does the board's 100 ms watchdog see a stall of hil_node as host silence?

Per case one ``launch_rig --hil --duration D`` run as the e2e test runs it (nodes at nice -5, the interface's and pid's
staleness 0.5 s, the board's own 100 ms watchdog as built), hil_node's ``log_dir`` on; from 1 s after the board was
armed, SIGSTOP / SIGCONT every ``--every`` s for ``--stall-ms``:
- hil: hil_node alone (the AVR and the plant stop; the host runs on, with no sample to answer);
- all: the whole graph at once (hil, interface, cekf, pid, recorder: what this VM's host does to both CPUs,
  bench/vcpu_stalls.py);
- host: the interface alone, once, ``--host-stall-ms`` (150): a real host stall; the board runs on and must latch;
- none: no stall.
hil and all run once more with ``--set hil:catch_up_rate:=OLD`` (``--old-rate``, 100: the lag caught up in one burst, as
before heli_model_sim.hil.Pacer bounded it). From hil_node's rx.csv / board.csv (AVR cycles): the board's timeout latches
while the controller flew (before the run's designed end, the last command gap > 0.3 s), the longest AVR gap between
two host command lines then, how many were >= 80 ms (the watchdog latches 80-100 ms after the last command, by the
tick's phase); from its /diagnostics: catch-ups, slips, max lag.

PASS lines (exit 1 on a FAIL):
- none, hil, all: no latch in flight, no command gap >= 80 ms, and (hil, all) the stalls were there (max lag >= 80 % of
  the stall) and caught up at the bounded rate (catch-ups >= the stalls that were not slipped);
- hil / all with the old rate: a command gap >= 80 ms in flight (the burst shows the board the stall as host silence);
- host: the board latched (a host stall still reaches the board whole).

    python bench/bench_hil_stall.py [--duration 25] [--stall-ms 58] [--every 1.5] [--host-stall-ms 150] [--old-rate 100]
                                    [--cases none,hil,all,host,hil-old,all-old] [--out /tmp/bench_hil_stall]
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
F_CPU = 16_000_000
GRAPH = ("hil", "interface", "cekf", "pid", "recorder")
END_GAP_S = 0.3  # a command gap this long is the run's designed end (the launcher stops the controller first)
LATCH_GAP_S = 0.080  # the board latches 80-100 ms after its last valid command (5 ticks of 20 ms, by phase)


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def analyse(run: Path) -> dict:
    """Latches in flight, command gaps (AVR time) and hil's pacing figures of one run folder."""
    from heli_bringup import review

    with open(run / "hil" / "rx.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "ok"]
    with open(run / "hil" / "board.csv") as f:
        board = list(csv.reader(f))[1:]
    cyc = np.array([int(r["cycle"]) for r in rows], dtype=np.int64)
    gaps = np.diff(cyc) / F_CPU
    ends = np.flatnonzero(gaps > END_GAP_S)
    end = int(cyc[ends[-1]]) if ends.size else int(cyc[-1])  # the controller's last command
    armed_at, state, latches = None, "", []
    for c, ln in board:
        m = re.search(r"state=(\w+)", ln)
        if not m:
            continue
        if m[1] == "armed" and armed_at is None:
            armed_at = int(c)
        if state == "armed" and m[1] == "latched" and "cause=timeout" in ln and int(c) < end:
            latches.append(round(int(c) / F_CPU, 3))  # armed -> latched on the board's command timeout, in flight
        state = m[1]
    fly = (cyc[1:] <= end) & (cyc[:-1] >= (armed_at or 0))
    g = gaps[fly]
    diag = review.load(run / "run" / "bag", topics=["/diagnostics"]).diagnostics
    hil = [st for _, sts in diag for st in sts if st["name"].endswith(": hil")]
    v = hil[-1]["values"] if hil else {}
    return {"latches": latches, "gap_max_ms": float(g.max() * 1e3) if g.size else float("nan"),
            "gaps_80": int(np.sum(g >= LATCH_GAP_S)), "catch_ups": int(v.get("catch_ups", -1)),
            "slips": int(v.get("slips", -1)), "max_lag_ms": float(v.get("max_lag_ms", "nan"))}


def run_one(out: Path, who: tuple[str, ...], stall_s: float, every_s: float, once: bool, duration: float, rate: float) -> dict:
    """One run; the nodes ``who`` stopped for ``stall_s`` every ``every_s`` (``once``: one stall) from 1 s after the arm."""
    cmd = [str(ROOT / "scripts" / "heli-run"), "heli_bringup", "launch_rig", "--hil", "--duration", str(duration),
           "--on-error", "report", "--nice", "-5", "--out", str(out / "run"), "--set", "interface:failsafe.timeout_samples:=25",
           "--set", "pid:stale_samples:=25", "--set", f"hil:log_dir:={out / 'hil'}",
           *(["--set", f"hil:catch_up_rate:={rate}"] if rate else [])]
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / "launch.log"
    with open(log_path, "w") as log:
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    stalls = 0
    missing: list[str] = []
    try:
        rx = out / "hil" / "rx.csv"
        deadline = time.monotonic() + 180
        while p.poll() is None and time.monotonic() < deadline and not (rx.exists() and ",arm," in rx.read_text()):
            time.sleep(0.1)  # the board armed: the loop flies from here
        pids = {m[0]: int(m[1]) for m in re.findall(r"started (\w+) \(pid (\d+)", log_path.read_text(errors="replace"))}
        targets = [pids[n] for n in who if n in pids]
        missing = [n for n in who if n not in pids]
        if targets and p.poll() is None:
            time.sleep(1.0)
            while p.poll() is None:
                try:
                    for pid in targets:
                        os.kill(pid, signal.SIGSTOP)
                    time.sleep(stall_s)  # the injected stall itself
                except ProcessLookupError:  # the run ended (its nodes exit before the launcher)
                    break
                finally:
                    for pid in reversed(targets):
                        with contextlib.suppress(ProcessLookupError):
                            os.kill(pid, signal.SIGCONT)
                stalls += 1
                if once:
                    break
                time.sleep(every_s)  # the injection's period, not a wait for a condition
        p.wait(timeout=duration * 3 + 180)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
            p.wait(timeout=30)
    return {**analyse(out), "stalls": stalls, "not_stopped": missing}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=25.0, help="s of flight per run (default 25)")
    ap.add_argument("--stall-ms", type=float, default=58.0, help="ms hil_node (or the graph) is stopped (default 58: "
                    "just under hil_node's max_lag_s, 60 ms, beyond which a lag is slipped)")
    ap.add_argument("--every", type=float, default=1.5, help="s between the stalls (default 1.5)")
    ap.add_argument("--host-stall-ms", type=float, default=150.0, help="ms the interface alone is stopped, once (default 150)")
    ap.add_argument("--old-rate", type=float, default=100.0, help="hil:catch_up_rate of the -old cases (default 100: one burst)")
    ap.add_argument("--cases", default="none,hil,all,host,hil-old,all-old")
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_hil_stall"))
    a = ap.parse_args()
    print(f"bench_hil_stall: {a.out}; load: {uptime()}", flush=True)
    ok = True
    for case in a.cases.split(","):
        base = case.removesuffix("-old")
        who = {"none": (), "hil": ("hil",), "all": GRAPH, "host": ("interface",)}[base]
        stall = (a.host_stall_ms if base == "host" else a.stall_ms) / 1e3
        load0 = uptime()
        r = run_one(a.out / case, who, stall, a.every, base == "host", a.duration, a.old_rate if case.endswith("-old") else 0.0)
        print(f"{case}: {r['stalls']} stalls of {stall * 1e3:.0f} ms ({'+'.join(who) or '-'}); board latched in flight at "
              f"{r['latches'] or 'never'} (AVR s); longest command gap {r['gap_max_ms']:.1f} ms, {r['gaps_80']} >= 80 ms; "
              f"hil catch-ups {r['catch_ups']}, slips {r['slips']}, max lag {r['max_lag_ms']:.1f} ms; {load0}", flush=True)
        if case.endswith("-old"):
            good, want = r["gaps_80"] > 0, "the burst shows the board the stall as host silence (a gap >= 80 ms)"
        elif base == "host":
            good, want = bool(r["latches"]), "a host stall still reaches the board: it latched"
        else:
            good = not r["latches"] and r["gaps_80"] == 0
            want = "no latch in flight, no command gap >= 80 ms"
            if base != "none":
                seen = r["max_lag_ms"] >= 0.8 * stall * 1e3 and r["catch_ups"] >= r["stalls"] - r["slips"]
                good &= seen
                want += "; the stalls were there and caught up at the bounded rate"
        if r["not_stopped"]:
            good, want = False, f"{want}; not stopped (no pid in the launcher's log): {', '.join(r['not_stopped'])}"
        ok &= good
        print(f"{'PASS' if good else 'FAIL'} {case}: {want}", flush=True)
    print(f"bench_hil_stall: {'PASS' if ok else 'FAIL'}", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
