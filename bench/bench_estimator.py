"""Estimator benchmark, five fixed scenarios: ours (eskf), CEKF (tuned, thesis), gyro-only, TRIAD-only vs ahrs / imufusion.

    python bench/bench_estimator.py [--ablation] [--scenarios a,b]

Same deterministic synthetic SEN-10724 samples for every filter (bench/estimator_scenarios.py).
Errors (deg) scored after the 20 s alignment window: total = quaternion angle, rp =
tilt (angle between true and estimated vertical), yaw = rotation about the vertical.
Rows in the rig frame are scored against the truth relative to the initial attitude;
ENU rows (ours/CEKF enu and every peer) against the ENU truth. us = median wall time of
one update call (after alignment), this machine, this run. The randomised family with
held-out seeds is bench/bench_estimator_family.py.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import estimator_peers as peers  # noqa: E402
import estimator_scenarios as sc  # noqa: E402

from heli_estimator.registry import load_profile, make_estimator  # noqa: E402

CONFIG_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src", "heli_estimator", "config")


def run_ours(s: sc.Scenario, cfg: dict[str, object]) -> tuple[np.ndarray, np.ndarray]:
    """Our estimator (any estimator.type) through Estimator.step, timed per update (step returns q and P)."""
    est = make_estimator(cfg)
    n = len(s.t)
    out = np.empty((n, 4))
    cost = np.empty(n)
    t, g, a, m = s.t.tolist(), s.gyro.tolist(), s.accel.tolist(), s.mag.tolist()
    for k in range(n):
        t0 = time.perf_counter_ns()
        out[k] = est.step(t[k], g[k], a[k], m[k])[0]
        cost[k] = time.perf_counter_ns() - t0
    return out, cost / 1000.0


def score(s: sc.Scenario, q: np.ndarray, cost: np.ndarray, frame: str) -> dict[str, float]:
    k = s.t >= s.score_from
    truth = s.q_true_rig if frame == "rig" else s.q_true
    e = {key: np.degrees(v) for key, v in sc.errors(q[k], truth[k]).items()}
    rms = {key: float(np.sqrt(np.mean(v**2))) for key, v in e.items()}
    mx = {key: float(np.max(v)) for key, v in e.items()}
    return {"rms": rms["total"], "max": mx["total"], "rp_rms": rms["rp"], "rp_max": mx["rp"], "yaw_rms": rms["yaw"], "yaw_max": mx["yaw"],
            "us": float(np.median(cost[k])), "final": float(np.mean(e["total"][-500:]))}


def filters(ablation: bool) -> list[tuple[str, str, object]]:
    ours = load_profile(os.path.join(CONFIG_DIR, "cekf.yaml")).to_params()  # estimator.type eskf
    default = {**ours, "estimator.type": "cekf"}
    thesis = load_profile(os.path.join(CONFIG_DIR, "thesis.yaml")).to_params()
    rows: list[tuple[str, str, object]] = [
        ("ours default (rig)", "rig", ours),
        ("ours default (enu)", "enu", {**ours, "reference_frame": "enu"}),
        ("CEKF default (rig)", "rig", default),
        ("CEKF default (enu)", "enu", {**default, "reference_frame": "enu"}),
        ("CEKF thesis annex III", "rig", thesis),
        ("gyro_only", "rig", {**ours, "estimator.type": "gyro_only"}),
        ("triad_only", "rig", {**ours, "estimator.type": "triad_only"}),
    ]
    if ablation:
        rows += [
            ("- no gates, no vib. model", "rig", {**default, "cekf.gates": False, "cekf.accel_noise_tau": 0.0}),
            ("- no gates", "rig", {**default, "cekf.gates": False}),
            ("- no vibration model", "rig", {**default, "cekf.accel_noise_tau": 0.0}),
            ("- S = 0 (use_s false)", "rig", {**default, "cekf.use_s": False}),
            ("- no online gyro bias", "rig", {**default, "cekf.gyro_bias_online": False}),
            ("+ Black TRIAD", "rig", {**default, "triad_variant": "black"}),
            ("thesis + gates + vib.", "rig", {**thesis, "cekf.gates": True, "cekf.accel_noise_tau": 1.0}),
        ]
    rows += [("ahrs EKF", "enu", "ekf"), ("ahrs Madgwick", "enu", "madgwick"), ("ahrs Mahony", "enu", "mahony"),
             ("imufusion (rejection)", "enu", "fusion"), ("imufusion (default)", "enu", "fusion_default")]
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ablation", action="store_true", help="also run the beyond-thesis ablations")
    ap.add_argument("--scenarios", default=",".join(sc.SCENARIOS))
    args = ap.parse_args()
    print("| scenario | filter | RMS | max | rp RMS | rp max | yaw RMS | yaw max | us/update |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    summary: dict[str, dict[str, dict[str, float]]] = {}
    for name in args.scenarios.split(","):
        s = sc.make(name)
        summary[name] = {}
        for label, frame, f in filters(args.ablation):
            if isinstance(f, dict):
                q, cost = run_ours(s, f)
            elif f == "ekf":
                q, cost = peers.run_ahrs_ekf(sc.DT, s.gyro, s.accel, s.mag, sc.M_ENU)
            elif f == "madgwick":
                q, cost = peers.run_madgwick(sc.DT, s.gyro, s.accel, s.mag)
            elif f == "mahony":
                q, cost = peers.run_mahony(sc.DT, s.gyro, s.accel, s.mag)
            else:
                q, cost = peers.run_imufusion(sc.DT, s.gyro, s.accel, s.mag, tuned=(f == "fusion"))
            r = score(s, q, cost, frame)
            summary[name][label] = r
            print(f"| {name} | {label} | {r['rms']:.2f} | {r['max']:.2f} | {r['rp_rms']:.2f} | {r['rp_max']:.2f} | "
                  f"{r['yaw_rms']:.2f} | {r['yaw_max']:.2f} | {r['us']:.1f} |", flush=True)
    if "static" in summary:
        print("\nstatic convergence check (mean error of the last 10 s, deg; < 2 deg = converged, frames right):")
        for label, r in summary["static"].items():
            print(f"  {label:28s} {r['final']:7.3f}  {'ok' if r['final'] < 2.0 else 'NOT CONVERGED'}")
    print("\nours (eskf) and CEKF default vs best peer (RMS deg) and cost ratio to ahrs EKF:")
    peer_labels = ("ahrs EKF", "ahrs Madgwick", "ahrs Mahony", "imufusion (rejection)", "imufusion (default)")
    for name, rows in summary.items():
        best = min(peer_labels, key=lambda p: rows[p]["rms"])
        o, c = rows["ours default (rig)"], rows["CEKF default (rig)"]
        print(f"  {name:16s} ours {o['rms']:.3f} (enu {rows['ours default (enu)']['rms']:.3f}) | CEKF {c['rms']:.3f} | best peer {best} "
              f"{rows[best]['rms']:.3f} | thesis settings {rows['CEKF thesis annex III']['rms']:.3f} | us ours/EKF "
              f"{o['us']:.1f}/{rows['ahrs EKF']['us']:.1f} = {o['us'] / rows['ahrs EKF']['us']:.2f}")


if __name__ == "__main__":
    main()
