"""Validation of sysid on simulated data (issue 16): perturbed truths, fit from the nominal file.

For each seed: "true" parameters = belt_cpx.yaml with every candidate of the default set
multiplied by U(0.7, 1.3) (rng seed 100 + seed); three 60 s closed-loop runs on the plant core
with the simulated SEN-10724 noise, the CEKF and the tuned PIDs (heli_sysid.recording.closed_loop)
with multisine / 3211 / chirp excitation on all four inputs on stepped references (+-10 / 10 / 20 deg
roll / pitch / yaw, 5 s dwell, thesis 4.6 style: large angles separate gravity from rotor torques);
a held-out run with another excitation (doublets) on other steps (+-8 / 8 / 30 deg, 4 s dwell) and
another noise seed. All four are written as rosbag2 MCAP bags and fitted by the sysid CLI
(``sysid --bag x3 --held-out H --model-file belt_cpx.yaml``, timed end to end: bag reading,
fit, report) from the nominal file. Prints per parameter: truth, fit, error, 95 % interval,
status and whether an *identified* one passes (within 5 %, or within its interval and the
interval < 10 %); the held-out prediction RMS (heli_sysid.predict: recorded commands + the fixed
output injection and the per-window offsets of the measured roll/pitch, re-initialised every 10 s) of the
twin, the prior and the true model, and the true model's without the offsets (ground truth scoring alone).

    python bench/bench_sysid.py [--seeds|--truths 0 1 2] [--duration 60] [--out /tmp/bench_sysid] [--vibration] [--joints 3]

``--vibration``: the rotor's vibration on the simulated board, as plant_node has it (1P/2P tones,
broadband; the CEKF's attitude then carries 0.3-0.7 deg biases): see the README for what it does.

``--joints N`` (issue 23): the runs also record the gimbal pots (the first N of pitch, roll, yaw) as
plant_node reads them: per truth seed the pots of ``pot_sim.draw_truths(seed)`` (gain 1 +- 5 %,
offset +- 10 deg, 1.5 % nonlinearity, 1 mV noise, 10-bit analogRead), calibrated first from one
simulated sweep (``pot_sweep.simulate_sweep`` + ``joint_calibration.calibrate_joints``, as
``calibrate joints`` does), then raw counts -> that calibration -> the fault checks
(``joint_reader.SimulatedJoints``). The loop is unchanged (the estimator's attitude still drives the
PIDs, aiding off); sysid then takes the joint angles as the attitude measurement (heli_sysid.bags:
N = 3 the whole attitude, N = 2 the tilt with the estimator's heading). Bags are cached per
truth, board and N under ``--out``.

Per truth a PASS/FAIL line: the twin's held-out RMS < 1 deg on every axis (roll, pitch, yaw);
exit 1 on a miss.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from heli_controller.excitation import Excitation
from heli_model_sim.model import load_model_params
from heli_model_sim.model_params import ModelParams, default_model_file
from heli_sysid import bags, cli
from heli_sysid import parameters as P
from heli_sysid.predict import rms_deg
from heli_sysid.recording import closed_loop, steps
from heli_sysid.report import identified, status

GOAL_DEG = 1.0  # the twin's held-out RMS per axis (issue 16 / issue 23 must-show)

ALL = ("collective", "lateral", "longitudinal", "pedal")
TRAIN_STEPS = [partial(steps, amp_deg=(10.0, 10.0, 20.0), dwell=5.0, start=4.0 + i) for i in range(3)]
HELD_OUT_STEPS = partial(steps, amp_deg=(8.0, 8.0, 30.0), dwell=4.0, start=5.0)


def load() -> str:
    """The machine's load averages (1, 5, 15 min), for beside every time."""
    return "load " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def simulated_joints(seed: int, n_fields: int):
    """The rig's pots for truth ``seed`` (module docstring), calibrated from a simulated sweep;
    -> (heli_msgs_py.joint_reader.SimulatedJoints, the calibration's report lines)."""
    from heli_interface.joint_calibration import Sweep, calibrate_joints
    from heli_msgs_py.joint_reader import SimulatedJoints
    from heli_msgs_py.pot_sim import draw_truths
    from heli_msgs_py.pot_sweep import simulate_sweep

    sw = simulate_sweep(draw_truths(seed), np.eye(3), seed=seed)  # the simulated board sits square on the fork
    cal = calibrate_joints(Sweep(sw.t, sw.gyro, sw.accel, sw.mag, sw.adc[:, :n_fields]), field_heading_rad=sw.field_heading_rad)
    values = {"joint_fields": n_fields, "pot_errors": True, "pot_dropout": 0.0, "joints.chain": "yaw,pitch,roll", **cal.params()}
    return SimulatedJoints(values, seed, True, 0.02), cal.report()


