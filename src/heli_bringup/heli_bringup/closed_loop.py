"""Closed loop on the plant core (thesis section 4.6, fig. 4.11), no ROS.

The controller side is exactly what pid_node runs (same Pid, driver, profile and the same
params file); the plant is heli_model_sim.model.HeliModel (fixed RK4 step, FLU attitude).
Timing as in the lockstep graph: attitude sample k -> command stamped k -> the plant
integrates [k, k+1] with it (zero-order hold, Ts = 20 ms).

    python -m heli_bringup.closed_loop [--tuned | --params FILE ...] [--set roll.p=50.0 ...]

prints the per-step table (overshoot, 5 % settling time, steady-state error) of
src/heli_controller/README.md. It lives in heli_bringup, the package that may import both
the plant (heli_model_sim) and the controller (heli_controller).
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from heli_controller.config import driver_of, gains_of, load_params, tuned_params
from heli_controller.driver import drive
from heli_controller.pid import Pid
from heli_controller.profiles import FIG_4_13, StepProfile
from heli_model_sim.model import HeliModel, load_model_params
from heli_msgs_py.channels import AXES

DEG = math.pi / 180.0
SS_WINDOW = 1.0  # s: steady-state error = max |error| over the last second before the next step


@dataclass
class Run:
    """Sampled closed-loop history (rad, FLU; u = [U_col, U_lat, U_lon, U_ped])."""

    t: np.ndarray  # (N,) s since the profile start
    ref: np.ndarray  # (N, 3)
    rpy: np.ndarray  # (N, 3)
    u: np.ndarray  # (N, 4)
    saturated: np.ndarray  # (N, 3) bool
    terms: np.ndarray  # (N, 3, 3): axis x (P, I, D) terms of the PID output
    wall_s: float


@dataclass(frozen=True)
class StepMetric:
    """Response of one axis to one reference step (angles in deg, times in s)."""

    axis: str
    t_step: float
    ref_from: float
    ref_to: float
    overshoot_pct: float  # peak beyond the new reference, % of the step size
    settling_s: float  # 5 % band (of the step size) entered for good; inf if never in the window
    ss_error: float  # max |ref - y| over the last SS_WINDOW s of the window
    window_s: float

    @property
    def settled(self) -> bool:
        """Inside the 5 % band for good before the steady-state second of the window."""
        return self.settling_s <= self.window_s - SS_WINDOW


def simulate(
    values: dict[str, Any] | None = None,
    profile: StepProfile = FIG_4_13,
    ts: float = 0.02,
    dt: float = 0.002,
    t_end: float | None = None,
    model_params: Any = None,
) -> Run:
    """Run the PIDs + driver (params dict as pid_node's, default config/pid.yaml) on HeliModel."""
    values = values if values is not None else load_params()
    drv = driver_of(values)
    pids = [Pid(gains_of(values, a, drv)) for a in AXES]
    m = HeliModel(model_params if model_params is not None else load_model_params(), dt=dt)
    m.reset(rpy=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0))
    n = round((t_end if t_end is not None else profile.duration) / ts) + 1
    t = np.arange(n) * ts
    ref = np.zeros((n, 3))
    rpy = np.zeros((n, 3))
    u = np.zeros((n, 4))
    sat = np.zeros((n, 3), dtype=bool)
    terms = np.zeros((n, 3, 3))
    w0 = time.perf_counter()
    for k in range(n):
        y = np.asarray(m.rpy, dtype=float)
        r = profile.at(t[k])
        outs = [pid.update(float(r[i]), float(y[i]), ts) for i, pid in enumerate(pids)]
        uk, lim = drive(drv, *(o.output for o in outs))
        ref[k], rpy[k], u[k] = r, y, uk
        sat[k] = [o.saturated or li for o, li in zip(outs, lim, strict=True)]
        terms[k] = [(o.p, o.i, o.d) for o in outs]
        if not np.all(np.isfinite(y)):
            rpy[k:] = np.nan  # diverged: every later metric is NaN and fails
            break
        if k < n - 1:
            m.step(uk, duration=ts)
    return Run(t, ref, rpy, u, sat, terms, time.perf_counter() - w0)


