"""Parameter sweeps of our estimator on the TUNING seeds of the benchmark family (never the held-out ones).

    python bench/tune_estimator_family.py --n 8 --sweep accel_adapt_tau=0.5,1,2 [--sweep ...] [--base KEY=VALUE ...]

Each sweep varies one config field around the defaults (+ ``--base``), through
``heli_estimator.batch.estimate`` as bench_estimator_family.py runs it, and prints the
pooled RMS error (deg) per condition class and their mean. Only ``split_seeds("tune")``.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import estimator_family as fam  # noqa: E402
from bench_estimator_family import OURS_BASE, _value, sq_errors  # noqa: E402

from heli_estimator.batch import estimate  # noqa: E402


def evaluate(cases: list[fam.Case], cfg: dict[str, Any]) -> dict[str, float]:
    """Pooled RMS (deg) per class of ``cfg`` over ``cases``."""
    acc: dict[str, list[np.ndarray]] = {}
    for c in cases:
        q, _ = estimate(c.t, c.gyro, c.accel, c.mag, config={**OURS_BASE, **cfg})
        acc.setdefault(c.cls, []).append(sq_errors(c, q)["total"])
    return {k: float(np.sqrt(np.mean(np.concatenate(v)))) for k, v in acc.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=8, help="tuning seeds per class")
    ap.add_argument("--classes", default=",".join(fam.CLASSES))
    ap.add_argument("--base", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...")
    args = ap.parse_args()
    base = {kv.split("=", 1)[0]: _value(kv.split("=", 1)[1]) for kv in args.base}
    cases = [fam.make(cls, s) for cls in args.classes.split(",") for s in fam.split_seeds("tune", args.n)]
    classes = args.classes.split(",")
    print("| config | " + " | ".join(classes) + " | mean |")
    print("|---|" + "---:|" * (len(classes) + 1))

    def row(label: str, cfg: dict[str, Any]) -> None:
        r = evaluate(cases, cfg)
        print(f"| {label} | " + " | ".join(f"{r[k]:.3f}" for k in classes) + f" | {np.mean([r[k] for k in classes]):.3f} |", flush=True)

    row("base " + " ".join(args.base), base)
    for sw in args.sweep:
        key, vals = sw.split("=", 1)
        for v in vals.split(","):
            row(f"{key}={v}", {**base, key: _value(v)})


if __name__ == "__main__":
    main()
