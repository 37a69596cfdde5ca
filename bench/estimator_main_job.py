"""The main job's estimator error, offline: a recorded run's imu samples through heli_estimator.batch.

    python bench/estimator_main_job.py runs/<run>/bag [--set KEY=VALUE[,KEY=VALUE] ...]
    python bench/estimator_main_job.py --still-board 0.8,0.3,0.1 [--set KEY=VALUE[,KEY=VALUE] ...]

``--still-board``: no bag; a still, level board through the plant's own sensor model
(sen10724_sim.yaml: exact calibration, the rotor's vibration at 230 rad/s from the start), its
broadband accelerometer vibration set to each value (m/s^2 per axis per sample; the plant's: 0.8),
8 seeds of 60 s, the run's settings (and each ``--set`` variant): angle RMS from 2 s, tilt RMS from 20 s
(the steady state: bench/estimator_steady_state.py predicts it) and the |roll| / |pitch| means of 6 s windows.

Reads imu/data_raw, imu/mag, attitude and ground_truth (+ ground_truth/rates) of a bag
(heli_bringup.review.load, imu/mag through bagio: the review skips it); a bag without imu/mag
(older runs) gets the field made from the truth as plant_node makes it (the model's earth field in the rig frame, rotated into the
body, + the board's mag noise, exact calibration: sen10724_sim.yaml), then replays the samples through ``batch.estimate`` with the run's
estimator settings (sim_cekf.yaml: ``alignment_samples`` 100, ``eskf.level_reference``, rig frame) and prints, for the
recorded attitude and for the replay (and each ``--set`` variant):
- the angle RMS against the ground truth from the first sample (the review's figure);
- the roll / pitch offset at rest: mean error in the fig. 4.14 windows where the truth holds
  still (|rate| < 0.02 rad/s for >= 2 s; the review's hold segments), and its RMS over them.
The replay of the recorded settings must equal the recorded attitude (the node == batch).

``--closed-loop FIRST:END``: no bag; the fig. 4.13 run offline (heli_bringup.closed_loop.simulate with the estimator
in the loop, ``Sensors``: the plant's board, rotor vibration, sim_cekf.yaml's settings + each ``--set``) for each board
seed: the angle RMS over the run (the review's figure) and the worst roll / pitch mean error in the fig. 4.13 holds
(4-10, 16-20, 24-30, 33-40, 46-48, 57-60 s), as median / max over the seeds (about 1 s per run).

``--accel-residual [PNG]``: what the accelerometer tells beyond the truth in that bag (issue 27: is the hold
offset a DC component of the simulated specific force, which an accelerometer-bias state would learn, or the
vibration's low-frequency content?): the residual ``a - R^T (0, 0, g)`` (the plant's imu_position is 0: no lever
terms) per axis: its whole-run mean against the white standard error, the std of its block means x sqrt(block)
(flat for white noise, rising for a drift or a DC part), its spectrum in bands relative to its mean level, the
4 s window tilt of the mean accelerometer against the truth, and the 4 s means of gyro - truth rate; PNG: a plot.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_estimator_family import _value  # noqa: E402

from heli_bringup.review import A, load  # noqa: E402
from heli_estimator.batch import estimate  # noqa: E402
from heli_msgs_py import quaternion as quat  # noqa: E402
from heli_msgs_py import topics as T  # noqa: E402
from heli_msgs_py.units import DEG_PER_RAD, wrap_angle  # noqa: E402


def _run_config() -> dict[str, Any]:
    """The run's estimator settings: src/heli_bringup/config/sim_cekf.yaml, flattened (``eskf.level_reference``)."""
    import yaml

    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src", "heli_bringup", "config",
                        "sim_cekf.yaml")
    from heli_msgs_py.param_tree import flatten

    with open(path) as f:
        return flatten(yaml.safe_load(f)["/**"]["ros__parameters"])  # dotted names at any depth, as rcl reads it


