"""Where the eskf's update time goes: CPU us per sample of Estimator.step and of its parts.

One held-out family case (default: oscillation, seed 10000), the estimator run up to the end
of its alignment window, then the rest of the case timed from copies of that state: the whole
``Estimator.step`` (what cekf_node and the batch API call), ``ESKF.predict`` + ``ESKF.correct``
alone, ``predict`` alone and the 4x4 output covariance. Best of ``--repeat`` rounds each.

    python bench/bench_estimator_cost.py [--cls oscillation] [--seed 10000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import estimator_family as fam  # noqa: E402
from bench_estimator_family import OURS_BASE  # noqa: E402

from heli_estimator.registry import make_estimator  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cls", default="oscillation", choices=fam.CLASSES)
    ap.add_argument("--seed", type=int, default=fam.HELDOUT_BASE)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    c = fam.make(args.cls, args.seed)
    t, g, a, m = c.t.tolist(), c.gyro.tolist(), c.accel.tolist(), c.mag.tolist()
    est = make_estimator(dict(OURS_BASE))
    k0 = 0
    while not est.aligned:
        est.step(t[k0], g[k0], a[k0], m[k0])
        k0 += 1
    n = len(t) - k0
    dts = [t[k] - t[k - 1] for k in range(k0, len(t))]
    cfg = est.config
    gate = cfg.mag_chi2 if cfg.gates else 0.0
    clock = time.process_time_ns
    best: dict[str, float] = {}

    def keep(name: str, t0: int) -> None:
        best[name] = min(best.get(name, float("inf")), (clock() - t0) / n / 1000.0)

    for _ in range(args.repeat):
        e = copy.deepcopy(est)
        t0 = clock()
        for k in range(k0, len(t)):
            e.step(t[k], g[k], a[k], m[k])
        keep("Estimator.step", t0)
        f = copy.deepcopy(est).eskf
        t0 = clock()
        for k in range(k0, len(t)):
            dt = dts[k - k0]
            f.predict(g[k], dt)
            f.correct(a[k], m[k], dt, gate, True)
        keep("ESKF.predict + correct", t0)
        f = copy.deepcopy(est).eskf
        t0 = clock()
        for k in range(k0, len(t)):
            f.predict(g[k], dts[k - k0])
        keep("ESKF.predict", t0)
        t0 = clock()
        for _k in range(n):
            f.quaternion_covariance()
        keep("4x4 output covariance", t0)
    print(f"{args.cls} seed {args.seed}: {n} samples after the alignment window, CPU us per sample (best of {args.repeat})")
    for name, us in best.items():
        print(f"  {name:24s} {us:6.2f}")
    print(f"  {'correct (difference)':24s} {best['ESKF.predict + correct'] - best['ESKF.predict']:6.2f}")
    rest = best["Estimator.step"] - best["ESKF.predict + correct"] - best["4x4 output covariance"]
    print(f"  {'checks and bookkeeping':24s} {rest:6.2f}")


if __name__ == "__main__":
    main()
