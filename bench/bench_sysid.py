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

    python bench/bench_sysid.py [--seeds 0 1 2] [--duration 60] [--out /tmp/bench_sysid] [--vibration]

``--vibration``: the rotor's vibration on the simulated board, as plant_node has it (1P/2P tones,
broadband; the CEKF's attitude then carries 0.3-0.7 deg biases): see the README for what it does.
"""

from __future__ import annotations

import argparse
import os
import time
from functools import partial
from pathlib import Path

import numpy as np

from heli_controller.excitation import Excitation
from heli_model_sim.model import load_model_params
from heli_model_sim.model_params import default_model_file
from heli_sysid import bags, cli
from heli_sysid import parameters as P
from heli_sysid.predict import rms_deg
from heli_sysid.recording import closed_loop, steps
from heli_sysid.report import identified, status

ALL = ("collective", "lateral", "longitudinal", "pedal")
TRAIN_STEPS = [partial(steps, amp_deg=(10.0, 10.0, 20.0), dwell=5.0, start=4.0 + i) for i in range(3)]
HELD_OUT_STEPS = partial(steps, amp_deg=(8.0, 8.0, 30.0), dwell=4.0, start=5.0)


def load() -> str:
    """The machine's load averages (1, 5, 15 min), for beside every time."""
    return "load " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--max-nfev", type=int, default=20)
    ap.add_argument("--out", default="/tmp/bench_sysid", help="bags and sysid outputs go here")
    ap.add_argument("--vibration", action="store_true", help="rotor vibration on the simulated board, as plant_node (default off)")
    a = ap.parse_args()
    base = load_model_params()
    keys = list(P.DEFAULT_SET)
    summary = []
    for seed in a.seeds:
        rng = np.random.default_rng(100 + seed)
        tv = {k: P.value_of(base, k) * rng.uniform(0.7, 1.3) for k in keys}
        truth = P.with_values(base, tv)
        d = Path(a.out) / f"seed{seed}"
        d.mkdir(parents=True, exist_ok=True)
        paths = []
        for i, prof in enumerate(("multisine", "3211", "chirp")):
            rec = closed_loop(truth, Excitation(prof, channels=ALL), a.duration, seed=10 * seed + i, reference=TRAIN_STEPS[i],
                              vibration=a.vibration)
            paths.append(str(bags.write(rec, d / f"bag_{prof}", t0_ns=1_000_000_000)) if not (d / f"bag_{prof}").exists()
                         else str(d / f"bag_{prof}"))
        held = d / "bag_heldout"
        if not held.exists():
            bags.write(closed_loop(truth, Excitation("doublet", channels=ALL, pulse=0.4), a.duration, seed=10 * seed + 7,
                                   reference=HELD_OUT_STEPS, vibration=a.vibration), held, t0_ns=1_000_000_000)
        argv = [x for p in paths for x in ("--bag", p)] + ["--held-out", str(held), "--model-file", str(default_model_file()),
                                                          "--out", str(d / "twin"), "--no-progress", "--max-nfev", str(a.max_nfev)]
        ld0 = load()
        t0 = time.perf_counter()
        out, res = cli.run(cli.parse(argv))
        wall = time.perf_counter() - t0
        ho = bags.load(held)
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
    print("\n| truth seed | sysid wall s (3 x 60 s bags) | load before | identified | of them off > 5 % | all identified pass | "
          "held-out twin RMS deg r/p/y | prior | true model | true model, no offsets |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for seed, wall, ld0, n, n_off, ok, rt, rp, rtr, rtr0 in summary:
        f = lambda v: " / ".join(f"{x:.2f}" for x in v)  # noqa: E731
        print(f"| {seed} | {wall:.1f} | {ld0[5:]} | {n} | {n_off} | {ok} | {f(rt)} | {f(rp)} | {f(rtr)} | {f(rtr0)} |")
    print(f"uptime: {os.popen('uptime').read().strip()}")


if __name__ == "__main__":
    main()
