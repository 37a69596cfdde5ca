"""Closed loop on the plant core (thesis section 4.6, fig. 4.11), no ROS.

The controller side is exactly what pid_node runs: any controller.type
(heli_controller.controller.make_controller on the same params files: PID, LQR), fed the
true FLU attitude and body rates; the plant is heli_model_sim.model.HeliModel (fixed RK4
step). Timing as in the lockstep graph: attitude sample k -> command stamped k -> the plant
integrates [k, k+1] with it (zero-order hold, Ts = 20 ms).

    python -m heli_bringup.closed_loop [--tuned | --params FILE ...] [--controller lqr] [--set roll.p=50.0 ...]

prints the per-step table (thesis 2.7 criteria of heli_bringup.metrics, the same the review
computes: e_ss, overshoot, 5 % settling time, control effort) of src/heli_controller/README.md.
It lives in heli_bringup, the package that may import both
the plant (heli_model_sim) and the controller (heli_controller).

Options of :func:`simulate` for the real graph's conditions (the tuner, heli_bringup.tuning, uses them;
the defaults are the idealised loop above): ``delay_s`` (the command computed from sample k acts
from t_k + delay_s: one sample period = the thesis' N3 = N1 + 1 timing, the hardware's; 0 = lockstep),
``sensors`` (:class:`Sensors`: the simulated SEN-10724 with the plant's noise and rotor vibration
(sen10724_sim.yaml) -> calibration -> the estimator objects the estimator node runs
(heli_estimator.registry.make_estimator) -> the controller gets the estimate and the measured gyro
rates, as controller_node does with ``rates.source: imu``; the gimbal held for ``hold_s`` while it
aligns, as sim_plant.yaml / sim_cekf.yaml) and ``model_params`` (a perturbed or fitted model).
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from heli_bringup import metrics as M
from heli_controller.config import load_params, tuned_params
from heli_controller.controller import make_controller, types
from heli_controller.driver import AXIS_CHANNEL
from heli_controller.profiles import FIG_4_13, StepProfile
from heli_model_sim.model import HeliModel, load_model_params
from heli_msgs_py.channels import AXES
from heli_msgs_py.quaternion import to_euler_zyx
from heli_msgs_py.units import RAD_PER_DEG

SS_WINDOW = 1.0  # s: the steady state is the last second of a step's window (metrics.step_metrics)
SS_LIMIT_DEG = 0.5  # the closed-loop criterion: every step settled and |e_ss| < 0.5 deg


@dataclass
class Run:
    """Sampled closed-loop history (rad, FLU; u = [U_col, U_lat, U_lon, U_ped])."""

    t: np.ndarray  # (N,) s since the profile start
    ref: np.ndarray  # (N, 3)
    rpy: np.ndarray  # (N, 3)
    u: np.ndarray  # (N, 4)
    saturated: np.ndarray  # (N, 3) bool
    terms: np.ndarray  # (N, 3, 3): axis x (p, i, d) fields of the controller state (PID terms; LQR parts)
    wall_s: float
    rates: np.ndarray | None = None  # (N, 3) FLU body rates fed to the controller, rad/s
    seen: np.ndarray | None = None  # (N, 3) attitude the controller was fed (the estimate with ``sensors``; else = rpy)


SIM_ESKF = {"eskf.level_reference": True, "eskf.accel_noise_from_window": True}  # config/sim_cekf.yaml (issue 27)


@dataclass(frozen=True)
class Sensors:
    """The estimator in the loop: simulated board -> calibration -> estimator (module docstring).

    ``estimator``: the estimator node's parameter dict (estimator.type, common fields, <type>.*;
    {} = the defaults, with sim_cekf.yaml's ``SIM_ESKF``); ``alignment_samples`` and the hold
    default to sim_cekf.yaml / sim_plant.yaml's (100 samples, 2 s). ``sensor_file``: '' = heli_model_sim's
    sen10724_sim.yaml. ``vibration``: the rotor's vibration on (plant_node with rotors_on). ``seed``: the
    board's noise sequence."""

    estimator: tuple[tuple[str, Any], ...] = ()
    sensor_file: str = ""
    seed: int = 0
    vibration: bool = True
    noise: bool = True
    hold_s: float = 2.0
    alignment_samples: int = 100

    @classmethod
    def of(cls, estimator: dict[str, Any] | None = None, **kw: Any) -> Sensors:
        """Sensors with an estimator parameter dict."""
        return cls(tuple(sorted((estimator or {}).items())), **kw)

    def build(self, mp: Any) -> tuple[Any, Any, Any]:
        """(simulated board, calibration, estimator) for model ``mp`` (the board's offset from the pivot: imu_position)."""
        from heli_estimator.registry import make_estimator
        from heli_model_sim import zdown
        from heli_model_sim.model_params import default_sensor_file
        from heli_msgs_py.sen10724_sim import SimulatedSen10724, load_sensor_config

        board, noise = load_sensor_config(self.sensor_file or default_sensor_file())
        sensor = SimulatedSen10724(board, noise, seed=self.seed, noise_enabled=self.noise, imu_position=zdown.vec(mp.imu_position))
        # as sim_cekf.yaml (the graph's scenario file): the rig frame z along gravity, the adaptive accel
        # noise from the window's vibration
        est = make_estimator({"alignment_samples": self.alignment_samples, **SIM_ESKF, **dict(self.estimator)})
        return sensor, board, est


