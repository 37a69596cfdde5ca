"""Issue 21 items 5-7 on real graph runs (launch_rig, real processes, real MCAP bags); the
synthetic cases are in test_faults_review_honest.py.

- A lockstep run whose plant stops at 15 s of the 30 s planned (``--set plant:end_time:=15``),
  reviewed by launch_rig into a report folder where every output is /dev/full (each write
  fails with ENOSPC, as on a full disk; no root, no mount): the verdict and the checks are
  printed, the unwritten files named, exit 1, no traceback (main a205a20: ENOSPC traceback at
  launcher.py:557); fig. 4.13's pitch step at 20 s, planned but never flown, fails "every
  step" by name (a205a20: PASS).
- The hardware path on the firmware emulator, the link lost early in a 12 s run (the emulator
  killed): the interface's FAIL-SAFE ERROR after the last sample fails "no node ERROR in
  /diagnostics" (a205a20: PASS, the window ended at the last sample).
"""

from __future__ import annotations

import json
import re
import signal

import pytest

from harness import executable, wait_for
from heli_bringup import review

pytestmark = pytest.mark.slow

OUTPUTS = ["metrics.json", "summary.md", "fig_4_13_references.png", "fig_4_14_response.png", "fig_4_15_rotor_state.png",
           "fig_4_16_commands.png", "fig_4_3_to_4_5_estimators.png", "latency.png"]
ESS = "every step: abs(e_ss) < 1.0 deg"


def test_launcher_review_on_a_full_disk_and_a_step_never_flown(procs, tmp_path):
    out = tmp_path / "run"
    report = out / "report"
    report.mkdir(parents=True)
    for n in OUTPUTS:
        (report / n).symlink_to("/dev/full")
    lr = procs.start("launch_rig", [executable("heli_bringup", "launch_rig"), "--duration", "30", "--out", out, "--cpu-latency-us", "-1",
                                    "--set", "plant:end_time:=15", "--stall-timeout", "3"])
    wait_for(lambda: not lr.alive(), 240.0, "launch_rig to stop", poll=0.2)
    log = lr.log()
    assert lr.popen.returncode == 1, log[-4000:]
    assert "Traceback" not in log, log[-4000:]
    lines = log.splitlines()
    assert any(x.startswith("[review] FAIL: ") and "checks passed" in x for x in lines), log[-3000:]
    assert "[review] FAIL  run covers its planned duration: run cut short: sensor stamps span 15.00 s of the 30 s planned" in lines
    [ess] = [x for x in lines if x.startswith(f"[review] FAIL  {ESS}: ")]
    assert "1 of fig_4_13's 2 planned steps not flown: pitch at 20 s" in ess, ess
    unwritten = sorted(x.split()[3].rstrip(":") for x in lines if x.startswith("[review] NOT WRITTEN  "))
    assert unwritten == sorted(OUTPUTS), log[-3000:]
    assert all("disk full (ENOSPC" in x for x in lines if x.startswith("[review] NOT WRITTEN  "))
    assert any(x.startswith("[launch_rig] report incomplete: 8 output(s)") for x in lines), log[-3000:]
    assert not any(x.startswith("[launch_rig] report: ") for x in lines)
    # the same bag reviewed into a writable folder: the step is named in metrics.json too
    res = review.review(out / "bag", tmp_path / "rep", progress=False)
    assert res["profile_steps"]["missing"] == [{"axis": "pitch", "t": 20.0, "why": "not flown"}]
    assert json.loads((tmp_path / "rep" / "metrics.json").read_text())["checks"][ESS] is False


def test_hardware_link_loss_failsafe_error_fails_the_review(procs, tmp_path):
    link = tmp_path / "ttyHELI"
    emu = procs.node("heli_interface", "firmware_emulator", args=["--link", str(link), "--rate", "50"])
    wait_for(lambda: link.exists() or not emu.alive(), 30.0, "the emulator's pty link")
    assert emu.alive(), emu.log()
    out = tmp_path / "run"
    # relaxed watchdogs as in test_heli_bringup_e2e (this VM's host stalls both CPUs up to ~160 ms)
    lr = procs.start("launch_rig", [executable("heli_bringup", "launch_rig"), "--hardware", "--link", link, "--duration", "12",
                                    "--out", out, "--cpu-latency-us", "-1", "--set", "interface:failsafe.timeout_samples:=25",
                                    "--set", "pid:stale_samples:=25"])
    wait_for(lambda: "interface publishing after" in lr.log() or not lr.alive(), 120.0, "the interface to publish")

    def answered() -> int:
        """Commands the emulator took so far (its once-a-second 'commands N ok' line): the loop is closed."""
        ok = re.findall(r"commands (\d+) ok", emu.log())
        return int(ok[-1]) if ok else 0

    def recorded() -> int:
        """imu/data_raw samples the recorder has flushed (its health record, rewritten at each flush)."""
        from heli_bringup import recorder_health

        h = recorder_health.read(out / "bag") or {}
        return int(((h.get("flushed") or {}).get("/heli/imu/data_raw")) or 0)

    # the loop closed for 3 s (150 commands answered); the interface streams only once cekf and the
    # recorder are matched on imu/data_raw (start_subscribers, set by launch_rig), so the recorder has
    # every one of those samples: flushed within its next flushes (flush_period 0.5 s). In fresh-clone
    # CI runs of a293e5f, before that hold, it had none with 180 commands answered.
    wait_for(lambda: answered() >= 150 or not lr.alive(), 90.0, "150 commands answered")
    assert lr.alive(), lr.log()[-4000:]
    wait_for(lambda: recorded() >= 100, 5.0, "100 imu/data_raw samples in the bag with 150 commands answered")
    assert lr.alive(), lr.log()[-4000:]
    emu.signal(signal.SIGKILL)  # the link is lost: no samples, no commands reach the rig
    wait_for(lambda: not lr.alive(), 120.0, "launch_rig to stop", poll=0.2)
    log = lr.log()
    assert lr.popen.returncode == 1 and "Traceback" not in log, log[-4000:]
    res = json.loads((out / "report" / "metrics.json").read_text())
    ig = res["integrity"]
    assert ig["clock"] == "wall" and ig["planned_s"] == 12.0
    assert res["checks"]["no node ERROR in /diagnostics"] is False, res["failures"]
    assert ig["error_window"]["basis"] == "planned end (the controller stopped before it)", ig["error_window"]
    why = res["reasons"]["no node ERROR in /diagnostics"]
    assert "interface" in why and "FAIL-SAFE" in why, why
    assert any(e["first_s"] > ig["answered_until_s"] for e in ig["diagnostics_errors"]), ig
    assert "[review] FAIL  no node ERROR in /diagnostics: " in log
