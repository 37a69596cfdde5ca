"""Estimator benchmark family: ours (through heli_estimator.batch.estimate) vs ahrs / imufusion.

    python bench/bench_estimator_family.py --split heldout [--n 20] [--classes a,b] [--ablation] [--per-seed]

Cases from bench/estimator_family.py: every seed draws its own conditions; ``--split tune``
(seeds 0..n-1) is the only set any tuning looked at, ``--split heldout`` (seeds
10000..10000+n-1) is the report. Ours runs as the issue's independent benchmark runs it:
``batch.estimate(t, gyro, accel, mag, config={"reference_frame": "enu", "alignment_samples": 50})``
(the YAML defaults otherwise). Errors (deg) in ENU from 1 s on, pooled over all scored
samples of all seeds of a class (RMS), plus the median and worst per-seed RMS. us =
median wall time per update on the class's first seed (ours: a timed step loop, same
numbers as the batch call; peers: their own runs), this machine, this run. Peer outputs
(not their costs) are cached (``--cache``, keyed by class, seed and the family files' hash).
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import estimator_family as fam  # noqa: E402
import estimator_peers as peers  # noqa: E402
import estimator_scenarios as sc  # noqa: E402

from heli_estimator.batch import estimate  # noqa: E402
from heli_estimator.registry import make_estimator  # noqa: E402

PEERS = ("ahrs EKF", "ahrs Madgwick", "ahrs Mahony", "imufusion (rejection)", "imufusion (default)")
OURS_BASE = {"reference_frame": "enu", "alignment_samples": fam.ALIGN_SAMPLES}


def ours_rows(ablation: bool) -> list[tuple[str, Callable[[fam.Case], dict[str, Any]]]]:
    """(label, case -> config overrides) of our filter's rows."""
    rows: list[tuple[str, Callable[[fam.Case], dict[str, Any]]]] = [("ours (default)", lambda c: {})]
    if ablation:
        rows += [
            ("ours, r known (imu_position)", lambda c: {"eskf.imu_position": c.imu_position.tolist()}),
            ("- lever-arm compensation", lambda c: {"eskf.lever_arm_compensation": False}),
            ("- lever-arm states (r = 0 fixed)", lambda c: {"eskf.lever_arm_std": 0.0}),
            ("- w' x r term", lambda c: {"eskf.lever_arm_wdot": False}),
            ("- gyro-delay state (5 ms fixed)", lambda c: {"eskf.gyro_delay_std": 0.0}),
            ("- adaptive accel noise", lambda c: {"eskf.accel_adapt_tau": 0.0}),
            ("- chi-square gates", lambda c: {"eskf.accel_chi2": 0.0, "eskf.mag_chi2": 0.0}),
            ("- field norm/dip gates", lambda c: {"eskf.mag_norm_gate": 10.0, "eskf.mag_dip_gate": 3.0}),
            ("- all gates", lambda c: {"eskf.gates": False}),
            ("- bias states (alignment bias)", lambda c: {"eskf.gyro_bias_online": False}),
            ("- rate-proportional gyro noise", lambda c: {"eskf.gyro_scale_std": 0.0}),
            ("mag as a vector (tilt too)", lambda c: {"eskf.mag_update": "vector"}),
            ("+ gyro scale states", lambda c: {"eskf.gyro_scale_state_std": 0.01}),
            ("CEKF (mode cekf, as on main 5c779a6)", lambda c: {"estimator.type": "cekf"}),
        ]
    return rows


EKF_LEARNT = "ahrs EKF (field from alignment)"  # the field direction measured as ours measures it, not handed in


def alignment_field(c: fam.Case, n: int = fam.ALIGN_SAMPLES) -> np.ndarray:
    """The earth field's direction in ENU as the first ``n`` samples show it (the dip of the mean field
    against the mean accelerometer vertical, declination 0): what our alignment window learns."""
    up = np.nanmean(c.accel[:n], axis=0)
    m = np.nanmean(c.mag[:n], axis=0)
    sd = -float(np.dot(up, m)) / float(np.linalg.norm(up) * np.linalg.norm(m))
    dip = math.asin(min(max(sd, -1.0), 1.0))
    return np.array([0.0, math.cos(dip), -math.sin(dip)]) * float(np.linalg.norm(m))


