"""Why ahrs EKF (field from alignment) beats the calibration floor on some static cases (issue 27).

    python bench/estimator_rest_ekf_bias.py [--split tune|report] [--classes static,slow] [--seeds 102,109]
                                            [--variant KEY=VALUE[,KEY=VALUE] ...]

For each case of bench_estimator_rest: ours (defaults), ahrs EKF (field from alignment) as the bench runs it, and
the same EKF on the gyro with the case's residual gyro bias removed (the static case's mean rate: its truth is 0;
the classes with motion use the mean over the first rest). Per seed: the total error median and, at the end of the
run, the angle of each filter's vertical from the mean accelerometer (does it fit its own measurements?); pooled
median / p90 per class. ahrs EKF has no gyro-bias state: a residual bias leaves a steady attitude offset that
points anywhere; ours estimates the bias and sits at the accelerometer's calibration floor. Each filter's line also
gives the median tilt (rp) and yaw error from 20 s; ``--variant``: ours with these overrides as extra rows.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bench_estimator_family as BF  # noqa: E402
import bench_estimator_rest as B  # noqa: E402
import estimator_family as fam  # noqa: E402
import estimator_peers as peers  # noqa: E402
import estimator_scenarios as sc  # noqa: E402

from heli_estimator.batch import estimate  # noqa: E402
from heli_msgs_py import quaternion as quat  # noqa: E402


def _deg(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(x, y) / np.linalg.norm(x) / np.linalg.norm(y), -1.0, 1.0))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=tuple(B.SEEDS), default="tune")
    ap.add_argument("--classes", default="static")
    ap.add_argument("--seeds", default="", help="these seeds instead of the split's")
    ap.add_argument("--variant", action="append", default=[], metavar="KEY=VALUE[,KEY=VALUE]", help="ours with overrides")
    args = ap.parse_args()
    seeds = [int(x) for x in args.seeds.split(",")] if args.seeds else B.SEEDS[args.split]
    variants = [{kv.split("=", 1)[0]: BF._value(kv.split("=", 1)[1]) for kv in v.split(",") if kv} for v in args.variant]
    for name in args.classes.split(","):
        pooled: dict[str, list[np.ndarray]] = {"ours": [], "ahrs EKF (field from alignment)": [], "the same, gyro bias removed": []}
        for v in variants:
            pooled[f"ours {v}"] = []
        for s in seeds:
            c = B.make_case(name, s)
            rest = c.t < float(c.conditions.get("rest s", c.t[-1]))
            bias = c.gyro[rest].mean(axis=0)
            q_ours, _ = estimate(c.t, c.gyro, c.accel, c.mag, config=B.OURS_BASE)
            q_ekf, _ = BF.cached_peer(BF.EKF_LEARNT, c, "/tmp/heli_estimator_family_cache")
            q_unb, _ = peers.run_ahrs_ekf(fam.DT, c.gyro - bias, c.accel, c.mag, BF.alignment_field(c))
            qs = [q_ours, q_ekf, q_unb] + [estimate(c.t, c.gyro, c.accel, c.mag, config={**B.OURS_BASE, **v})[0] for v in variants]
            a_end = c.accel[-250:].mean(axis=0)
            k = c.t >= 20.0
            line = []
            for lab, q in zip(pooled, qs, strict=True):
                e = B.errors_deg(c, q)
                pooled[lab].append(e)
                up = quat.to_matrix(q[-1]).T @ np.array([0.0, 0.0, 1.0])
                parts = {key: float(np.median(np.degrees(x))) for key, x in sc.errors(q[k], c.q_true[k]).items()}
                line.append(f"{lab} {np.median(e):.2f} (vertical {_deg(up, a_end):.2f} from the mean accel; from 20 s rp "
                            f"{parts['rp']:.3f}, yaw {parts['yaw']:.3f})")
            print(f"{name} seed {s} (gyro bias {np.round(bias * 1e3, 2).tolist()} mrad/s): " + " | ".join(line), flush=True)
        for lab, errs in pooled.items():
            e = np.concatenate(errs)
            print(f"{name} pooled {lab}: median / p90 {np.median(e):.3f} / {np.percentile(e, 90):.3f}")


if __name__ == "__main__":
    main()
