"""Benchmark family for the estimator at rest and in slow motion under calibration residuals (issue 27).

    python bench/bench_estimator_rest.py [--split report|tune|wide] [--n 10] [--classes a,b] [--cost] [--per-seed]
                                         [--baseline a205a20] [--set KEY=VALUE ...] [--calibration-scale X]

Cases from bench/estimator_family.py with the calibration residuals drawn per seed at a random
size (``calibration_scale`` U(0.3, 1.5) x the family's errors: accel scale 2 % / offset 3 counts,
gyro scale 1 % / offset 3 counts (the offset left after a bench calibration), mag scale 2 % +
cross 1 % / hard iron 3 counts): static (120 s), slow (procedure 1: rest, then +-45..90 deg moves
with holds), oscillating (the rig's oscillation), each with and without rotor vibration, plus the
family's own vibration and magnetic-disturbance classes (their draws unchanged). ``--split
tune``: seeds 0-4 (the only ones any tuning looked at); ``report``: seeds 100-109; ``wide``: seeds
100-149 (the report's ten and forty more that nothing was ever run on before session 11: a p90 of
ten seeds is their ninth-to-tenth value, so one seed decides it).

Ours runs through ``heli_estimator.batch.estimate`` as the family bench runs it (ENU, 50-sample
alignment, defaults otherwise); ahrs EKF and imufusion (with rejection) on the same samples.
Every comparison gives both sides the same information about the earth field (issue 27, fair
benchmark), in two variants:
- **field learnt** (the target, in the exit code): nobody is handed the field direction. Ours
  (defaults) learns it in its alignment window; "ahrs EKF (field from alignment)" gets the field
  direction the same first 50 samples show (dip of the mean field against the mean accelerometer,
  declination 0: ``bench_estimator_family.alignment_field``); imufusion needs none.
- **field given** (reported): "ahrs EKF" is handed the true field direction, and so is the row
  "ours, field dip given" (``eskf.mag_dip`` = the case's inclination, ``eskf.mag_dip_std`` 0.01 rad,
  ``eskf.mag_dip_from_window`` false, ``eskf.mag_dip_norm_scale`` 0: a second vertical reference; the
  heading reference is north in both).
Errors (deg, total rotation angle) from 1 s on, pooled over the class's seeds: median, p90, RMS.
``--baseline REV``: ours at that git revision too (its src/heli_estimator exported by ``git
archive`` and run in a subprocess on the same cases). PASS/FAIL lines for issue 27's targets; exit
1 on a miss:
- static and slow classes (with and without vibration), field learnt: ours median and p90 <= ahrs
  EKF's (field from alignment); the field-given pair is printed the same way, not in the exit code;
- vibration and magnetic disturbance: ours RMS, median, p90 <= the baseline's (+0.5 % rounding);
- ``--cost``: CPU time per update ours (with the ``--set`` overrides) / ahrs EKF <= 1/3 (interleaved, best of 7,
  first seed).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import estimator_family as fam  # noqa: E402
import estimator_scenarios as sc  # noqa: E402
from bench_estimator_family import EKF_LEARNT, OURS_BASE, _value, cached_peer, cpu_cost  # noqa: E402

from heli_estimator.batch import estimate  # noqa: E402

# class -> (family class, force): the residual size is drawn per seed in make_case
CLASSES: dict[str, tuple[str, dict[str, Any]]] = {
    "static": ("static", {}),
    "static+vibration": ("static", {"vibration_on": True}),
    "slow": ("procedure1", {}),
    "slow+vibration": ("procedure1", {"vibration_on": True}),
    "oscillation": ("oscillation", {}),
    "oscillation+vibration": ("oscillation", {"vibration_on": True}),
    "vibration": ("vibration", None),  # the family's class as it is (issue 14's cases)
    "mag_disturbance": ("mag_disturbance", None),
}
REST_CLASSES = ("static", "static+vibration", "slow", "slow+vibration")  # median / p90 vs ahrs EKF
KEEP_CLASSES = ("vibration", "mag_disturbance")  # no worse than the baseline
PEERS = ("ahrs EKF", EKF_LEARNT, "imufusion (rejection)")
SEEDS = {"tune": list(range(0, 5)), "report": list(range(100, 110)), "wide": list(range(100, 150))}
TOL = 1.005
DIP_STD = 0.01  # rad, eskf.mag_dip_std of the "field dip given" row (tuning seeds: 0.005 / 0.01 / 0.02)
DIP_ROW = "ours, field dip given"
# (ours, the peer with the same information, in the exit code): field learnt, field given
FAIR = (("ours", EKF_LEARNT, True), (DIP_ROW, "ahrs EKF", False))


def dip_overrides(c: fam.Case) -> dict[str, Any]:
    """Our settings with the field's inclination known, as ahrs EKF is given the field direction."""
    return {"eskf.mag_dip": -math.asin(c.m_enu[2] / np.linalg.norm(c.m_enu)), "eskf.mag_dip_std": DIP_STD,
            "eskf.mag_dip_from_window": False, "eskf.mag_dip_norm_scale": 0.0}