RUN_CONFIG = _run_config()  # e.g. {"alignment_samples": 100, "eskf.level_reference": True, "eskf.accel_noise_from_window": True}
REST_RATE = 0.02  # rad/s: the truth holds still below this on every axis
REST_MIN_S = 2.0


def rest_windows(t: np.ndarray, rates: np.ndarray) -> list[tuple[float, float]]:
    """(t0, t1) s where every truth rate stays below REST_RATE for at least REST_MIN_S."""
    still = np.all(np.abs(rates) < REST_RATE, axis=1)
    out, k0 = [], None
    for k, s in enumerate(np.append(still, False)):
        if s and k0 is None:
            k0 = k
        elif not s and k0 is not None:
            if t[k - 1] - t[k0] >= REST_MIN_S:
                out.append((float(t[k0]), float(t[k - 1])))
            k0 = None
    return out


def synthetic_mag(run: Any, st: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """imu/mag (N, 3) T: the recorded one by stamp, else the plant's field through the truth + mag noise."""
    from heli_bringup import bagio

    idx = {}  # the review's loader skips imu/mag: read it here
    for _topic, msgtype, _log, _pub, data in bagio.iter_raw(run.bag, [A(T.MAG)]):
        msg = bagio.deserialize(data, msgtype)
        f = msg.magnetic_field
        idx[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = [f.x, f.y, f.z]
    if idx:
        print(f"imu/mag: recorded ({len(idx)} samples)")
        return np.array([idx.get(int(s), [np.nan] * 3) for s in st])
    print("imu/mag: not recorded, made from the truth")
    from heli_model_sim.model import HeliModel
    from heli_model_sim.model_params import default_sensor_file, load_model_params
    from heli_msgs_py.sen10724_sim import load_sensor_config

    field = HeliModel(load_model_params()).earth_field_rig
    _, noise = load_sensor_config(default_sensor_file())
    R = quat.to_matrix(q_true)  # body -> rig
    m = np.einsum("nji,j->ni", R, field)
    return m + np.random.default_rng(0).normal(0.0, noise.mag_std, m.shape)


def stats(t: np.ndarray, q: np.ndarray, q_true: np.ndarray, wins: list[tuple[float, float]]) -> dict[str, Any]:
    """Angle RMS (deg) and per-window mean roll / pitch errors (deg)."""
    ang = quat.angle_between(q / np.linalg.norm(q, axis=1, keepdims=True), q_true) * DEG_PER_RAD
    e = wrap_angle(quat.to_euler_zyx(q, check=False) - quat.to_euler_zyx(q_true, check=False)) * DEG_PER_RAD
    offs = []
    for t0, t1 in wins:
        k = (t >= t0) & (t <= t1)
        offs.append((t0, t1, float(e[k, 0].mean()), float(e[k, 1].mean())))
    worst = max((max(abs(r), abs(p)) for _, _, r, p in offs), default=float("nan"))
    return {"rms": float(np.sqrt(np.mean(ang**2))), "max": float(ang.max()), "offsets": offs, "worst_offset": worst}


def still_board(levels: list[float], seeds: int = 8, variants: list[dict[str, Any]] | None = None) -> None:
    """The estimator on a still board with the plant's sensor model, per broadband accel vibration level
    (and per settings variant: the run's settings plus each one's overrides)."""
    import dataclasses

    from heli_model_sim.model_params import default_sensor_file
    from heli_msgs_py.sen10724_sim import SimulatedSen10724, load_sensor_config

    cal, noise = load_sensor_config(default_sensor_file())
    dt, n = 0.02, 3001
    t = np.arange(n) * dt
    f = np.tile([0.0, 0.0, 9.80665], (n, 1))
    dip = np.radians(21.0)
    m = np.tile(23.4e-6 * np.array([0.0, np.cos(dip), np.sin(dip)]), (n, 1))
    q_true = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    print(f"| broadband accel m/s^2 | settings | angle RMS deg, median (max) of {seeds} seeds | tilt RMS from 20 s, median |"
          " 6 s window |roll|, |pitch| means: median / p90 / max deg |")
    print("|---:|---|---:|---:|---:|")
    for bb in levels:
        nz = dataclasses.replace(noise, vibration=dataclasses.replace(noise.vibration, accel_broadband_std=bb))
        data = []
        for seed in range(seeds):
            raw = SimulatedSen10724(cal, nz, seed=seed).sample_batch(dt, np.zeros((n, 3)), f, m, rotor_speed=230.0)
            data.append(cal.raw_to_si(raw))
        for v in variants or [{}]:
            rms, tilt, offs = [], [], []
            for g, a, mm in data:
                q, _ = estimate(t, g, a, mm, config={**RUN_CONFIG, **v})
                ang = quat.angle_between(q, q_true) * DEG_PER_RAD
                e = quat.to_euler_zyx(q, check=False) * DEG_PER_RAD
                rms.append(float(np.sqrt(np.mean(ang[t >= 2.0] ** 2))))
                k = t >= 20.0
                tilt.append(float(np.sqrt(np.mean(e[k, 0] ** 2 + e[k, 1] ** 2))))
                for t0 in range(5, 55, 8):
                    w = (t >= t0) & (t < t0 + 6)
                    offs += [abs(float(e[w, 0].mean())), abs(float(e[w, 1].mean()))]
            print(f"| {bb} | {v or 'the run settings'} | {np.median(rms):.3f} ({max(rms):.3f}) | {np.median(tilt):.3f} | "
                  f"{np.median(offs):.3f} / {np.percentile(offs, 90):.3f} / {max(offs):.3f} |", flush=True)


def accel_residual(t: np.ndarray, imu: np.ndarray, q_true: np.ndarray, png: str) -> None:
    """The accelerometer's and gyro's residuals against the truth (see the module docstring)."""
    g = 9.80665
    R = quat.to_matrix(q_true)  # body -> rig
    a, w = imu[:, 3:6], imu[:, 0:3]
    res = a - np.einsum("nji,j->ni", R, [0.0, 0.0, g])
    dR = np.gradient(R, t, axis=0)
    om = np.einsum("nji,njk->nik", R, dR)  # R^T R' = [w]x
    w_true = np.stack([om[:, 2, 1], om[:, 0, 2], om[:, 1, 0]], axis=1)
    n = len(t)
    print(f"accelerometer residual a - R^T g over {n} samples ({t[-1] - t[0]:.0f} s), x / y / z m/s^2:")
    print(f"  mean {np.array2string(res.mean(0), precision=4)}; std {np.array2string(res.std(0), precision=3)}")
    blocks = (1, 10, 50, 100, 250, 500)
    lev = []
    for b in blocks:
        m = n // b
        bm = res[: m * b].reshape(m, b, 3).mean(1)
        lev.append(bm.std(0) * math.sqrt(b))
        print(f"  block means of {b:3d} samples ({b * 0.02:4.1f} s): std x sqrt({b}) {np.array2string(lev[-1], precision=3)}")
    f = np.fft.rfftfreq(n, float(np.median(np.diff(t))))
    psd = np.abs(np.fft.rfft(res - res.mean(0), axis=0)) ** 2 / (res.var(0) * n)
    for lo, hi in ((0.02, 0.5), (0.5, 2.0), (2.0, 10.0), (12.5, 14.0), (14.0, 22.0), (22.0, 25.0)):
        k = (f >= lo) & (f < hi)
        print(f"  spectrum {lo:5.2f}-{hi:5.2f} Hz / mean level: {np.array2string(psd[k].mean(0), precision=2)}")
    print("  4 s windows: tilt of the mean accelerometer from the truth's vertical (deg, body x / y) | gyro - truth rate"
          " mean (mrad/s, x / y / z)")
    for t0 in range(0, int(t[-1]), 4):
        k = (t >= t0) & (t < t0 + 4)
        am, gm = a[k].mean(0), (R[k][:, 2, :]).mean(0)
        e = np.degrees(np.cross(gm / np.linalg.norm(gm), am / np.linalg.norm(am)))
        dw = 1e3 * (w[k] - w_true[k]).mean(0)
        print(f"    {t0:2d}-{t0 + 4:2d} s  {e[0]:+.2f} / {e[1]:+.2f} | {dw[0]:+.2f} / {dw[1]:+.2f} / {dw[2]:+.2f}")
    if png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for i, lab in enumerate("xyz"):
            ax[0].semilogx(np.array(blocks) * 0.02, [v[i] for v in lev], "o-", label=f"{lab}")
            k = f > 0
            fs = np.convolve(psd[k, i], np.ones(25) / 25, mode="same")
            ax[1].semilogy(f[k], fs, lw=0.8, label=lab)
        ax[0].axhline(0.8, color="k", ls=":", label="plant's broadband 0.8 (white)")
        ax[0].set_xlabel("block length s")
        ax[0].set_ylabel("std of block means x sqrt(samples), m/s^2")
        ax[0].set_title("flat = white: no DC part, no drift")
        ax[0].legend(fontsize=8)
        ax[1].set_xlabel("Hz")
        ax[1].set_ylabel("spectrum / its mean (0.5 Hz smoothing)")
        ax[1].set_title("accelerometer residual, fig. 4.13 run")
        ax[1].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(png, dpi=90)
        print(f"wrote {png}")


HOLDS = ((4.0, 10.0), (16.0, 20.0), (24.0, 30.0), (33.0, 40.0), (46.0, 48.0), (57.0, 60.0))  # fig. 4.13 (s)


def closed_loop(seeds: list[int], variants: list[dict[str, Any]]) -> None:
    """The fig. 4.13 run offline per board seed (see the module docstring), per settings variant."""
    from heli_bringup.closed_loop import Sensors, simulate

    print(f"| settings (sim_cekf.yaml +) | angle RMS deg: median / mean / max over {len(seeds)} seeds | seeds <= 0.4 |"
          " worst hold offset deg: median / max |")
    print("|---|---:|---:|---:|")
    for v in variants:
        rms, worst = [], []
        for s in seeds:
            run = simulate(sensors=Sensors.of(v, seed=s))
            qt = quat.from_euler_zyx(run.rpy[:, 0], run.rpy[:, 1], run.rpy[:, 2])
            qe = quat.from_euler_zyx(run.seen[:, 0], run.seen[:, 1], run.seen[:, 2])
            ang = quat.angle_between(qe, qt) * DEG_PER_RAD
            rms.append(float(np.sqrt(np.mean(ang**2))))
            e = wrap_angle(run.seen - run.rpy) * DEG_PER_RAD
            worst.append(max(float(np.max(np.abs(e[(run.t >= a) & (run.t < b), 0:2].mean(axis=0)))) for a, b in HOLDS))
        r, w = np.array(rms), np.array(worst)
        print(f"| {v or '-'} | {np.median(r):.3f} / {r.mean():.3f} / {r.max():.3f} | {int(np.sum(r <= 0.4))} of {r.size} |"
              f" {np.median(w):.3f} / {w.max():.3f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bag", nargs="?")
    ap.add_argument("--still-board", default="", metavar="M_S2,...", help="no bag: a still board, these broadband levels")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE[,KEY=VALUE]",
                    help="a replay variant with these estimator settings (YAML values)")
    ap.add_argument("--closed-loop", default="", metavar="FIRST:END", help="no bag: the fig. 4.13 run offline, these board seeds")
    ap.add_argument("--accel-residual", nargs="?", const="", default=None, metavar="PNG",
                    help="the bag's accelerometer residual against the truth (and a plot to PNG)")
    args = ap.parse_args()
    if args.still_board:
        variants = [{kv.split("=", 1)[0]: _value(kv.split("=", 1)[1]) for kv in v.split(",")} for v in args.set]
        still_board([float(x) for x in args.still_board.split(",")], variants=[{}, *variants])
        return
    if args.closed_loop:
        a, b = (int(x) for x in args.closed_loop.split(":"))
        variants = [{kv.split("=", 1)[0]: _value(kv.split("=", 1)[1]) for kv in v.split(",")} for v in args.set]
        closed_loop(list(range(a, b)), [{}, *variants])
        return
    if not args.bag:
        ap.error("a bag, --still-board or --closed-loop")
    run = load(args.bag, progress=False)
    st, _, imu = run.series[A(T.IMU_RAW)].arrays()
    o = np.argsort(st, kind="stable")
    st, imu = st[o], imu[o]
    gst, _, gq = run.series[A(T.GROUND_TRUTH)].arrays()
    gq = gq / np.linalg.norm(gq, axis=1, keepdims=True)
    tidx = {int(s): i for i, s in enumerate(gst)}
    keep = np.array([int(s) in tidx for s in st])
    st, imu = st[keep], imu[keep]
    keep = np.ones(st.size, dtype=bool)
    q_true = gq[[tidx[int(s)] for s in st]]
    mag = synthetic_mag(run, st, q_true)
    t = (st - st[0]) * 1e-9
    rs = run.series.get(A(T.GROUND_TRUTH_RATES))
    if rs and len(rs):
        rst, _, rv = rs.arrays()
        ridx = {int(s): i for i, s in enumerate(rst)}
        rates = np.array([rv[ridx[int(s)]][:3] if int(s) in ridx else [np.inf] * 3 for s in st[keep]])
    else:  # from the truth quaternions
        rates = np.gradient(np.unwrap(quat.to_euler_zyx(q_true, check=False), axis=0), t[keep], axis=0)
    if args.accel_residual is not None:
        accel_residual(t, imu, q_true, args.accel_residual)
        return
    wins = rest_windows(t[keep], rates)
    print(f"bag {args.bag}: {st.size} samples, truth at rest (|rate| < {REST_RATE} rad/s for >= {REST_MIN_S} s): "
          + ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in wins))
    rows: list[tuple[str, np.ndarray]] = []
    ast, _, aq = run.series[A(T.ATTITUDE)].arrays()
    aidx = {int(s): i for i, s in enumerate(ast)}
    if all(int(s) in aidx for s in st[keep]):
        rows.append(("recorded attitude (cekf_node)", aq[[aidx[int(s)] for s in st[keep]]]))
    q_rep, _ = estimate(st * 1e-9, imu[:, 0:3], imu[:, 3:6], mag, config=dict(RUN_CONFIG))
    rows.append((f"replay, the run's settings {RUN_CONFIG}", q_rep[keep]))
    if len(rows) == 2:
        d = float(np.max(np.abs(rows[0][1] - rows[1][1])))
        print(f"replay vs recorded attitude: max |dq| {d:.2e}" + ("" if d < 1e-9 else " (the run used other settings or code)"))
    for s in args.set:
        cfg = {kv.split("=", 1)[0]: _value(kv.split("=", 1)[1]) for kv in s.split(",")}
        q, _ = estimate(st * 1e-9, imu[:, 0:3], imu[:, 3:6], mag, config={**RUN_CONFIG, **cfg})
        rows.append((f"replay {s}", q[keep]))
    print("| estimate | angle RMS deg | max deg | worst roll/pitch offset at rest deg | per window: roll / pitch mean deg |")
    print("|---|---:|---:|---:|---|")
    for lab, q in rows:
        r = stats(t[keep], q, q_true, wins)
        w = "; ".join(f"{a:.0f}-{b:.0f} s {ro:+.2f}/{pi:+.2f}" for a, b, ro, pi in r["offsets"])
        print(f"| {lab} | {r['rms']:.3f} | {r['max']:.2f} | {r['worst_offset']:.3f} | {w} |")


if __name__ == "__main__":
    main()
