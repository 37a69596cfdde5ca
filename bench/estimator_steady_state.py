"""Steady state of the eskf at rest: the linearised filter (DARE) against batch runs (issue 27).

    python bench/estimator_steady_state.py [--out src/heli_estimator/docs/steady_state.png] [--no-batch]

At rest (w = 0) the lever-arm and delay columns of Phi and H are zero, so the error state
decouples per horizontal axis into (dtheta, db) with

    Phi = [[1, -dt], [0, 1]],  Q = diag(s_g^2 dt^2, s_bw^2 dt),  H = [g, 0],  R = s_a^2 + vibration^2

(the accelerometer sees ``g dtheta``; the adaptive R of the eskf learns the vibration's
variance). The steady-state gain comes from the discrete algebraic Riccati equation. From it:

- an accelerometer offset ``da`` (m/s^2, perpendicular to g) moves the estimate by ``da / g``
  whatever the gains (the DC gain of z -> dtheta is 1/g): the calibration floor;
- a constant gyro-bias error leaves no offset with bias states (integral action), but decays
  with the loop's time constant, which grows with R (vibration: ~35 s at 0.23 g);
- the gyro's white noise integrated between accel corrections: a slow random walk of
  std sqrt(P_thth) with the loop's time constant, which looks like a constant offset in a
  5-10 s window (0.5 deg per axis at 0.2 g);
- the floor of any filter on such samples: the steady state with the accelerometer's noise
  at the loop's (low) frequencies only, ``(q r)^(1/4)`` with ``q = s_g^2 dt`` (rad^2/s) and
  ``r = (s_lf / g)^2 dt`` (rad^2 s), ``s_lf`` the accel noise left in 1 s block means x sqrt(50)
  (tones far above the loop average out; white noise does not).

The batch part runs ``heli_estimator.batch.estimate`` on the static case of the benchmark
family with an exact calibration and checks each prediction (printed side by side).
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np
from scipy.linalg import solve_discrete_are, solve_discrete_lyapunov

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import estimator_family as fam  # noqa: E402
import estimator_scenarios as sc  # noqa: E402

from heli_estimator.batch import estimate  # noqa: E402
from heli_estimator.eskf_estimator import EskfConfig  # noqa: E402
from heli_msgs_py.units import G0  # noqa: E402

DT = fam.DT
VIB_G = np.linspace(0.0, 0.5, 26)  # g rms per axis at the board


def loop(r_accel: float, gyro_std: float, walk: float, dt: float = DT) -> dict[str, float]:
    """Steady state of the (dtheta, db) filter of one horizontal axis: gains, P, time constant."""
    F = np.array([[1.0, -dt], [0.0, 1.0]])
    H = np.array([[G0, 0.0]])
    Q = np.diag([gyro_std**2 * dt * dt, max(walk**2 * dt, 1e-30)])
    P = solve_discrete_are(F.T, H.T, Q, np.array([[r_accel]]))  # predicted covariance
    S = float((H @ P @ H.T)[0, 0]) + r_accel
    K = (P @ H.T / S).ravel()
    A = (np.eye(2) - np.outer(K, H)) @ F  # error dynamics after each correction
    lam = float(np.max(np.abs(np.linalg.eigvals(A))))
    Pu = (np.eye(2) - np.outer(K, H)) @ P
    return {"K_theta": float(K[0]), "K_b": float(K[1]), "tau": -dt / math.log(lam), "std_theta": math.sqrt(Pu[0, 0]),
            "dc_accel": float(np.linalg.solve(np.eye(2) - A, K)[0])}


def floor_std(gyro_white: float, accel_lf: float, dt: float = DT) -> float:
    """Steady-state attitude std (rad) of the best linear filter: random walk q = s_g^2 dt observed in
    white noise r = (s_lf / g)^2 dt (continuous Riccati: P = sqrt(q r))."""
    q, r = gyro_white**2 * dt, (accel_lf / G0) ** 2 * dt
    return (q * r) ** 0.25


def error_std(r_gain: float, gyro_std: float, walk: float, accel_lf: float, gyro_true: float, walk_true: float = 1e-5,
              dt: float = DT) -> float:
    """Steady-state attitude error std (rad, one axis) of the filter whose gain comes from the DARE with
    ``r_gain`` (what the eskf's R holds, (m/s^2)^2) when the samples' noise is ``gyro_true`` white and
    ``accel_lf`` (m/s^2, the accelerometer noise at the loop's low frequencies; tones far above the loop
    do not reach it): the Lyapunov equation of the error dynamics."""
    L = loop(r_gain, gyro_std, walk, dt)
    F = np.array([[1.0, -dt], [0.0, 1.0]])
    K = np.array([L["K_theta"], L["K_b"]])
    H = np.array([G0, 0.0])
    B = np.eye(2) - np.outer(K, H)
    Qt = np.diag([gyro_true**2 * dt * dt, walk_true**2 * dt])
    P = solve_discrete_lyapunov(B @ F, B @ Qt @ B.T + np.outer(K, K) * accel_lf**2)
    return math.sqrt(P[0, 0])


def main_job_prediction(cfg: EskfConfig, r_adaptive: float = 3.5, accel_lf: float = 0.88, gyro_true: float = 0.0069,
                        window: int = 100) -> list[tuple[str, float]]:
    """Tilt RMS (deg, 2 axes) predicted for the still board of ``estimator_main_job.py --still-board 0.8``:
    the eskf's adaptive R there (~3.5 (m/s^2)^2: the 1P tone counted as white), the board's accelerometer
    noise at low frequencies (1 s block means x sqrt 50: 0.88 m/s^2) and gyro white noise (0.0069 rad/s).
    In the rig frame the default keeps the alignment window's mean vertical (its error: ``accel_lf / g /
    sqrt(window)`` per axis, for good); ``eskf.level_reference`` averages it away."""
    s = error_std(r_adaptive, cfg.gyro_std, cfg.gyro_bias_walk, accel_lf, gyro_true)
    s_lf = error_std(accel_lf**2, cfg.gyro_std, cfg.gyro_bias_walk, accel_lf, gyro_true)
    w = accel_lf / G0 / math.sqrt(window)
    k = math.degrees(math.sqrt(2.0))
    return [("rig frame, the window's vertical kept (default)", k * math.hypot(s, w)),
            ("eskf.level_reference (z along gravity)", k * s),
            ("eskf.level_reference + R = the low-frequency noise (0.88^2) instead of the adaptive 3.5", k * s_lf),
            ("floor (q r)^(1/4), 2 axes", k * floor_std(gyro_true, accel_lf))]


def bias_offset(r_accel: float, gyro_std: float, walk: float, db0: float, t0: float, t1: float) -> float:
    """Mean attitude error (rad) over [t0, t1] s after a gyro-bias error ``db0`` (rad/s) at t = 0."""
    L = loop(r_accel, gyro_std, walk)
    F = np.array([[1.0, -DT], [0.0, 1.0]])
    K = np.array([L["K_theta"], L["K_b"]])
    A = (np.eye(2) - np.outer(K, [G0, 0.0])) @ F
    e = np.array([0.0, db0])
    out = []
    for k in range(int(t1 / DT)):
        e = A @ e
        if k * DT >= t0:
            out.append(e[0])
    return float(np.mean(out))


def no_bias_state_offset(r_accel: float, gyro_std: float, db: float) -> float:
    """Steady offset (rad) of a constant gyro-bias error without bias states: db dt / K (1 - K g)."""
    F = np.array([[1.0]])
    P = solve_discrete_are(F, np.array([[G0]]), np.array([[gyro_std**2 * DT * DT]]), np.array([[r_accel]]))
    K = float(P[0, 0] * G0 / (G0 * G0 * P[0, 0] + r_accel))
    return db * DT * (1.0 - K * G0) / (K * G0)


def batch_checks(cfg: EskfConfig) -> list[tuple[str, float, float]]:
    """(check, predicted, measured) on the family's static case, exact calibration, IMU at the pivot."""
    base = {"reference_frame": "enu", "alignment_samples": fam.ALIGN_SAMPLES}
    c = fam.make("static", 0, {"calibration_exact": True, "lever_m": [0.0, 0.0, 0.0], "rpy0_deg": [0.0, 0.0, 0.0]})
    k = c.t >= 20.0
    out = []
    da = 0.05  # m/s^2 on body x (level board: perpendicular to g)
    q0, _ = estimate(c.t, c.gyro, c.accel, c.mag, config=base)
    a = c.accel.copy()
    a[c.t >= 1.0, 0] += da
    q1, _ = estimate(c.t, c.gyro, a, c.mag, config=base)
    d = np.degrees(np.mean(sc.errors(q1[k], q0[k])["rp"]))
    out.append(("accel offset 0.05 m/s^2 (x) from 1 s: tilt change, deg", math.degrees(da / G0), float(d)))
    # vibration: white accel noise of 0.23 g rms from 1 s (the main job's level), gyro error std
    rng = np.random.default_rng(5)
    for vib in (0.0, 0.1, 0.23):
        errs = []
        for _ in range(4):
            a = c.accel.copy()
            a[c.t >= 1.0] += rng.normal(0.0, vib * G0, a[c.t >= 1.0].shape)
            q, _ = estimate(c.t, c.gyro, a, c.mag, config=base)
            e = sc.errors(q, c.q_true)["rp"]
            errs.append(e[c.t >= 40.0])
        meas = float(np.degrees(np.sqrt(np.mean(np.concatenate(errs) ** 2))))
        r = cfg.accel_std**2 + (vib * G0) ** 2
        pred = math.degrees(loop(r, cfg.gyro_std, cfg.gyro_bias_walk)["std_theta"]) * math.sqrt(2.0)
        out.append((f"tilt RMS 40-120 s, white accel noise {vib:.2f} g (2 axes: x sqrt 2), deg", pred, meas))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src", "heli_estimator",
                                                  "docs", "steady_state.png"))
    ap.add_argument("--no-batch", action="store_true")
    args = ap.parse_args()
    cfg = EskfConfig()
    sg, sw, sa = cfg.gyro_std, cfg.gyro_bias_walk, cfg.accel_std
    rows = []
    for v in VIB_G:
        r = sa**2 + (v * G0) ** 2
        L = loop(r, sg, sw)
        rows.append((v, L, None, bias_offset(r, sg, sw, 1e-3, 20.0, 40.0), no_bias_state_offset(r, sg, 1e-3)))
    print(f"linearised eskf at rest, one horizontal axis (defaults: gyro_std {sg:.4g} rad/s, bias walk {sw:.3g}, "
          f"accel_std {sa:.3g} m/s^2)")
    print("| vibration g rms | K_theta | tau s | std(theta) deg | DC gain accel offset (deg per m/s^2) | offset 20-40 s per 1e-3 rad/s"
          " bias error, deg | no bias states: offset per 1e-3 rad/s, deg |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for v, L, _, bo, nb in rows[::5]:
        print(f"| {v:.2f} | {L['K_theta']:.3g} | {L['tau']:.1f} | {math.degrees(L['std_theta']):.3f} | "
              f"{math.degrees(L['dc_accel']):.2f} | {math.degrees(bo):.3f} | {math.degrees(nb):.3f} |")
    print(f"accel offset: {math.degrees(1.0 / G0):.2f} deg per m/s^2 = {math.degrees(1e-3):.3f} deg per mg (1 ADXL345 count,"
          f" 3.9 mg: {math.degrees(3.9e-3):.2f} deg), whatever the noise settings")
    for lab, s_g, s_lf in (("main job (fig. 4.13 run: gyro white 0.0069 rad/s, accel 1 s block means x sqrt 50: 0.8-1.0 m/s^2)",
                            0.0069, 0.9), ("same, accel low-frequency noise 0.1 m/s^2", 0.0069, 0.1)):
        print(f"floor per horizontal axis, {lab}: {math.degrees(floor_std(s_g, s_lf)):.3f} deg (correlation time "
              f"{math.sqrt((s_lf / G0) ** 2 * DT / (s_g**2 * DT)):.1f} s)")
    print("\nmain job, still board (estimator_main_job.py --still-board 0.8), tilt RMS in steady state, predicted:")
    for lab, v in main_job_prediction(cfg):
        print(f"  {lab}: {v:.3f} deg")
    checks = [] if args.no_batch else batch_checks(cfg)
    if checks:
        print("\nbatch checks (heli_estimator.batch.estimate, family static seed 0, exact calibration):")
        print("| check | linear prediction | batch |")
        print("|---|---:|---:|")
        for name, p, m in checks:
            print(f"| {name} | {p:.3f} | {m:.3f} |")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
    v = np.array([r[0] for r in rows])
    axs[0].semilogy(v, [r[1]["tau"] for r in rows], "b", label="eskf defaults, R = adaptive (per-sample variance)")
    axs[0].set_xlabel("vibration (g rms per axis)")
    axs[0].set_ylabel("loop time constant (s)")
    axs[0].legend(fontsize=8)
    axs[1].plot(v, [math.degrees(r[1]["std_theta"]) for r in rows], "b", label="std(dtheta) per axis (DARE)")
    axs[1].plot(v, [abs(math.degrees(r[3])) for r in rows], "b--", label="|offset| 20-40 s per 1e-3 rad/s bias error")
    axs[1].plot(v, [math.degrees(r[4]) for r in rows], "r:", label="same, no bias states")
    pts = [(float(n.split("noise ")[1].split(" g")[0]), m) for n, _, m in checks if "white accel" in n]
    if pts:
        axs[1].plot([p[0] for p in pts], [p[1] / math.sqrt(2.0) for p in pts], "ko", label="batch: tilt RMS / sqrt 2")
    axs[1].set_xlabel("vibration (g rms per axis)")
    axs[1].set_ylabel("deg")
    axs[1].set_ylim(0, 1.0)
    axs[1].legend(fontsize=7)
    da = np.linspace(0, 0.1, 11)
    axs[2].plot(da * 1000 / G0, np.degrees(da / G0), "b", label="any gains: da / g")
    acc = [(n, p, m) for n, p, m in checks if "accel offset" in n]
    for _, _p, m in acc:
        axs[2].plot([0.05 * 1000 / G0], [m], "ko", label="batch")
    axs[2].set_xlabel("accelerometer offset perpendicular to g (mg)")
    axs[2].set_ylabel("tilt offset at rest (deg)")
    axs[2].legend(fontsize=8)
    fig.suptitle("eskf at rest, linearised (DARE) vs batch: bench/estimator_steady_state.py", fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    fig.savefig(args.out, dpi=90)
    print(f"\nplot: {os.path.relpath(args.out)}")


if __name__ == "__main__":
    main()