def make_case(name: str, seed: int, calibration_scale: float | None = None) -> fam.Case:
    """The case of class ``name`` for ``seed``: residuals at a size drawn per seed, or at
    ``calibration_scale`` x the family's (0: exact calibration; the family's own draws for the
    vibration and disturbance classes either way)."""
    cls, force = CLASSES[name]
    if force is None:
        c = fam.make(cls, seed)
        c.cls = f"rest-{name}"  # (the peer cache's key: not the family bench's cases)
        return c
    k = float(np.random.default_rng([seed, 27, list(CLASSES).index(name)]).uniform(0.3, 1.5))
    fixed = calibration_scale is not None
    if fixed:
        k = float(calibration_scale)
    c = fam.make(cls, seed, {**force, "calibration_scale": k})
    c.conditions["calibration x"] = round(k, 2)
    c.cls = f"rest-{name}" + (f"-cal{k:g}" if fixed else "")  # (the peer cache's key)
    return c


def errors_deg(c: fam.Case, q: np.ndarray) -> np.ndarray:
    k = c.t >= c.score_from
    return np.degrees(sc.errors(q[k], c.q_true[k])["total"])


def run_ours(classes: list[str], seeds: list[int], overrides: dict[str, Any],
             calibration_scale: float | None = None) -> dict[str, list[np.ndarray]]:
    out: dict[str, list[np.ndarray]] = {}
    for name in classes:
        for s in seeds:
            c = make_case(name, s, calibration_scale)
            q, _ = estimate(c.t, c.gyro, c.accel, c.mag, config={**OURS_BASE, **overrides})
            out.setdefault(name, []).append(errors_deg(c, q))
    return out


def summary(errs: list[np.ndarray]) -> dict[str, float]:
    e = np.concatenate(errs)
    return {"median": float(np.median(e)), "p90": float(np.percentile(e, 90)), "rms": float(np.sqrt(np.mean(e**2)))}