def simulate(
    values: dict[str, Any] | None = None,
    profile: StepProfile = FIG_4_13,
    ts: float = 0.02,
    dt: float = 0.002,
    t_end: float | None = None,
    model_params: Any = None,
    collective: float | None = None,
    delay_s: float = 0.0,
    sensors: Sensors | None = None,
    limits: Any = None,
) -> Run:
    """Run the controller of ``values`` (pid_node's parameter dict, default config/pid.yaml;
    ``controller.type`` picks the implementation) on HeliModel; U_col held at ``collective``
    (None: the model's hover_collective, as launch_rig sets it). ``delay_s`` (s, >= 0): the command
    of sample k acts from t_k + delay_s (0: over [t_k, t_k+1], the lockstep graph). ``sensors``: the
    estimator in the loop (None: the controller is fed the true attitude and rates). ``limits``:
    heli_msgs_py.actuator_limits (the plant's input saturation) when ``sensors`` or ``delay_s`` is
    given (default: the project's file); the idealised default loop keeps the controller's own limits."""
    mp = model_params if model_params is not None else load_model_params()
    values = {**(values if values is not None else load_params()),
              "driver.collective": mp.hover_collective if collective is None else float(collective)}
    if not (0.0 <= delay_s < math.inf):
        raise ValueError(f"delay_s must be finite and >= 0, got {delay_s}")
    ctl = make_controller(values)
    m = HeliModel(mp, dt=dt)
    m.reset(rpy=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0))
    n = round((t_end if t_end is not None else profile.duration) / ts) + 1
    t = np.arange(n) * ts
    ref = np.zeros((n, 3))
    rpy = np.zeros((n, 3))
    seen = np.zeros((n, 3))
    u = np.zeros((n, 4))
    sat = np.zeros((n, 3), dtype=bool)
    terms = np.zeros((n, 3, 3))
    rates = np.zeros((n, 3))
    real = sensors is not None or delay_s > 0.0
    if real:
        from heli_msgs_py import actuator_limits

        lim = limits if limits is not None else actuator_limits.load()
    board = sensor = est = None
    if sensors is not None:
        sensor, board, est = sensors.build(mp)
    spin = mp.rotor_speed if sensors is not None and sensors.vibration else 0.0
    # commands waiting to act: (time from which it acts, U); the first acts from t = 0
    pending: list[tuple[float, np.ndarray]] = []
    active = np.array([values["driver.collective"], 0.0, 0.0, 0.0])
    w0 = time.perf_counter()
    for k in range(n):
        y = np.asarray(m.rpy, dtype=float)
        w = np.asarray(m.rates, dtype=float)
        r = profile.at(t[k])
        if not np.all(np.isfinite(y)):
            rpy[k:] = np.nan  # diverged: every later metric is NaN and fails
            break
        ym, wm = y, w
        if sensors is not None:
            m.held = t[k] < sensors.hold_s - 1e-9
            raw = sensor.sample(ts, m.rates, m.specific_force, m.magnetic_field, rotor_speed=spin)
            g, a, mg = board.raw_to_si(raw)
            q, _, _ = est.step(float(t[k]), g.tolist(), a.tolist(), mg.tolist())
            ym, wm = to_euler_zyx(np.asarray(q, dtype=float), check=False), np.asarray(g, dtype=float)
        uk = ctl.update(r, ym, wm, ts)
        st = np.asarray(ctl.state_values(), dtype=float).reshape(len(AXES), -1)  # PID_STATE_FIELDS per axis
        ref[k], rpy[k], u[k], rates[k], seen[k] = r, y, uk, wm, ym
        sat[k] = st[:, 7] != 0.0
        terms[k] = st[:, 3:6]
        if k == n - 1:
            break
        if not real:
            m.step(uk, duration=ts)
            continue
        pending.append((t[k] + delay_s, np.asarray(lim.saturate(uk)[0], dtype=float)))
        t0, t1 = t[k], t[k] + ts
        while t0 < t1 - 1e-12:  # [t_k, t_k+1] in pieces, each with the command acting then
            while pending and pending[0][0] <= t0 + 1e-12:
                active = pending.pop(0)[1]
            t_next = min(t1, pending[0][0]) if pending else t1
            m.step(active, duration=t_next - t0)
            t0 = t_next
        m.time = t1
    return Run(t, ref, rpy, u, sat, terms, time.perf_counter() - w0, rates, seen)