def run_peer(name: str, c: fam.Case) -> tuple[np.ndarray, np.ndarray]:
    if name == "ahrs EKF":
        return peers.run_ahrs_ekf(fam.DT, c.gyro, c.accel, c.mag, c.m_enu)
    if name == EKF_LEARNT:
        return peers.run_ahrs_ekf(fam.DT, c.gyro, c.accel, c.mag, alignment_field(c))
    if name == "ahrs Madgwick":
        return peers.run_madgwick(fam.DT, c.gyro, c.accel, c.mag)
    if name == "ahrs Mahony":
        return peers.run_mahony(fam.DT, c.gyro, c.accel, c.mag)
    return peers.run_imufusion(fam.DT, c.gyro, c.accel, c.mag, tuned=(name == "imufusion (rejection)"))


def _family_hash() -> str:
    files = [fam.__file__, peers.__file__]
    h = hashlib.sha1()
    for p in files:
        with open(p, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:12]


def cached_peer(name: str, c: fam.Case, cache: str | None) -> tuple[np.ndarray, float]:
    """Peer quaternions (N, 4) and median us/update, from the cache if there."""
    path = None
    if cache:
        os.makedirs(cache, exist_ok=True)
        path = os.path.join(cache, f"{_family_hash()}_{c.cls}_{c.seed}_{name.replace(' ', '_').replace('(', '').replace(')', '')}.npz")
        if os.path.exists(path):
            d = np.load(path)
            return d["q"], float(d["us"])
    q, cost = run_peer(name, c)
    us = float(np.median(cost[c.t >= c.score_from]))
    if path:
        np.savez(path, q=q, us=us)
    return q, us


def run_ours(c: fam.Case, overrides: Mapping[str, Any]) -> np.ndarray:
    q, _ = estimate(c.t, c.gyro, c.accel, c.mag, config={**OURS_BASE, **overrides})
    return q


def time_ours(c: fam.Case, overrides: Mapping[str, Any]) -> tuple[float, np.ndarray]:
    """Median us per Estimator.step (the update the batch API and the node call: q and P)."""
    est = make_estimator({**OURS_BASE, **overrides})
    t, g, a, m = c.t.tolist(), c.gyro.tolist(), c.accel.tolist(), c.mag.tolist()
    out = np.empty((len(t), 4))
    cost = np.empty(len(t))
    for k in range(len(t)):
        t0 = time.perf_counter_ns()
        out[k] = est.step(t[k], g[k], a[k], m[k])[0]
        cost[k] = time.perf_counter_ns() - t0
    return float(np.median(cost[c.t >= c.score_from])) / 1000.0, out


def cpu_cost(c: fam.Case, repeats: int = 7, overrides: dict[str, Any] | None = None) -> tuple[float, float]:
    """CPU time per update (us) of ours (Estimator.step, with ``overrides``) and of ahrs EKF on ``c``, interleaved,
    best of ``repeats`` each: the cost ratio in one process, less sensitive to other load than wall time."""
    t, g, a, m = c.t.tolist(), c.gyro.tolist(), c.accel.tolist(), c.mag.tolist()
    ours, ekf = [], []
    for _ in range(repeats):
        est = make_estimator({**OURS_BASE, **(overrides or {})})
        t0 = time.process_time_ns()
        for k in range(len(t)):
            est.step(t[k], g[k], a[k], m[k])
        ours.append((time.process_time_ns() - t0) / len(t) / 1000.0)
        t0 = time.process_time_ns()
        peers.run_ahrs_ekf(fam.DT, c.gyro, c.accel, c.mag, c.m_enu)
        ekf.append((time.process_time_ns() - t0) / len(t) / 1000.0)
    return min(ours), min(ekf)


def sq_errors(c: fam.Case, q: np.ndarray) -> dict[str, np.ndarray]:
    k = c.t >= c.score_from
    return {key: np.degrees(v) ** 2 for key, v in sc.errors(q[k], c.q_true[k]).items()}


