"""What live_view costs the loop: launch_rig without it, with it and no client, with it and one
Foxglove client (tests/live/client.mjs watch: the topics of the shipped layout).

    source scripts/env.sh && python bench/bench_live_view.py [--duration 60] [--repeat 1] [--realtime]

Lockstep (default): the loop speed (sim s per wall s while samples flow, from launch_rig) of
each variant, run in turn (``--repeat N``: N rounds, variants alternated, medians printed).
``--realtime``: real-time pacing at 50 Hz for --duration sim s; the review's missed samples and
command latency per variant. With a client the plant waits for it (``start_subscribers`` 3:
cekf, recorder and live_view's imu/data_raw reader, which exists once the client subscribed),
so the client watches the whole run. Numbers on a shared, loaded machine are indicative only.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "install" / "heli_bringup" / "lib" / "heli_bringup" / "launch_rig"
CLIENT = ROOT / "tests" / "live" / "client.mjs"
LAYOUT = ROOT / "src" / "heli_bringup" / "foxglove" / "heli_rig_layout.json"
VARIANTS = ("without", "live", "live+client")


def layout_topics() -> list[str]:
    """Topics the shipped layout's panels use (what Foxglove subscribes with it), the scene, and
    imu/data_raw (a Raw Messages panel; the plant waits for live_view's reader on it)."""
    text = LAYOUT.read_text()
    topics = set(re.findall(r'"value":\s*"(/[^".]+(?:/[^".]+)*)\.', text))
    return sorted(topics | {"/live_view/scene", "/live_view/tf", "/diagnostics", "/heli/imu/data_raw"})


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def one_run(variant: str, a: argparse.Namespace, out: Path) -> dict:
    """One launch_rig run of ``variant``; its figures."""
    # a node's ERROR (e.g. a stale attitude on a loaded machine) is reported, not a reason to stop:
    # every variant runs its whole duration, so the counts compare
    argv = [str(LAUNCH), "--duration", str(a.duration), "--out", str(out), "--on-error", "report"]
    if a.realtime:
        argv.append("--realtime")
    client = None
    if variant != "without":
        port = free_port()
        argv += ["--live", "--set", f"live_view:port:={port}"]
    if variant == "live+client":
        argv += ["--set", "plant:start_subscribers:=3"]  # cekf, recorder, live_view (subscribed for the client)
        cfg = {"url": f"ws://127.0.0.1:{port}", "topics": layout_topics(), "timeout_s": 3600}
        client = subprocess.Popen([shutil.which("node") or "node", str(CLIENT), "watch", json.dumps(cfg)],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    t0 = time.monotonic()
    p = subprocess.run(argv, capture_output=True, text=True)
    res: dict = {"variant": variant, "rc": p.returncode, "wall_s": time.monotonic() - t0}
    if client is not None:
        client.terminate()
        log = client.communicate(timeout=20)[0]
        counts = [json.loads(x) for x in log.splitlines() if x.startswith('{"event":"counts"')]
        res["client_messages"] = sum(counts[-1]["messages"].values()) if counts else 0
        res["client_subscribed"] = '"event":"subscribed"' in log
    m = re.search(r"loop speed \(.*\): ([\d.]+)x real time", p.stdout)
    res["loop_speed"] = float(m.group(1)) if m else float("nan")
    mj = out / "report" / "metrics.json"
    if mj.exists():
        lp = json.loads(mj.read_text()).get("loop", {})
        res["missed_samples"] = lp.get("missed_samples")
        res["latency_p99_ms"] = lp.get("latency_ms", {}).get("p99")
    cpu = re.search(r"CPU s per node: (.*)", p.stdout)
    res["cpu_s"] = cpu.group(1) if cpu else ""
    ran = re.search(r"ran ([\d.]+) s of sim time", p.stdout)
    res["sim_s"] = float(ran.group(1)) if ran else float("nan")
    if p.returncode != 0:
        fails = [ln for ln in p.stdout.splitlines() if ln.startswith("[review] FAIL") or "FAILED" in ln]
        sys.stderr.write("\n".join(fails[-6:]) + "\n" + p.stderr[-2000:])
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="sim s per run")
    ap.add_argument("--repeat", type=int, default=1, help="rounds of the variants")
    ap.add_argument("--realtime", action="store_true", help="real-time pacing (missed samples, latency)")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"comma list of {VARIANTS}")
    ap.add_argument("--out", default="", help="run folders (default: a temporary folder)")
    a = ap.parse_args()
    base = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_live_view_"))
    variants = [v for v in a.variants.split(",") if v]
    runs: list[dict] = []
    for i in range(a.repeat):
        for v in variants:
            r = one_run(v, a, base / f"{v}_{i}")
            runs.append(r)
            extra = f", client got {r.get('client_messages')} messages" if "client_messages" in r else ""
            print(f"[bench_live_view] round {i} {v:12s}: {r['sim_s']:.1f} s sim, loop {r['loop_speed']:.2f}x, "
                  f"missed {r.get('missed_samples')}, "
                  f"latency p99 {r.get('latency_p99_ms')} ms, rc {r['rc']}{extra}; CPU s {r['cpu_s']}", flush=True)
    mode = "real time" if a.realtime else "lockstep"
    print(f"\n=== bench_live_view: {mode}, {a.duration:g} s sim per run, {a.repeat} round(s) ===")
    base_speed = None
    for v in variants:
        rs = [r for r in runs if r["variant"] == v]
        sp = statistics.median(r["loop_speed"] for r in rs)
        base_speed = sp if v == "without" else base_speed
        rel = f" ({100.0 * (sp / base_speed - 1.0):+.1f} % vs without)" if base_speed and v != "without" else ""
        missed = [r.get("missed_samples") for r in rs]
        print(f"{v:12s}: loop speed median {sp:.2f}x{rel}; per run {[round(r['loop_speed'], 2) for r in rs]}; "
              f"missed samples {missed}; latency p99 ms {[r.get('latency_p99_ms') for r in rs]}")
    # launch_rig exits 1 when the review fails a check (e.g. late commands on a loaded machine): the
    # figures are still printed; a run that did not cover its duration is the bench's failure
    return 0 if all(r["sim_s"] >= a.duration - 0.1 for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