def step_metrics(run: Run, profile: StepProfile = FIG_4_13, band: float = 0.05) -> list[M.StepMetrics]:
    """The thesis 2.7 criteria (heli_bringup.metrics.axis_steps, as the review) of every
    reference step of every axis, in time order; the first segment of each axis (from the
    run's start, no reference change) is not a step. ``profile`` is not needed (the steps are the reference changes); kept for
    callers that pass it."""
    out = []
    for i, axis in enumerate(AXES):
        u = run.u[:, AXIS_CHANNEL[axis]] if run.u is not None else None
        out += [s for s in M.axis_steps(axis, run.t, run.ref[:, i], run.rpy[:, i], u, ss_window=SS_WINDOW, band=band)
                if s.index > 0 and math.isfinite(s.overshoot)]
    return sorted(out, key=lambda s: (s.t_start, AXES.index(s.axis)))


def coupling(run: Run, profile: StepProfile = FIG_4_13, cause: str = "yaw", effect: str = "roll") -> tuple[float, float, float]:
    """Coupling of the first ``cause`` step into ``effect``: (t_step, peak |error| deg, final |error| deg)."""
    ic, ie = AXES.index(cause), AXES.index(effect)
    ts = profile.step_times(ic)[0]
    changes = sorted({c for i in range(3) for c in profile.step_times(i) if c > ts})
    te = changes[0] if changes else float(run.t[-1])
    sel = (run.t >= ts) & (run.t < te)
    e = np.abs(run.ref[sel, ie] - run.rpy[sel, ie]) / RAD_PER_DEG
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


def table(metrics: list[M.StepMetrics], max_ess: float = SS_LIMIT_DEG) -> str:
    """Markdown table of the step metrics (deg, s; effort in model-input units)."""
    lines = [
        "| axis | t step (s) | ref FLU (deg) | e_ss (deg) | overshoot (%) | settling 5 % (s) | effort RMS (U) | effort TV (U) | "
        f"settled, abs(e_ss) < {max_ess:g} deg |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in metrics:
        lines.append(
            f"| {s.axis} | {s.t_start:.1f} | {s.ref_before:+.1f} -> {s.ref:+.1f} | {s.ess:+.3f} | {s.overshoot_pct:.1f} | "
            f"{s.settling_time:.2f} | {s.effort_rms:.4f} | {s.effort_tv:.3f} | {'yes' if s.meets(max_ess) else 'NO'} |"
        )
    return "\n".join(lines)


def _parse_set(items: list[str], values: dict[str, Any]) -> dict[str, Any]:
    v = dict(values)
    for it in items:
        k, _, s = it.partition("=")
        if k not in v:
            raise SystemExit(f"unknown parameter {k!r}")
        if isinstance(v[k], str):
            v[k] = s
        elif isinstance(v[k], list):  # e.g. lqr.q_rates=[20.0,20.0,20.0]
            v[k] = [float(x) for x in yaml.safe_load(s)]
        else:
            v[k] = type(v[k])(s)
    return v


def main(argv: list[str] | None = None) -> None:
    """Print the fig. 4.13 closed-loop table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", nargs="+", default=[], help="params files, later override earlier (default: config/pid.yaml)")
    ap.add_argument("--tuned", action="store_true", help="config/pid.yaml + config/pid_tuned.yaml")
    ap.add_argument("--controller", default="", help=f"controller.type ({', '.join(types())}; default: the params files')")
    ap.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE", help="override parameters")
    ap.add_argument("--compare", default="", metavar="TYPE,TYPE", help="side-by-side table of these controller types (e.g. pid,lqr)")
    a = ap.parse_args(argv)
    values = tuned_params() if a.tuned else load_params(*a.params)
    if a.compare:
        runs = {}
        for name in a.compare.split(","):
            v = _parse_set(a.set, {**values, "controller.type": name})
            runs[name] = [s.as_dict() for s in step_metrics(simulate(v))]
        print(M.compare_table(runs, SS_LIMIT_DEG))
        return
    if a.controller:
        values["controller.type"] = a.controller
    values = _parse_set(a.set, values)
    given = any(s.partition("=")[0] == "driver.collective" for s in a.set)  # else the model's hover
    run = simulate(values, collective=values["driver.collective"] if given else None)
    ms = step_metrics(run)
    print(table(ms))
    print(f"\nall {len(ms)} steps settled with abs(e_ss) < {SS_LIMIT_DEG} deg: {all(s.meets(SS_LIMIT_DEG) for s in ms)}")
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
