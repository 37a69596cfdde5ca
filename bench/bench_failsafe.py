"""Fail-safe latency of interface_node after the last valid sample (issue 11), printed.

    source scripts/env.sh && python bench/bench_failsafe.py [--trials 20] [--mode silent|garbage] [--timeout-samples 5]
    source scripts/env.sh && python bench/bench_failsafe.py --sigint 10

interface_node runs on an independent pty device (tests/faults/interface_pty.py: literal table
3.1 lines written to the pty master at 50 Hz), a controller in this process answers every
sample (like pid_node), so the outputs are live. Each trial stops the valid lines (silence, or
garbage-only lines) and measures the time from the last valid line written to the pty until the
neutral line is read back on the pty master; then ~/clear_failsafe and the stream resume for the
next trial. Goal: p99 <= 120 ms with failsafe.timeout_samples = 5 at 50 Hz (100 ms timeout).

``--sigint N``: N shutdown trials instead: a fresh interface_node each time (every other one
started with SIGINT inherited as ignored, like ``node &`` in a script; every third one stopped
with SIGTERM), outputs live with the ESC ramping, the signal at a random moment; a trial passes
when the process exits 0, its log has no traceback, and the wire's lines after the first neutral
line that follows the signal are all neutral. Goal: N of N.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from faults.interface_pty import NEUTRAL, PtyDevice, Streamer  # noqa: E402
from faults.interface_rig import CLEAR, Diags, EchoController, first_neutral_after, go_live, start_interface  # noqa: E402

from harness import Procs, RosProbe, executable, ros_env, wait_for  # noqa: E402


def sigint_trials(n: int) -> int:
    """Shutdown trials (module docstring); returns the number that passed."""
    tmp = Path(tempfile.mkdtemp(prefix="bench_failsafe_sigint_"))
    probe = RosProbe("bench_failsafe")
    dev = PtyDevice(tmp / "tty")
    st = Streamer(dev, 0.02)
    rng = random.Random(1)
    ok = 0
    try:
        diags = Diags(probe)
        EchoController(probe)
        for k in range(n):
            ignored = k % 2 == 1
            sig = signal.SIGTERM if k % 3 == 2 else signal.SIGINT
            log = tmp / f"trial{k}.log"
            argv = [executable("heli_interface", "interface_node"), "--ros-args", "-p", f"serial.port:={tmp / 'tty'}",
                    "-p", "diagnostics_period_s:=0.2", "-p", "esc.arm_s:=0.0", "-p", "esc.ramp_per_s:=0.05"]
            with open(log, "wb") as f:
                p = subprocess.Popen(
                    argv, env=ros_env(int(os.environ["ROS_DOMAIN_ID"])), stdout=f, stderr=subprocess.STDOUT, start_new_session=True,
                    preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if ignored else None,
                )
            n1 = len(dev.lines())
            try:
                go_live(dev, diags, probe, after=n1, esc_at_least=0.5)
                time.sleep(rng.random())
                n1 = len(dev.lines())
                p.send_signal(sig)
                rc: int | str = p.wait(20)
            except (subprocess.TimeoutExpired, AssertionError) as e:
                p.kill()
                p.wait(5)
                rc = f"{type(e).__name__}: {e}"
            lines = [ln for _, ln in dev.lines()[n1:]]
            first = next((i for i, ln in enumerate(lines) if ln == NEUTRAL), None)
            text = log.read_text(errors="replace")
            good = rc == 0 and "Traceback" not in text and first is not None and all(ln == NEUTRAL for ln in lines[first:])
            ok += good
            how = f"{signal.Signals(sig).name}{' (SIGINT ignored at start)' if ignored else ''}"
            last = "neutral last" if lines and lines[-1] == NEUTRAL else "NOT neutral last"
            print(f"trial {k + 1:2d}: {how:34s} rc {rc}, {last}{'' if good else '  FAIL, log ' + str(log)}", flush=True)
    finally:
        st.stop()
        dev.close()
        probe.close()
    print(f"shutdown trials passed (exit 0, no traceback, neutral first and last): {ok}/{n}")
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--mode", choices=["silent", "garbage"], default="silent", help="what replaces the valid lines")
    ap.add_argument("--timeout-samples", type=int, default=5, help="failsafe.timeout_samples")
    ap.add_argument("--sigint", type=int, default=0, help="run N shutdown trials instead (SIGINT / SIGTERM)")
    a = ap.parse_args()
    if a.sigint:
        return 0 if sigint_trials(a.sigint) == a.sigint else 1
    from std_srvs.srv import Trigger

    tmp = Path(tempfile.mkdtemp(prefix="bench_failsafe_"))
    procs = Procs(domain_id=int(os.environ["ROS_DOMAIN_ID"]), log_dir=tmp)
    probe = RosProbe("bench_failsafe")
    dev = PtyDevice(tmp / "tty")
    st = Streamer(dev, 0.02)
    lat: list[float] = []
    causes: list[str] = []
    try:
        diags = Diags(probe)
        ctl = EchoController(probe)
        start_interface(procs, tmp / "tty", f"failsafe.timeout_samples:={a.timeout_samples}", "esc.arm_s:=0.0")
        rng = random.Random(0)
        for k in range(a.trials):
            go_live(dev, diags, probe)
            time.sleep(0.2 + rng.random() * 0.02)  # live for a while; a random phase within the sample period
            st.set(a.mode)
            hit = wait_for(lambda: first_neutral_after(dev, st.last_valid_ns), 5, "the neutral line")
            lat.append((hit[0] - st.last_valid_ns) / 1e6)
            s = diags.wait(": fail-safe", lambda lv, m, v: v["state"] == "tripped", 5, "tripped")
            causes.append(s[2]["reason"].split(" for ")[0])
            print(f"trial {k + 1:2d}: {lat[-1]:6.1f} ms ({causes[-1]})", flush=True)
            st.set("valid")
            n = ctl.samples
            wait_for(lambda n=n: ctl.samples >= n + 3, 10, "samples again")
            wait_for(lambda: probe.call(Trigger, CLEAR, Trigger.Request()).success, 10, "~/clear_failsafe accepted")
    finally:
        st.stop()
        dev.close()
        procs.stop_all()
        probe.close()
    x = np.asarray(lat)
    timeout_ms = a.timeout_samples * 20.0
    print(
        f"fail-safe latency after the last valid sample ({a.mode}, timeout {timeout_ms:.0f} ms, n={len(x)}): "
        f"p50 {np.percentile(x, 50):.1f} ms, p99 {np.percentile(x, 99):.1f} ms, max {x.max():.1f} ms, min {x.min():.1f} ms"
    )
    print(f"causes: {sorted({c: causes.count(c) for c in causes}.items())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