def baseline(rev: str, classes: list[str], seeds: list[int]) -> dict[str, dict[str, float]]:
    """Ours at git revision ``rev`` (its heli_estimator) on the same cases, in a subprocess."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with tempfile.TemporaryDirectory() as tmp:
        arch = subprocess.run(["git", "-C", root, "archive", rev, "src/heli_estimator"], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=arch, check=True)
        out = os.path.join(tmp, "baseline.json")
        env = dict(os.environ)
        env["PYTHONPATH"] = os.path.join(tmp, "src", "heli_estimator") + os.pathsep + env.get("PYTHONPATH", "")
        subprocess.run([sys.executable, os.path.abspath(__file__), "--dump-ours", out, "--classes", ",".join(classes),
                        "--seeds", ",".join(map(str, seeds))], check=True, env=env)
        with open(out) as f:
            return json.load(f)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=tuple(SEEDS), default="report")
    ap.add_argument("--n", type=int, default=0, help="first n seeds of the split (0: all)")
    ap.add_argument("--seeds", default="", help=argparse.SUPPRESS)
    ap.add_argument("--classes", default=",".join(CLASSES))
    ap.add_argument("--cost", action="store_true", help="CPU time per update, ours vs ahrs EKF, interleaved (first seed)")
    ap.add_argument("--per-seed", action="store_true")
    ap.add_argument("--baseline", default="a205a20", help="git revision of the 'no worse than' rows ('' = none)")
    ap.add_argument("--cache", default="/tmp/heli_estimator_family_cache", help="peer output cache dir ('' = none)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="our config overrides (YAML values)")
    ap.add_argument("--calibration-scale", type=float, default=None, metavar="X",
                    help="residuals at X x the family's instead of the per-seed draw (0: exact calibration)")
    ap.add_argument("--dump-ours", default="", help=argparse.SUPPRESS)
    args = ap.parse_args()
    classes = args.classes.split(",")
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else SEEDS[args.split][: args.n or None]
    over = {kv.split("=", 1)[0]: _value(kv.split("=", 1)[1]) for kv in args.set}
    if args.dump_ours:  # the baseline's subprocess
        res = {k: summary(v) for k, v in run_ours(classes, seeds, over, args.calibration_scale).items()}
        with open(args.dump_ours, "w") as f:
            json.dump(res, f)
        return 0
    base = baseline(args.baseline, [c for c in classes if c in KEEP_CLASSES], seeds) if args.baseline else {}
    print(f"split {args.split}: seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} per class); ours {over or 'defaults'}"
          + ("" if args.calibration_scale is None else f"; calibration residuals x {args.calibration_scale:g}"))
    print("| class | filter | median deg | p90 deg | RMS deg |")
    print("|---|---|---:|---:|---:|")
    res: dict[str, dict[str, dict[str, float]]] = {}
    cpu: dict[str, tuple[float, float]] = {}
    for name in classes:
        errs: dict[str, list[np.ndarray]] = {"ours": [], DIP_ROW: [], **{p: [] for p in PEERS}}
        for i, s in enumerate(seeds):
            c = make_case(name, s, args.calibration_scale)
            q, _ = estimate(c.t, c.gyro, c.accel, c.mag, config={**OURS_BASE, **over})
            errs["ours"].append(errors_deg(c, q))
            q, _ = estimate(c.t, c.gyro, c.accel, c.mag, config={**OURS_BASE, **dip_overrides(c), **over})
            errs[DIP_ROW].append(errors_deg(c, q))
            for p in PEERS:
                errs[p].append(errors_deg(c, cached_peer(p, c, args.cache or None)[0]))
            if i == 0 and args.cost:
                cpu[name] = cpu_cost(c, overrides=over)
            if args.per_seed:
                print(f"  {name} seed {s}: " + " | ".join(f"{k} {np.sqrt(np.mean(v[-1] ** 2)):.2f}" for k, v in errs.items())
                      + f"\n      {c.conditions}", flush=True)
        res[name] = {k: summary(v) for k, v in errs.items()}
        if name in base:
            res[name][f"ours at {args.baseline}"] = base[name]
        for k, r in res[name].items():
            print(f"| {name} | {k} | {r['median']:.3f} | {r['p90']:.3f} | {r['rms']:.3f} |", flush=True)
    ok = True
    print()
    for name in classes:
        r = res[name]
        if name in REST_CLASSES:
            for row, peer, target in FAIR:  # each pair with the same field information
                o, e = r[row], r[peer]
                good = o["median"] <= e["median"] and o["p90"] <= e["p90"]
                if target:
                    ok &= good
                print(f"{'PASS' if good else 'FAIL'} {name}: {row} median / p90 {o['median']:.3f} / "
                      f"{o['p90']:.3f} <= {peer} {e['median']:.3f} / {e['p90']:.3f}"
                      + ("" if target else " (field given: info, not in the exit code)"))
        if name in base:
            b = base[name]
            good = all(r["ours"][k] <= b[k] * TOL for k in ("median", "p90", "rms"))
            ok &= good
            print(f"{'PASS' if good else 'FAIL'} {name}: ours median / p90 / RMS {r['ours']['median']:.3f} / "
                  f"{r['ours']['p90']:.3f} / {r['ours']['rms']:.3f} <= {args.baseline} {b['median']:.3f} / {b['p90']:.3f} / "
                  f"{b['rms']:.3f} (+0.5 %)")
    for name, (o, e) in cpu.items():
        good = o / e <= 1.0 / 3.0
        ok &= good
        print(f"{'PASS' if good else 'FAIL'} cost {name}: CPU us per update ours / ahrs EKF {o:.1f} / {e:.1f} = {o / e:.2f}"
              " <= 0.33")
    print(f"load: {os.getloadavg()[0]:.2f} (1 min)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
