"""Validation of sysid on simulated data (issue 16): perturbed truths, fit from the nominal file.

For each seed: "true" parameters = belt_cpx.yaml with every candidate of the default set
multiplied by U(0.7, 1.3); three 60 s closed-loop runs on the plant core with the simulated
SEN-10724 noise, the CEKF and the tuned PIDs (heli_sysid.recording.closed_loop) with
multisine / 3211 / chirp excitation on all four inputs; fit from belt_cpx.yaml (timed); then a
held-out run (doublets, another noise seed) predicted over 2 s open-loop windows by the twin,
the prior and the truth. Prints per parameter: status, error vs truth, 95 % interval.

    python bench/bench_sysid.py [--seeds 0 1 2] [--duration 60]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from heli_controller.excitation import Excitation
from heli_model_sim.model import load_model_params
from heli_sysid import parameters as P
from heli_sysid.fit import fit
from heli_sysid.predict import rms_deg
from heli_sysid.recording import closed_loop
from heli_sysid.report import identified, status

ALL = ("collective", "lateral", "longitudinal", "pedal")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--max-nfev", type=int, default=30)
    a = ap.parse_args()
    base = load_model_params()
    keys = list(P.DEFAULT_SET)
    summary = []
    for seed in a.seeds:
        rng = np.random.default_rng(100 + seed)
        tv = {k: P.value_of(base, k) * rng.uniform(0.7, 1.3) for k in keys}
        truth = P.with_values(base, tv)
        recs = [closed_loop(truth, Excitation(p, channels=ALL), a.duration, seed=10 * seed + i) for i, p in
                enumerate(("multisine", "3211", "chirp"))]
        t0 = time.perf_counter()
        res = fit(base, recs, keys, max_nfev=a.max_nfev)
        wall = time.perf_counter() - t0
        held_out = closed_loop(truth, Excitation("doublet", channels=ALL, pulse=0.4), a.duration, seed=10 * seed + 7)
        twin = res.params(base)
        rt, rp, rtr = rms_deg(held_out, twin), rms_deg(held_out, base), rms_deg(held_out, truth)
        print(f"\n== truth seed {seed}: fit of 3 x {a.duration:.0f} s in {wall:.1f} s wall, {res.iterations} evaluations, "
              f"residual attitude {res.rms_att_deg:.3f} deg")
        print(f"{'parameter':15s} {'truth':>11s} {'fitted':>11s} {'err %':>7s} {'ci95 %':>7s}  status")
        ok_all = True
        for k in keys:
            err = 100 * (res.value[k] / tv[k] - 1)
            ci = 100 * res.ci95[k] / abs(res.value[k]) if k in res.ci95 else float("nan")
            st = status(res, k)
            if st == "identified":
                ok = abs(err) < 5 or (abs(res.value[k] - tv[k]) <= res.ci95[k] and ci < 10)
                ok_all &= ok
                st += "" if ok else "  <-- FAILS 5 % / interval"
            print(f"{k:15s} {tv[k]:+11.4g} {res.value[k]:+11.4g} {err:+7.1f} {ci:7.1f}  {st}")
        print(f"held-out doublet run, 2 s windows, RMS roll/pitch/yaw deg: twin {np.round(rt, 2)}, prior {np.round(rp, 2)}, "
              f"truth model {np.round(rtr, 2)}")
        summary.append((seed, wall, len(identified(res)), ok_all, rt, rp))
    print("\n| seed | fit wall s (3 runs) | identified | all identified within 5 % or CI<10 % | twin RMS deg r/p/y | prior RMS deg r/p/y |")
    print("|---|---|---|---|---|---|")
    for seed, wall, n, ok, rt, rp in summary:
        print(f"| {seed} | {wall:.1f} | {n} | {ok} | {' / '.join(f'{x:.2f}' for x in rt)} | {' / '.join(f'{x:.2f}' for x in rp)} |")


if __name__ == "__main__":
    main()
