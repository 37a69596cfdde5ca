"""launch_rig --params-file FILE --spec FILE (issue 24) as real processes: a 25 s lockstep fig. 4.13
run (the yaw step at 10 s and the pitch step at 20 s) with a gains file, reviewed against the
default spec, which these gains cannot meet (the verdict names axis, step and criterion), then the
same bag reviewed against a lenient spec (passes). The gains file is shown to reach pid_node: the
pitch step's overshoot in the graph is the offline closed loop's with the file, not without it."""

from __future__ import annotations

import json
import subprocess

import yaml

from harness import executable, wait_for
from heli_bringup import closed_loop, perf_spec
from heli_controller.config import tuned_params

DURATION = 25.0
GAINS = {"pitch.p": 45.0}  # tuned gains have pitch.p 30: offline, 25 s, the pitch overshoot drops from 31.7 % to 19.9 %


def _offline_pitch_overshoot(values: dict) -> float:
    run = closed_loop.simulate(values, t_end=DURATION)
    (s,) = [s for s in closed_loop.step_metrics(run) if s.axis == "pitch" and abs(s.t_start - 20.0) < 0.1]
    return s.overshoot_pct


def test_params_file_and_spec_verdicts(procs, tmp_path):
    gains = tmp_path / "gains.yaml"
    gains.write_text(yaml.safe_dump({"/heli/pid": {"ros__parameters": {"pitch": {"p": GAINS["pitch.p"]}}}}))
    out = tmp_path / "run"
    spec = perf_spec.default_spec_path()
    p = procs.start("launch_rig", [executable("heli_bringup", "launch_rig"), "--duration", str(DURATION), "--out", out,
                                   "--params-file", gains, "--spec", spec, "--check"])
    wait_for(lambda: not p.alive(), 300.0, "launch_rig to finish the 25 s scenario", poll=0.5)
    log = p.log()
    assert p.popen.returncode == 1, log[-6000:]
    res = json.loads((out / "report" / "metrics.json").read_text())
    failed = [k for k, ok in res["checks"].items() if not ok]
    assert failed and all(k.startswith("spec ") for k in failed), (failed, res["reasons"])  # only the spec fails
    assert "[review] FAIL  spec pitch: every step meets spec_default.yaml: pitch step at 20.0 s: overshoot " in log, log[-6000:]
    assert "[review] FAIL  spec yaw: every step meets spec_default.yaml: yaw step at 10.0 s: overshoot " in log
    assert "no roll reference step recorded" in res["reasons"]["spec roll: every step meets spec_default.yaml"]  # roll's at 30 s
    assert "FAILED (--check): review checks failed: spec roll" in log
    steps = {s["axis"]: s for s in res["spec"]["steps"]}
    assert set(steps) == {"pitch", "yaw"} and steps["pitch"]["ess_truth"] is not None

    # the file reached the controller: the graph's pitch overshoot is the offline loop's with it
    graph = steps["pitch"]["overshoot_pct"]
    with_file, without = _offline_pitch_overshoot({**tuned_params(), **GAINS}), _offline_pitch_overshoot(tuned_params())
    assert without - with_file > 5.0  # the file matters offline
    assert abs(graph - with_file) < abs(graph - without), (graph, with_file, without)

    lenient = tmp_path / "lenient.yaml"
    axis = {"overshoot_pct": 60.0, "settling_s": 10.0, "settling_band_pct": 5.0, "ess_deg": 1.0}
    lenient.write_text(yaml.safe_dump({"pitch": axis, "yaw": dict(axis), "gain_margin_db": 6.0, "phase_margin_deg": 45.0}))
    r = subprocess.run([str(executable("heli_bringup", "review")), str(out / "bag"), "--out", str(tmp_path / "rep2"),
                        "--spec", str(lenient), "--check", "--no-progress"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "[review] PASS  spec pitch: every step meets lenient.yaml" in r.stdout
    assert "[review] PASS  spec yaw: every step meets lenient.yaml" in r.stdout