@dataclass
class Twin:
    """One truth's sysid twin (:func:`fit_twin`)."""

    seed: int
    truth: ModelParams  # the perturbed "true" model
    true_values: dict[str, float]  # its candidate values
    dir: Path  # the truth's folder: bags, twin/
    twin_dir: Path  # sysid's output folder: model.yaml, intervals.yaml, report.md
    res: Any  # heli_sysid FitResult (None when a cached twin was reused)
    wall_s: float  # sysid end to end (nan: cached)
    load_before: str
    held_out: Path


def perturbed_truth(seed: int, base: ModelParams | None = None) -> tuple[ModelParams, dict[str, float]]:
    """Truth ``seed``: belt_cpx.yaml with every candidate of the default set x U(0.7, 1.3) (rng seed 100 + seed)."""
    base = base if base is not None else load_model_params()
    rng = np.random.default_rng(100 + seed)
    tv = {k: P.value_of(base, k) * rng.uniform(0.7, 1.3) for k in P.DEFAULT_SET}
    return P.with_values(base, tv), tv


def fit_twin(seed: int, root: Path, duration: float = 60.0, max_nfev: int = 20, vibration: bool = False, joints: int = 0,
             reuse: bool = False) -> Twin:
    """Truth ``seed``'s bags (cached under ``root``) and their sysid twin (``reuse``: a twin already fitted there is kept)."""
    truth, tv = perturbed_truth(seed)
    d = Path(root) / f"seed{seed}{'_vib' if vibration else ''}{f'_joints{joints}' if joints else ''}_{duration:g}s"
    d.mkdir(parents=True, exist_ok=True)
    pots = None
    if joints:
        pots, cal_lines = simulated_joints(seed, joints)
        print(f"\n== truth seed {seed}: pots calibrated from a simulated sweep: " + "; ".join(cal_lines))

    def joints_for(run_seed: int, pots=pots):
        if pots is not None:  # every run its own pot noise stream, the same pots and calibration
            pots.pots.reset(seed=run_seed)
            pots.reader.reset()
        return pots

    paths = []
    for i, prof in enumerate(("multisine", "3211", "chirp")):
        if (d / f"bag_{prof}").exists():
            paths.append(str(d / f"bag_{prof}"))
            continue
        rec = closed_loop(truth, Excitation(prof, channels=ALL), duration, seed=10 * seed + i, reference=TRAIN_STEPS[i],
                          vibration=vibration, joints=joints_for(10 * seed + i))
        paths.append(str(bags.write(rec, d / f"bag_{prof}", t0_ns=1_000_000_000)))
    held = d / "bag_heldout"
    if not held.exists():
        bags.write(closed_loop(truth, Excitation("doublet", channels=ALL, pulse=0.4), duration, seed=10 * seed + 7,
                               reference=HELD_OUT_STEPS, vibration=vibration, joints=joints_for(10 * seed + 7)),
                   held, t0_ns=1_000_000_000)
    twin_dir = d / "twin"
    if reuse and (twin_dir / "model.yaml").is_file() and (twin_dir / "intervals.yaml").is_file():
        return Twin(seed, truth, tv, d, twin_dir, None, float("nan"), load(), held)
    argv = [x for p in paths for x in ("--bag", p)] + ["--held-out", str(held), "--model-file", str(default_model_file()),
                                                      "--out", str(twin_dir), "--no-progress", "--max-nfev", str(max_nfev)]
    ld0 = load()
    t0 = time.perf_counter()
    _, res = cli.run(cli.parse(argv))
    return Twin(seed, truth, tv, d, twin_dir, res, time.perf_counter() - t0, ld0, held)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", "--truths", type=int, nargs="+", default=[0, 1, 2], help="truth seeds (0-4: the README's)")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--max-nfev", type=int, default=20)
    ap.add_argument("--out", default="/tmp/bench_sysid", help="bags and sysid outputs go here")
    ap.add_argument("--vibration", action="store_true", help="rotor vibration on the simulated board, as plant_node (default off)")
    ap.add_argument("--joints", type=int, choices=(0, 2, 3), default=0,
                    help="record N gimbal pots (2: pitch, roll; 3: and yaw) and fit on their attitude (default 0: the estimator's)")
    a = ap.parse_args()
    base = load_model_params()
    keys = list(P.DEFAULT_SET)
    summary = []
    verdicts = []
    for seed in a.seeds:
        tw = fit_twin(seed, Path(a.out), a.duration, a.max_nfev, a.vibration, a.joints)
        truth, tv, out, res, wall, ld0, held = tw.truth, tw.true_values, tw.twin_dir, tw.res, tw.wall_s, tw.load_before, tw.held_out
        ho = bags.load(held)
        print(f"attitude measurement: {ho.meta['attitude_source']}")
        twin = res.params(base)
        rt, rp, rtr = rms_deg(ho, twin), rms_deg(ho, base), rms_deg(ho, truth)
        rtr0 = rms_deg(ho, truth, offsets=False)  # candidate (b): ground truth scores, no offsets
        print(f"\n== truth seed {seed}: sysid on 3 x {a.duration:.0f} s bags: {wall:.1f} s end to end (fit {res.wall_s:.1f} s, "
              f"{res.iterations} batched evaluations; {ld0} before, {load()} after); residual attitude {res.rms_att_deg:.3f} deg; "
              f"report {out}/report.md")
        print(f"{'parameter':15s} {'truth':>11s} {'fitted':>11s} {'err %':>7s} {'ci95 %':>7s}  status")
        ok_all, n_off = True, 0
        for k in keys:
            err = 100 * (res.value[k] / tv[k] - 1)
            ci = 100 * res.ci95[k] / abs(res.value[k]) if k in res.ci95 else float("nan")
            st = status(res, k)
            if st == "identified":
                ok = abs(err) < 5 or (abs(res.value[k] - tv[k]) <= res.ci95[k] and ci < 10)
                ok_all &= ok
                n_off += abs(err) >= 5
                st += "  ok" if ok else "  <-- FAILS 5 % / interval"
            print(f"{k:15s} {tv[k]:+11.4g} {res.value[k]:+11.4g} {err:+7.1f} {ci:7.1f}  {st}")
        print(f"held-out run (doublets on +-8/8/30 deg steps), RMS roll/pitch/yaw deg: twin {np.round(rt, 2)}, "
              f"prior {np.round(rp, 2)}, true model {np.round(rtr, 2)}; true model without the window offsets {np.round(rtr0, 2)}")
        summary.append((seed, wall, ld0, len(identified(res)), n_off, ok_all, rt, rp, rtr, rtr0))
        verdicts.append((seed, bool(np.all(rt < GOAL_DEG)), rt))
    print("\n| truth seed | sysid wall s (3 x 60 s bags) | load before | identified | of them off > 5 % | all identified pass | "
          "held-out twin RMS deg r/p/y | prior | true model | true model, no offsets |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for seed, wall, ld0, n, n_off, ok, rt, rp, rtr, rtr0 in summary:
        f = lambda v: " / ".join(f"{x:.2f}" for x in v)  # noqa: E731
        print(f"| {seed} | {wall:.1f} | {ld0[5:]} | {n} | {n_off} | {ok} | {f(rt)} | {f(rp)} | {f(rtr)} | {f(rtr0)} |")
    print(f"uptime: {os.popen('uptime').read().strip()}")
    board = f"{'vibrating' if a.vibration else 'quiet'} board, attitude from " + \
        (f"{a.joints} gimbal pots" if a.joints else "the estimator")
    for seed, ok, rt in verdicts:
        print(f"{'PASS' if ok else 'FAIL'}: truth {seed} ({board}): twin held-out RMS roll/pitch/yaw "
              f"{' / '.join(f'{x:.2f}' for x in rt)} deg, goal < {GOAL_DEG:g} deg per axis")
    return 0 if all(ok for _, ok, _ in verdicts) else 1


if __name__ == "__main__":
    raise SystemExit(main())