def _value(text: str) -> Any:
    """A YAML value; numbers like 3e-5 (YAML 1.1 strings) as floats."""
    import yaml

    v = yaml.safe_load(text)
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    return v


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=("tune", "heldout", "issue"), default="heldout",
                    help="issue: the five scenarios of issue 14's table rebuilt from their description (seeds 0..n-1; report only)")
    ap.add_argument("--n", type=int, default=20, help="seeds per class")
    ap.add_argument("--classes", default=",".join(fam.CLASSES))
    ap.add_argument("--ablation", action="store_true", help="also the rows without each new part")
    ap.add_argument("--per-seed", action="store_true", help="print every seed's RMS and conditions")
    ap.add_argument("--no-peers", action="store_true", help="ours only (tuning runs)")
    ap.add_argument("--cost", action="store_true", help="also CPU time per update, ours vs ahrs EKF, interleaved (first seed)")
    ap.add_argument("--cache", default="/tmp/heli_estimator_family_cache", help="peer output cache dir ('' = none)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="extra ours row with these config overrides (YAML values), e.g. --set lever_arm_std=0.05")
    args = ap.parse_args()
    seeds = fam.split_seeds(args.split, args.n) if args.split != "issue" else list(range(args.n))
    make = fam.make if args.split != "issue" else fam.make_issue
    rows = ours_rows(args.ablation)
    if args.set:

        extra = {kv.split("=", 1)[0]: _value(kv.split("=", 1)[1]) for kv in args.set}
        rows.append(("ours " + " ".join(args.set), lambda c, extra=extra: dict(extra)))
    labels = [r[0] for r in rows] + ([] if args.no_peers else list(PEERS))
    print(f"split {args.split}: seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} per class)")
    print("| class | filter | RMS | tilt RMS | yaw RMS | median seed RMS | worst seed RMS | us/update |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    summary: dict[str, dict[str, dict[str, float]]] = {}
    cpu: dict[str, tuple[float, float]] = {}
    for cls in args.classes.split(","):
        acc: dict[str, dict[str, list[np.ndarray]]] = {lab: {"total": [], "rp": [], "yaw": []} for lab in labels}
        seed_rms: dict[str, list[float]] = {lab: [] for lab in labels}
        us: dict[str, list[float]] = {lab: [] for lab in labels}
        for i, seed in enumerate(seeds):
            c = make(cls, seed)
            results: dict[str, np.ndarray] = {}
            for lab, over in rows:
                ov = over(c)
                if i == 0:
                    u, q_t = time_ours(c, ov)
                    us[lab].append(u)
                q = run_ours(c, ov)
                if i == 0:
                    assert np.array_equal(q, q_t), "batch.estimate differs from the step loop"
                results[lab] = q
            if i == 0 and args.cost:
                cpu[cls] = cpu_cost(c)
            if not args.no_peers:
                for p in PEERS:
                    q, u = cached_peer(p, c, args.cache or None)
                    results[p] = q
                    if i == 0:  # cost measured in this run, beside ours (never from the cache)
                        _, cost = run_peer(p, c)
                        us[p].append(float(np.median(cost[c.t >= c.score_from])))
            line = []
            for lab, q in results.items():
                e = sq_errors(c, q)
                for key in e:
                    acc[lab][key].append(e[key])
                seed_rms[lab].append(float(np.sqrt(np.mean(e["total"]))))
                line.append(f"{lab} {seed_rms[lab][-1]:.2f}")
            if args.per_seed:
                print(f"  {cls} seed {seed}: " + " | ".join(line) + f"\n      {c.conditions}", flush=True)
        summary[cls] = {}
        for lab in labels:
            r = {key: float(np.sqrt(np.mean(np.concatenate(v)))) for key, v in acc[lab].items()}
            r["median"] = float(np.median(seed_rms[lab]))
            r["worst"] = float(np.max(seed_rms[lab]))
            r["us"] = float(np.median(us[lab])) if us[lab] else float("nan")
            summary[cls][lab] = r
            print(f"| {cls} | {lab} | {r['total']:.2f} | {r['rp']:.2f} | {r['yaw']:.2f} | {r['median']:.2f} | {r['worst']:.2f} | "
                  f"{r['us']:.1f} |", flush=True)
    if args.no_peers:
        return
    if args.ablation:
        print("\nablation (pooled RMS deg; each row = the default without / with one part):")
        classes = list(summary)
        print("| variant | " + " | ".join(classes) + " |")
        print("|---|" + "---:|" * len(classes))
        for lab, _ in rows:
            print(f"| {lab} | " + " | ".join(f"{summary[c][lab]['total']:.2f}" for c in classes) + " |")
    print("\nours (default) vs the best peer per class (pooled RMS deg), cost ratio to ahrs EKF (wall: medians timed at"
          " different moments, moved by other load; --cost: CPU time interleaved in this process, the figure to quote):")
    for cls, rs in summary.items():
        best = min(PEERS, key=lambda p: rs[p]["total"])
        o = rs["ours (default)"]
        ok = "ok" if o["total"] <= rs[best]["total"] else "WORSE"
        cpu_s = f" | CPU us ours/EKF {cpu[cls][0]:.1f}/{cpu[cls][1]:.1f} = {cpu[cls][0] / cpu[cls][1]:.2f}" if cls in cpu else ""
        print(f"  {cls:16s} ours {o['total']:.3f} | best peer {best} {rs[best]['total']:.3f} | {ok} | "
              f"wall us ours/EKF {o['us']:.1f}/{rs['ahrs EKF']['us']:.1f} = {o['us'] / rs['ahrs EKF']['us']:.2f}{cpu_s}")


if __name__ == "__main__":
    main()
