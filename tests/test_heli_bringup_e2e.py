"""End-to-end: the full graph as real processes via launch_rig, recorded and reviewed.

1. Simulation, lockstep, the 60 s fig. 4.13 scenario: every step's steady-state error
   < 1 deg, estimator RMS < 2 deg, zero missed samples, report files non-empty.
2. Hardware path: interface_node on the pty firmware emulator instead of the plant:
   commands reach the emulator, the bag holds its samples.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import yaml

from harness import executable, wait_for
from heli_bringup import metrics, review

FIGS = ["fig_4_13_references.png", "fig_4_14_response.png", "fig_4_15_rotor_state.png", "fig_4_16_commands.png",
        "fig_4_3_to_4_5_estimators.png", "latency.png"]


SIM_PLANT = Path(__file__).resolve().parents[1] / "src" / "heli_bringup" / "config" / "sim_plant.yaml"


def _bag_counts(bag) -> dict[str, int]:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}


def test_sim_fig_4_13_closed_loop_recorded_and_reviewed(procs, tmp_path):
    out = tmp_path / "run"
    p = procs.start("launch_rig", [executable("heli_bringup", "launch_rig"), "--duration", "60", "--out", out, "--check"])
    wait_for(lambda: not p.alive(), 600.0, "launch_rig to finish the 60 s scenario", poll=0.5)
    assert p.popen.returncode == 0, p.log()[-6000:]
    res = json.loads((out / "report" / "metrics.json").read_text())
    steady = [s for s in res["steps"] if s["steady"]]
    assert res["response_source"] == "ground_truth"
    assert len({s["axis"] for s in steady}) == 3 and len(steady) >= 9, res["steps"]
    bad = [(s["axis"], s["t_start"], s["ess"]) for s in steady if not abs(s["ess"]) < 1.0]
    assert not bad, f"steps with |e_ss| >= 1 deg: {bad}"
    assert res["estimator"]["cekf"]["angle"]["rms"] < 2.0, res["estimator"]
    assert res["loop"]["missed_samples"] == 0, res["loop"]
    assert res["loop"]["latency_ms"]["n"] >= 0.99 * res["samples"]
    assert res["sim_duration_s"] >= 59.9
    for f in ["summary.md", "metrics.json", *FIGS]:
        assert (out / "report" / f).stat().st_size > 0, f
    counts = _bag_counts(out / "bag")
    clock_every = yaml.safe_load(SIM_PLANT.read_text())["/**"]["ros__parameters"]["lockstep_clock_every"]
    # lockstep: /clock on every n-th sample (sim_plant.yaml) and the last one
    assert counts["/heli/imu/data_raw"] == 3001 and counts["/clock"] == len({*range(0, 3001, clock_every), 3000})
    assert counts["/heli/actuator_cmd"] >= 3000 and counts["/heli/pid_state"] >= 3000
    # sample 0 waited for the launcher's own /clock reader too (recorder, estimator, controller + 1),
    # so its progress and loop-speed figures exist even for a run of a few wall seconds
    assert "start_clock_subscribers:=4" in (out / "logs" / "plant.log").read_text()
    assert re.search(r"loop speed .*: [0-9.]+x real time", p.log()), p.log()[-3000:]


def test_hardware_graph_on_firmware_emulator(procs, tmp_path):
    link = tmp_path / "ttyHELI"
    stats = tmp_path / "emulator_stats.json"
    emu = procs.node("heli_interface", "firmware_emulator", args=["--link", str(link), "--rate", "50", "--stats", str(stats)])
    wait_for(lambda: link.exists() or not emu.alive(), 30.0, "the emulator's pty link")
    assert emu.alive(), emu.log()
    out = tmp_path / "run"
    # This VM's host stops both CPUs for up to ~160 ms at a time (bench/vcpu_stalls.py): every process,
    # the emulator included, freezes, and a wall-clock watchdog then sees 100 ms without samples. The
    # fail-safe timing itself is tested in tests/faults; this test checks the hardware graph's wiring,
    # so it gives the interface's watchdog and pid's staleness 0.5 s instead of 0.1 / 0.06 s.
    p = procs.start("launch_rig", [executable("heli_bringup", "launch_rig"), "--hardware", "--link", link, "--duration", "12",
                                   "--out", out, "--set", "interface:failsafe.timeout_samples:=25",
                                   "--set", "pid:stale_samples:=25"])
    wait_for(lambda: not p.alive(), 180.0, "launch_rig --hardware to finish", poll=0.5)
    assert p.popen.returncode == 0, p.log()[-6000:]
    st = json.loads(stats.read_text())
    assert st["commands_ok"] > 100, st
    counts = _bag_counts(out / "bag")
    # The interface starts last and holds its stream until cekf and the recorder are matched on
    # imu/data_raw (start_subscribers 2: DDS discovery, 2.4-3.3 s here under load): the bag has the
    # stream from its first sample; the emulator's samples before it were read, not published.
    assert "stream started: 2 of 2 imu/data_raw readers matched" in (out / "logs" / "interface.log").read_text()
    assert counts["/heli/imu/data_raw"] >= 0.6 * st["samples_sent"], (counts, st)
    assert counts["/heli/imu/data_raw"] >= 12 * 50 * 0.5, counts
    # while the controller runs (its first to its last command), it answers the samples: the interface
    # streams before the controller is up and after it is stopped (first, at the end), so whole-bag
    # counts say nothing about the loop
    run = review.load(out / "bag", topics=["/heli/imu/data_raw", "/heli/actuator_cmd"])
    imu = np.asarray(run.series["/heli/imu/data_raw"].stamp, dtype=np.int64)
    cmd = np.asarray(run.series["/heli/actuator_cmd"].stamp, dtype=np.int64)
    assert cmd.size >= 12 * 50 * 0.5, counts
    during = imu[(imu >= cmd.min()) & (imu <= cmd.max())]
    answered, _ = metrics.match_stamps(during, cmd)
    assert answered.size >= 0.9 * during.size, (answered.size, during.size, counts)
    assert "/clock" not in counts and "/heli/ground_truth" not in counts
    assert (out / "report" / "summary.md").stat().st_size > 0
    # the review passes the hardware run (the controller stopped first, then the interface's fail-safe,
    # is the run's designed end), except that a real-time loop on this VM misses samples in the host's
    # CPU stalls (README "Real time": 4.6 % late or unanswered over 600 s in bench_realtime; 2.6 % in a
    # 12 s run here): bounded at 10 %, not zero
    res = json.loads((out / "report" / "metrics.json").read_text())
    failed = {k for k, ok in res["checks"].items() if not ok} - {"zero missed samples"}
    assert not failed, res["failures"]
    assert res["loop"]["missed_samples"] <= 0.10 * answered.size, res["loop"]


def test_hardware_graph_on_the_firmware_in_simavr(procs, tmp_path):
    """launch_rig --hil: the hardware graph against the rig's firmware .elf in simavr with the plant
    behind its pins (hil_node), fig. 4.13 in real time for 25 s: the board is armed at the run's
    start and the controller flies the physics through the serial path without the board latching
    (no node ERROR), hil_node's ground truth (stamped with the interface's stamps) scores the
    estimator as in a simulated run. The fig. 4.13 step criterion (|e_ss| < 1 deg) needs the full
    60 s and a host that meets its deadlines: bench/bench_hil.py (README figures); here the steps
    are printed, and the samples missed in this VM's CPU stalls are bounded as in the emulator test."""
    out = tmp_path / "run"
    # --nice -5: the graph's nodes get 3x the CPU share of this machine's other load (a real-time run);
    # the interface's watchdog and pid's staleness 0.5 s as in the emulator test above (host CPU stalls;
    # the board's own 100 ms watchdog is the firmware's and stays)
    p = procs.start("launch_rig", [executable("heli_bringup", "launch_rig"), "--hil", "--duration", "25", "--out", out, "--nice", "-5",
                                   "--set", "interface:failsafe.timeout_samples:=25", "--set", "pid:stale_samples:=25",
                                   "--on-error", "report"])
    wait_for(lambda: not p.alive(), 240.0, "launch_rig --hil to finish", poll=0.5)
    res = json.loads((out / "report" / "metrics.json").read_text())
    counts = _bag_counts(out / "bag")
    assert counts["/heli/ground_truth"] >= 0.95 * counts["/heli/imu/data_raw"], counts  # truth for (almost) every sample
    # from the first sample: hil_node took the samples once the recorder was matched on its truth topics
    # (start_truth_subscribers), the interface streamed once hil_node, cekf and the recorder were matched
    # (start_subscribers 3); a fresh-clone CI run of main had no /heli/ground_truth at all in this bag
    first = review.load(out / "bag", topics=["/heli/imu/data_raw", "/heli/ground_truth"]).series
    assert first["/heli/ground_truth"].stamp[0] == first["/heli/imu/data_raw"].stamp[0], counts
    assert res["response_source"] == "ground_truth"
    run = review.load(out / "bag", topics=["/diagnostics", "/heli/actuator_cmd"])
    hil = [st for _, sts in run.diagnostics for st in sts if st["name"].endswith(": hil")]
    last_cmd_ns = int(max(run.series["/heli/actuator_cmd"].arrays()[1]))
    # the board never latched itself while the controller flew (the host met the board's 100 ms deadline)
    latched = [(t, st["message"]) for t, sts in run.diagnostics for st in sts
               if st["name"].endswith(": board") and st["level"] >= 2 and t < last_cmd_ns]
    # (a stall of hil_node itself is no host silence: its pacer catches it up at 1.25x, not in a burst the
    # board would see as 50-60 ms more without a command; the figures name which side stalled)
    pacing = {k: hil[-1]["values"].get(k) for k in ("slips", "catch_ups", "max_lag_ms")} if hil else {}
    assert not latched, (latched[:3], pacing)
    boards = [st for _, sts in run.diagnostics for st in sts if st["name"].endswith(": board")]
    assert any(st["values"]["board.state"] == "armed" for st in boards), boards[-1:]  # armed by the run's start
    assert hil and hil[-1]["values"]["gimbal_released"] == "True", hil[-1:]  # the rotor came on: the ESC pulse flew
    rtf = [float(st["values"]["real_time_factor"]) for st in hil[2:-1]]
    steady = [(s["axis"], s["index"], round(s["ess"], 3)) for s in res["steps"] if s["steady"]]
    hv = hil[-1]["values"]  # the catch-ups: stalls of hil_node caught up at 1.25x (heli_model_sim.hil.Pacer), not in a burst
    print(f"hil real-time factor per second: min {min(rtf):.3f} median {np.median(rtf):.3f}; slips {hv['slips']}; "
          f"catch-ups {hv.get('catch_ups')}; max lag {float(hv['max_lag_ms']):.1f} ms; "
          f"steps e_ss {steady}; estimator RMS {res['estimator']['cekf']['angle']['rms']:.3f} deg; "
          f"missed samples {res['loop']['missed_samples']}")
    assert res["estimator"]["cekf"]["angle"]["rms"] < 2.0, res["estimator"]
    # not here: the step criterion (bench_hil), zero missed samples (this VM's stalls; bounded below), and
    # the end-of-run timing checks of a hardware run ("controller answered to the end", and the interface's
    # own fail-safe ERROR after the controller stopped first; the launcher counted --duration from
    # discovering the interface's publisher, on this loaded VM up to 2 s after the recorder's first sample,
    # and since the interface holds its stream from that stream's start: not yet measured over CI runs);
    # the board's latch while the controller flew is asserted above
    failed = {k for k, ok in res["checks"].items() if not ok} - {"zero missed samples", "every step: abs(e_ss) < 1.0 deg",
                                                               "controller answered to the end", "no node ERROR in /diagnostics"}
    assert not failed, res["failures"]
    errors = [e for e in res["integrity"]["diagnostics_errors"] if not e["name"].endswith(": fail-safe")]
    assert not errors, errors
    # samples lost or unanswered (not the late commands: host latency in this VM's CPU stalls, counted apart by the bench)
    assert res["loop"]["sample_gaps"] + res["loop"]["unanswered_samples"] <= 0.10 * res["samples"], res["loop"]
