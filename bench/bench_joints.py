"""Gimbal pot calibration figures (issue 23), printed with PASS/FAIL lines; exit 1 on a miss.

    source scripts/env.sh && python bench/bench_joints.py [--seeds 0,1,2,3,4]

Per seed: simulated pots (heli_msgs_py.pot_sim.draw_truths: gain 1 +- 5 %, offset +- 10 deg,
nonlinearity 1.5 % of the travel, 1 mV noise, 10-bit analogRead of a 300 deg pot), the IMU board
misaligned by 3 deg about a seeded random axis, one simulated sweep (heli_msgs_py.pot_sweep: 49 rest
poses over pitch x roll +-35 deg, yaw walked over +-90 deg, default SEN-10724 noise), fitted by
heli_interface.joint_calibration. Errors against the truth:

- offset: the calibrated angle where the joint is at 0 (roll: at the board's roll, since a board
  rotation about the roll axis is the roll pot's offset; heli_msgs_py.joints);
- gain: slope of calibrated vs true angle over the travel, minus 1;
- misalignment: angle between the fitted and the true mounting rotation (its part not about the roll axis);
- calibrated angle over the travel: RMS of the calibration at the pot's mean reading minus the truth
  (the calibration's error), and, for information, per single reading (adds the ADC's quantisation,
  0.29 deg/count / sqrt(12) = 0.085 deg, and noise: the sensor's resolution, not the calibration's).
Goals: pitch/roll offsets <= 0.2 deg, yaw <= 0.5 deg, gains <= 0.5 %, misalignment <= 0.3 deg,
calibrated pitch/roll <= 0.1 deg RMS.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
from scipy.spatial.transform import Rotation

from heli_interface.joint_calibration import Sweep, calibrate_joints
from heli_msgs_py.joints import ADC_JOINTS, rpy_matrix, short
from heli_msgs_py.pot_sim import PotTruth, draw_truths
from heli_msgs_py.pot_sweep import simulate_sweep

TRAVEL = {"gimbal_pitch": math.radians(35.0), "gimbal_roll": math.radians(35.0), "gimbal_yaw": math.radians(90.0)}
GOALS = {"offset_deg": {"gimbal_pitch": 0.2, "gimbal_roll": 0.2, "gimbal_yaw": 0.5}, "gain_pct": 0.5, "mount_deg": 0.3, "rms_deg": 0.1}


def mean_counts(tr: PotTruth, ang: np.ndarray, rng: np.random.Generator, draws: int = 400) -> np.ndarray:
    """Mean analogRead count at each angle (noise averaged; the floor's mean over the dither)."""
    x = np.clip(tr.fraction(ang), 0.0, 1.0)
    v = 5.0 * x[:, None] + tr.noise_v * rng.standard_normal((len(ang), draws))
    return np.clip(np.floor(v / 5.0 * 1024), 0, 1023).mean(axis=1)


def one_seed(seed: int) -> dict[str, float]:
    rng = np.random.default_rng([seed, 77])
    truths = draw_truths(seed)
    axis = rng.normal(size=3)
    mount = Rotation.from_rotvec(axis / np.linalg.norm(axis) * math.radians(3.0)).as_matrix()
    mx = Rotation.from_matrix(mount).as_euler("XZY")[0]  # mount = Rx(mx) Rz(a) Ry(b): mx is the roll pot's
    sw = simulate_sweep(truths, mount, seed=seed)
    res = calibrate_joints(Sweep(sw.t, sw.gyro, sw.accel, sw.mag, sw.adc), field_heading_rad=sw.field_heading_rad)
    out: dict[str, float] = {"poses": res.n_poses}
    fit_m = rpy_matrix(res.mount_rpy)
    rest = Rotation.from_matrix(mount).as_matrix()
    rest = Rotation.from_euler("X", -mx).as_matrix() @ rest
    out["mount_deg"] = math.degrees(Rotation.from_matrix(fit_m.T @ rest).magnitude())
    for name in ADC_JOINTS:
        tr, cal = truths[name], res.pots[name]
        shift = mx if name == "gimbal_roll" else 0.0
        ang = np.linspace(-TRAVEL[name], TRAVEL[name], 141)
        got = cal.to_rad(mean_counts(tr, ang, rng))
        want = ang + shift
        slope = np.polyfit(want, got, 1)[0]
        c0 = cal.to_rad(mean_counts(tr, np.array([0.0]), rng))[0]
        out[f"{name}.offset_deg"] = math.degrees(c0 - shift)
        out[f"{name}.gain_pct"] = 100.0 * (slope - 1.0)
        out[f"{name}.rms_deg"] = math.degrees(math.sqrt(float(np.mean((got - want) ** 2))))
        # single readings (quantisation + noise) at random angles over the travel
        ang_r = rng.uniform(-TRAVEL[name], TRAVEL[name], 4000)
        v = 5.0 * np.clip(tr.fraction(ang_r), 0, 1) + tr.noise_v * rng.standard_normal(ang_r.size)
        cnt = np.clip(np.floor(v / 5.0 * 1024), 0, 1023)
        out[f"{name}.single_rms_deg"] = math.degrees(math.sqrt(float(np.mean((cal.to_rad(cnt) - ang_r - shift) ** 2))))
    out["gravity_rms_deg"] = math.sqrt(float(np.mean(res.gravity_residual_deg**2)))
    out["yaw_mag_rms_deg"] = math.sqrt(float(np.mean(res.yaw_mag_residual_deg**2)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0,1,2,3,4")
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    rows = {s: one_seed(s) for s in seeds}
    ok = True

    def verdict(what: str, worst: float, goal: float, unit: str) -> None:
        nonlocal ok
        good = worst <= goal
        ok &= good
        print(f"{'PASS' if good else 'FAIL'} {what}: worst {worst:.3f} {unit} (goal <= {goal} {unit}) over seeds {seeds}")

    for s, r in rows.items():
        parts = [f"poses {int(r['poses'])}", f"mount err {r['mount_deg']:.3f} deg", f"gravity res {r['gravity_rms_deg']:.3f} deg"]
        for n in ADC_JOINTS:
            parts.append(f"{short(n)}: off {r[f'{n}.offset_deg']:+.3f} deg gain {r[f'{n}.gain_pct']:+.3f} % rms {r[f'{n}.rms_deg']:.3f} "
                         f"(single {r[f'{n}.single_rms_deg']:.3f}) deg")
        print(f"seed {s}: " + "; ".join(parts))
    for n in ADC_JOINTS:
        verdict(f"{short(n)} offset", max(abs(r[f"{n}.offset_deg"]) for r in rows.values()), GOALS["offset_deg"][n], "deg")
        verdict(f"{short(n)} gain", max(abs(r[f"{n}.gain_pct"]) for r in rows.values()), GOALS["gain_pct"], "%")
    verdict("board misalignment", max(r["mount_deg"] for r in rows.values()), GOALS["mount_deg"], "deg")
    for n in ADC_JOINTS[:2]:
        verdict(f"calibrated {short(n)} over +-35 deg (at the mean reading)", max(r[f"{n}.rms_deg"] for r in rows.values()),
                GOALS["rms_deg"], "deg RMS")
        worst = max(r[f"{n}.single_rms_deg"] for r in rows.values())
        print(f"INFO calibrated {short(n)} per single reading (adds quantisation 0.085 deg RMS and noise): worst {worst:.3f} deg RMS")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