def step_metrics(run: Run, profile: StepProfile = FIG_4_13, band: float = 0.05) -> list[StepMetric]:
    """Overshoot, 5 % settling and steady-state error of every reference step of every axis.

    The window of a step ends at the next change of the same axis' reference (or at the end
    of the run); steps of the other axes inside it are disturbances the loop must reject.
    Yaw errors are wrapped.
    """
    t_end = float(run.t[-1])
    out = []
    for i, axis in enumerate(AXES):
        for ts in profile.step_times(i):
            later = [c for c in profile.step_times(i) if c > ts]
            te = later[0] if later else t_end
            sel = (run.t >= ts) & (run.t < te)
            r0 = profile.at(ts - 1e-9)[i]
            r1 = profile.at(ts)[i]
            e = np.angle(np.exp(1j * (run.rpy[sel, i] - r1)))  # y - r1, wrapped
            step = r1 - r0
            over = max(0.0, float(np.max(e * np.sign(step)))) / abs(step) * 100.0
            outside = np.nonzero(np.abs(e) > band * abs(step))[0]
            tt = run.t[sel]
            if outside.size == 0:
                settle = 0.0
            elif outside[-1] == e.size - 1:
                settle = math.inf
            else:
                settle = float(tt[outside[-1] + 1] - ts)
            last = tt >= te - SS_WINDOW
            ss = float(np.max(np.abs(e[last]))) / DEG
            out.append(StepMetric(axis, ts, r0 / DEG, r1 / DEG, over, settle, ss, te - ts))
    return sorted(out, key=lambda s: (s.t_step, AXES.index(s.axis)))


def coupling(run: Run, profile: StepProfile = FIG_4_13, cause: str = "yaw", effect: str = "roll") -> tuple[float, float, float]:
    """Coupling of the first ``cause`` step into ``effect``: (t_step, peak |error| deg, final |error| deg)."""
    ic, ie = AXES.index(cause), AXES.index(effect)
    ts = profile.step_times(ic)[0]
    changes = sorted({c for i in range(3) for c in profile.step_times(i) if c > ts})
    te = changes[0] if changes else float(run.t[-1])
    sel = (run.t >= ts) & (run.t < te)
    e = np.abs(run.ref[sel, ie] - run.rpy[sel, ie]) / DEG
    last = run.t[sel] >= te - SS_WINDOW
    return ts, float(np.max(e)), float(np.max(e[last]))


def slowest_mode(kp: float, ki: float, kd: float, k: float, a: float = 0.0) -> complex:
    """Slowest closed-loop pole (rad/s) of a PID (derivative on error or measurement: same poles)
    around the yaw plant of the heading-hold model, psi'' = k U - a psi' (k = driver gain x
    yaw acceleration per unit U_ped, a = viscous friction / J): roots of
    s^2 (s + a) + k (Kd s^2 + Kp s + Ki). For k -> inf they tend to the PID zeros
    Kd s^2 + Kp s + Ki = 0, which no driver scaling can move."""
    r = np.roots([1.0, a + k * kd, k * kp, k * ki])
    return complex(r[np.argmax(r.real)])


def table(metrics: list[StepMetric]) -> str:
    """Markdown table of the step metrics."""
    lines = [
        "| axis | t step (s) | ref FLU (deg) | overshoot (%) | settling 5 % (s) | ss error (deg) | settled, < 0.5 deg |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in metrics:
        lines.append(
            f"| {s.axis} | {s.t_step:.1f} | {s.ref_from:+.1f} -> {s.ref_to:+.1f} | {s.overshoot_pct:.1f} | "
            f"{s.settling_s:.2f} | {s.ss_error:.3f} | {'yes' if s.settled and s.ss_error < 0.5 else 'NO'} |"
        )
    return "\n".join(lines)


def _parse_set(items: list[str], values: dict[str, Any]) -> dict[str, Any]:
    v = dict(values)
    for it in items:
        k, _, s = it.partition("=")
        if k not in v:
            raise SystemExit(f"unknown parameter {k!r}")
        v[k] = type(v[k])(s) if not isinstance(v[k], str) else s
    return v


def main(argv: list[str] | None = None) -> None:
    """Print the fig. 4.13 closed-loop table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", nargs="+", default=[], help="params files, later override earlier (default: config/pid.yaml)")
    ap.add_argument("--tuned", action="store_true", help="config/pid.yaml + config/pid_tuned.yaml")
    ap.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE", help="override parameters")
    a = ap.parse_args(argv)
    values = tuned_params() if a.tuned else load_params(*a.params)
    values = _parse_set(a.set, values)
    run = simulate(values)
    print(table(step_metrics(run)))
    ts, peak, final = coupling(run)
    print(f"\nyaw step at t = {ts:.0f} s -> roll: peak |error| {peak:.3f} deg, last-second |error| {final:.3f} deg")
    umax = np.max(np.abs(run.u[:, 1:]), axis=0)
    print(
        f"max |U_lat|, |U_lon|, |U_ped| = {umax[0]:.4f}, {umax[1]:.4f}, {umax[2]:.4f}; "
        f"saturated samples roll/pitch/yaw = {run.saturated.sum(axis=0).tolist()}"
    )
    print(f"simulated {run.t[-1]:.1f} s in {run.wall_s:.1f} s wall")


if __name__ == "__main__":
    main()
