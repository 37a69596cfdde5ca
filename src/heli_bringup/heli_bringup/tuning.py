"""Gains that meet a performance spec (issue 24): knobs, model uncertainty, margins, objective, search — no rclpy.

The tuner (heli_bringup.tune, the CLI) drives this module:

    ks = knobs("pid", values)                                 # the tunable gains of a controller type
    models = uncertainty(base, n=4)                           # nominal + perturbed models (or sysid_models)
    res = search(values, ks, models, spec)                    # linear first pass, then the nonlinear check

*Knobs* are the positive float gains of a controller type, searched on log scale: ``<axis>.p/i/d``
for pid, the per-axis elements of ``lqr.q_attitude / q_rates / q_integral / r`` for lqr, and for any
other registered type every float (or 3-list of floats, one per axis) of its own ``<type>.*`` specs
with a default > 0 and a published range. A knob belongs to an axis when its name starts with the
axis or it is element j of a 3-list; the search tunes the axes in turn.

*Models*: the nominal one and samples of its uncertainty: +-``rel`` (20 %) uniform on inertia,
friction and flapping (:data:`UNCERTAIN`) without sysid; with a sysid folder, its fitted parameters
drawn from their 95 % intervals (normal, sd = half-width / 1.96, cut at the interval), the held ones
at their value. Every evaluation scores every model and takes the worst (plus a little of the mean).

*Evaluations.* (1) The linear pass: the controller objects themselves (make_controller) on the
hover linearisation of each model (heli_model_sim.linearize, viscous friction in, Coulomb friction
out) discretised with a zero-order hold, the one-sample command delay and the actuator limits; one
step experiment per axis (:func:`axis_profile`: the axis' small and large fig. 4.13 steps, 10 s each).
About 10-20 ms each. (2) The nonlinear check: heli_bringup.closed_loop with the estimator in the
loop (board noise and vibration), the same delay, on the same experiments; a short Nelder-Mead on it
refines an axis the linear pass got wrong. (3) The final check: the full fig. 4.13 profile, nonlinear,
estimator in the loop, on every model. The step criteria are measured on the attitude the controller
sees (the estimate; heli_bringup.perf_spec), e_ss against ground truth is reported beside.

*Margins* per loop (broken at that loop's actuator input, the other loops closed) on the
linearisation with the delay: the controller's frequency response is measured from its impulse
responses (any controller type, no formula of it needed), the plant's from (A, B).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from heli_bringup import closed_loop as CL
from heli_bringup import metrics as M
from heli_bringup import perf_spec as PS
from heli_controller.controller import controller_class, make_controller
from heli_controller.driver import AXIS_CHANNEL
from heli_controller.profiles import FIG_4_13, StepProfile
from heli_model_sim.model_params import ModelParams
from heli_msgs_py import actuator_limits
from heli_msgs_py.channels import AXES
from heli_msgs_py.units import RAD_PER_DEG

TS = 0.02  # s, the graph's sample period
HOLD_S = 2.0  # s, gimbal held while the estimator aligns (sim_plant.yaml hold_s)
# model parameters perturbed without sysid (ModelParams field, element or None): inertia, friction, flapping
UNCERTAIN: tuple[tuple[str, int | None], ...] = (
    ("inertia_cg", 0), ("inertia_cg", 1), ("inertia_cg", 2),
    ("coulomb", 0), ("coulomb", 1), ("coulomb", 2), ("viscous", 0), ("viscous", 1), ("viscous", 2),
    ("tau_f", None), ("tau_s", None), ("a_lon", None), ("a_c", None), ("b_lat", None), ("b_d", None),
    ("c_lon", None), ("d_lat", None),
)
LIST_AXES = 3  # a list parameter of 3 floats holds one value per axis (roll, pitch, yaw)


# ----------------------------------------------------------------------------- knobs
@dataclass(frozen=True)
class Knob:
    """One tunable gain: parameter ``name`` (element ``index`` of a list parameter), its axis, bounds (> 0)."""

    name: str
    index: int | None
    axis: str | None
    lo: float
    hi: float

    @property
    def label(self) -> str:
        return self.name if self.index is None else f"{self.name}[{self.index}]"

    def get(self, values: dict[str, Any]) -> float:
        v = values[self.name]
        return float(v if self.index is None else v[self.index])


PRESETS: dict[str, tuple[str, ...]] = {
    "pid": tuple(f"{a}.{g}" for a in AXES for g in ("p", "i", "d")),
    "lqr": ("lqr.q_attitude", "lqr.q_rates", "lqr.q_integral", "lqr.r"),
}
MIN_GAIN = 1e-2  # lower search bound of a gain whose published range starts at 0 (log scale needs > 0)


def knobs(ctype: str, values: dict[str, Any], names: Sequence[str] | None = None) -> list[Knob]:
    """The tunable gains of controller type ``ctype`` (module docstring); ``names`` overrides the preset.
    ValueError when the type has none (or a name is not a float parameter of it)."""
    specs = {s.name: s for s in controller_class(ctype).specs()}
    if names is None:
        names = PRESETS.get(ctype) or tuple(n for n, s in specs.items() if n.startswith(f"{ctype}.") and _tunable(s))
    out: list[Knob] = []
    for n in names:
        s = specs.get(n)
        if s is None or not _tunable(s):
            raise ValueError(f"{n!r} is not a tunable float gain of controller type {ctype!r}")
        if n.endswith(FILTER_SUFFIX) or n == LQR_RATE_FILTER:
            lo, hi = FILTER_RANGE
        elif any(n.endswith(sfx) for sfx in LEAD_RANGES):
            lo, hi = next(r for sfx, r in LEAD_RANGES.items() if n.endswith(sfx))
        elif n == LQR_PREFILTER:
            lo, hi = PREFILTER_RANGE
        else:
            lo, hi = s.bounds
            lo = max(lo, MIN_GAIN if lo <= 0 else lo)
        if isinstance(s.default, list):
            out += [Knob(n, j, AXES[j], lo, hi) for j in range(LIST_AXES)]
        else:
            axis = next((a for a in AXES if n.startswith(f"{a}.")), None)
            out.append(Knob(n, None, axis, lo, hi))
    if not out:
        raise ValueError(f"controller type {ctype!r} exposes no tunable float gains (specs() with a range)")
    return out


FILTER_SUFFIX = ".derivative_filter_time_constant"  # the PID's D filter tau (default 0): a knob when named (tune --filter)
FILTER_RANGE = (1e-3, 0.1)  # s: log-scale search range of a D filter knob (1 ms ~ the raw difference at Ts = 20 ms)
LQR_RATE_FILTER = "lqr.rate_filter_time_constant"  # the LQR's low-pass of the measured rates (default 50 ms): one knob, every axis
LQR_PREFILTER = "lqr.reference_filter_time_constant"  # the LQR's reference low-pass (default 0): one knob, every axis (tune --prefilter)
PREFILTER_RANGE = (1e-2, 1.0)  # s: log-scale search range (10 ms ~ none at Ts = 20 ms; 1 s: 3 tau already > the 2.5 s settling)


# the PID's lead (T s + 1) / (a T s + 1) on its output and its setpoint weight b (heli_controller pid.py; tune --lead):
# knob suffix -> log-scale search range. T from 20 ms (~ none at Ts = 20 ms) to 2 s (the flybar's lag is 0.3 s), a from
# 0.02 (high-frequency gain 50) to 0.8, b from 0.02 (P on -y alone, I-PD) to 1 (P on the error)
LEAD_RANGES: dict[str, tuple[float, float]] = {".lead_time_constant": (0.02, 2.0), ".lead_ratio": (0.02, 0.8),
                                                ".setpoint_weight": (0.02, 1.0)}
LEAD_START_S = 0.3  # s: tune --lead's starting T where the params have none (the flybar's time constant)
LEAD_AXES: tuple[str, ...] = ("roll", "pitch")  # tune --lead's default axes: those behind the flybar's lag


def lead_knobs(values: dict[str, Any], axes: Sequence[str] = LEAD_AXES) -> list[str]:
    """The pid's lead and setpoint-weight parameters of ``axes`` as knob names (those ``values`` holds: yaw has no
    setpoint weight)."""
    return [f"{a}{sfx}" for a in axes for sfx in LEAD_RANGES if f"{a}{sfx}" in values]


def filter_knobs(values: dict[str, Any], axes: Sequence[str] = AXES) -> list[str]:
    """The filter time constants as knob names: the pid's D filters of ``axes``
    (``<axis>.derivative_filter_time_constant``), the lqr's rate filter (one for every axis)."""
    if values.get("controller.type") == "lqr":
        return [LQR_RATE_FILTER] if LQR_RATE_FILTER in values else []
    return [f"{a}{FILTER_SUFFIX}" for a in axes if f"{a}{FILTER_SUFFIX}" in values]


def prefilter_knobs(values: dict[str, Any]) -> list[str]:
    """The reference prefilter's time constant as a knob name: the lqr's (one for every axis, tuned with the first
    axis' knobs: a slower yaw reference is what eases roll's coupling), none for another type."""
    return [LQR_PREFILTER] if values.get("controller.type") == "lqr" and LQR_PREFILTER in values else []


def _tunable(s: Any) -> bool:
    if s.name.endswith(FILTER_SUFFIX) or s.name in (LQR_RATE_FILTER, LQR_PREFILTER) or any(s.name.endswith(x) for x in LEAD_RANGES):
        return True  # default 0 (no filter, no lead) or a ratio: searched on FILTER_RANGE / PREFILTER_RANGE / LEAD_RANGES
    d = s.default
    ok = (isinstance(d, float) and d > 0) or (isinstance(d, list) and len(d) == LIST_AXES
                                             and all(isinstance(x, float) and x > 0 for x in d))
    return bool(ok) and not s.read_only and s.bounds is not None


def with_gains(values: dict[str, Any], ks: Sequence[Knob], x: Sequence[float]) -> dict[str, Any]:
    """``values`` with knob k set to exp(x[k]) (clipped to its bounds)."""
    v = dict(values)
    for k, xi in zip(ks, x, strict=True):
        g = float(np.clip(math.exp(float(xi)), k.lo, k.hi))
        if k.index is None:
            v[k.name] = g
        else:
            lst = list(v[k.name])
            lst[k.index] = g
            v[k.name] = lst
    return v


def log_gains(values: dict[str, Any], ks: Sequence[Knob]) -> np.ndarray:
    """x = log of the knobs' values (each clipped into its bounds first)."""
    return np.array([math.log(min(max(k.get(values), k.lo), k.hi)) for k in ks])


AXIS_MODES: tuple[str, ...] = ("derivative_on",)  # per-axis settings the tuned gains of that axis depend on
LQR_DESIGN_DELAY = "lqr.design_delay_samples"  # the lqr's design delay (default 0; tune --design-delay: 1)
LQR_RATE_FEEDFORWARD = "lqr.reference_rate_feedforward"  # the prefiltered reference's rate as the rates' reference
# (default false; tune --rate-feedforward: true, the prefilter starting at RATE_FEEDFORWARD_PREFILTER_S where it is off)
RATE_FEEDFORWARD_PREFILTER_S = 0.4  # s: 3 tau = 1.2 s, inside the 2.5 s settling (a 40 deg yaw step)
SETTINGS: tuple[str, ...] = (LQR_DESIGN_DELAY, LQR_RATE_FEEDFORWARD, LQR_PREFILTER)  # settings of a type every tuned gain
# depends on (a knob when tuned; carried where not default)


def gain_params(values: dict[str, Any], ks: Sequence[Knob]) -> dict[str, Any]:
    """The parameters the knobs touch (whole lists), plus controller.type, plus the tuned axes'
    :data:`AXIS_MODES` that differ from their declared default (gains tuned with ``derivative_on: rate``
    carry it), and the type's :data:`SETTINGS` that do (lqr weights tuned with ``design_delay_samples: 1`` or
    ``reference_rate_feedforward: true``):
    what gains.yaml holds."""
    out = {k.name: values[k.name] for k in ks}
    ctype = values.get("controller.type", "pid")
    specs = {sp.name: sp for sp in controller_class(ctype).specs()}
    modes = [f"{axis}.{m}" for axis in dict.fromkeys(k.axis for k in ks if k.axis) for m in AXIS_MODES]
    for name in (*modes, *SETTINGS):
        if name in specs and name in values and values[name] != specs[name].default:
            out[name] = values[name]
    out["controller.type"] = ctype
    return out


# ----------------------------------------------------------------------------- models
@dataclass(frozen=True)
class Interval:
    """A fitted parameter of sysid: value and 95 % half-width (SI)."""

    value: float
    ci95: float


def set_param(p: ModelParams, name: str, index: int | None, value: float) -> ModelParams:
    """``p`` with field ``name`` (element ``index``) = ``value``."""
    if index is None:
        return replace(p, **{name: float(value)})
    cur = list(getattr(p, name))
    cur[index] = float(value)
    return replace(p, **{name: tuple(cur)})


def get_param(p: ModelParams, name: str, index: int | None) -> float:
    v = getattr(p, name)
    return float(v if index is None else v[index])


def uncertainty(base: ModelParams, n: int = 4, rel: float = 0.2, seed: int = 0) -> list[ModelParams]:
    """Nominal + ``n - 1`` models with every :data:`UNCERTAIN` parameter x U(1 - rel, 1 + rel); the first
    two perturbed ones are the slow corner (inertia and friction up, flapping gains down) and the fast one."""
    rng = np.random.default_rng(seed)
    out = [base]
    for i in range(n - 1):
        p = base
        for name, idx in UNCERTAIN:
            if i < 2:
                up = name in ("inertia_cg", "coulomb", "viscous", "tau_f", "tau_s")
                f = 1.0 + rel if up == (i == 0) else 1.0 - rel
            else:
                f = rng.uniform(1.0 - rel, 1.0 + rel)
            p = set_param(p, name, idx, get_param(p, name, idx) * f)
        out.append(p)
    return out


def sysid_models(base: ModelParams, intervals: dict[str, Interval], n: int = 4, seed: int = 0) -> list[ModelParams]:
    """The fitted twin + ``n - 1`` draws of its fitted parameters from their 95 % intervals
    (normal, sd = half-width / 1.96, cut at +-half-width); keys as sysid's ('inertia_cg.2', 'tau_f')."""
    rng = np.random.default_rng(seed)
    out = [base]
    for _ in range(n - 1):
        p = base
        for key, iv in intervals.items():
            name, _, idx = key.partition(".")
            v = float(np.clip(rng.normal(iv.value, iv.ci95 / 1.96), iv.value - iv.ci95, iv.value + iv.ci95))
            p = set_param(p, name, int(idx) if idx else None, v)
        out.append(p)
    return out


def read_intervals(path: Path) -> dict[str, Interval]:
    """sysid's intervals.yaml -> {key: Interval}; ValueError (one line) unless it holds a 95 % interval per fitted parameter."""
    from heli_msgs_py.yaml_file import load_mapping

    doc = load_mapping(path)
    pars = doc.get("parameters")
    if not isinstance(pars, dict) or not pars:
        raise ValueError(f"{path}: no 'parameters' with 95 % intervals")
    out = {}
    for k, d in pars.items():
        try:
            v, ci = float(d["value"]), float(d["ci95"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"{path}: {k}: expected value and ci95 numbers, got {d!r}") from None
        name = str(k).partition(".")[0]
        if name not in ModelParams.__dataclass_fields__ or not (math.isfinite(v) and math.isfinite(ci) and ci >= 0):
            raise ValueError(f"{path}: {k}: not a model parameter with a finite interval ({d!r})")
        out[str(k)] = Interval(v, ci)
    return out


# ----------------------------------------------------------------------------- controllers
_CACHE: dict[tuple, Any] = {}
_CACHE_SIZE = 4


def fresh_controller(values: dict[str, Any]) -> Any:
    """make_controller(values), built once per distinct parameter set (an LQR design solves a DARE: ~0.1 s)
    and handed out as a deep copy of that unused object: every caller gets its own controller, reset."""
    key = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in values.items()))
    proto = _CACHE.get(key)
    if proto is None:
        proto = make_controller(values)
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = proto
    return copy.deepcopy(proto)


# ----------------------------------------------------------------------------- linear loop
@dataclass(frozen=True)
class LinearLoop:
    """Discrete (ZOH, Ts) hover linearisation of one model: x+ = ad x + bd u + ed (u = U_lat, U_lon, U_ped)."""

    a: np.ndarray
    b: np.ndarray
    ad: np.ndarray
    bd: np.ndarray
    ed: np.ndarray
    collective: float


def linear_loop(p: ModelParams, ts: float = TS) -> LinearLoop:
    """The hover linearisation (heli_model_sim.linearize, viscous friction on, Coulomb off) discretised."""
    from heli_controller.lqr import discretize
    from heli_model_sim.linearize import STATES, flu_derivative, jacobians

    q = replace(p, coulomb=(0.0, 0.0, 0.0))
    f = flu_derivative(q, q.hover_collective, friction_on=True)
    x0, u0 = np.zeros(len(STATES)), np.zeros(3)
    a, b = jacobians(f, x0, u0)
    res = np.asarray(f(x0, u0), dtype=float)
    ad, bde = discretize(a, np.column_stack([b, res]), ts)
    return LinearLoop(a, b, ad, bde[:, :3], bde[:, 3], float(p.hover_collective))


def board_rate_noise(p: ModelParams, n: int, seed: int = 0, ts: float = TS) -> np.ndarray:
    """(n, 3) rad/s: the measured body rates' error of the simulated board (closed_loop.Sensors: SEN-10724 noise,
    the rotor's vibration at ``p``'s rotor speed, the board's calibration) with the gimbal at rest, FLU: what the
    nonlinear check's controller gets on top of the true rates, for the linear pass (Settings.linear_noise)."""
    from heli_model_sim.model import HeliModel

    sensor, board, _ = CL.Sensors(seed=seed).build(p)
    m = HeliModel(p, dt=0.002)
    m.reset(rpy=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0))
    m.held = True
    out = np.zeros((n, 3))
    for k in range(n):
        raw = sensor.sample(ts, m.rates, m.specific_force, m.magnetic_field, rotor_speed=p.rotor_speed)
        out[k] = np.asarray(board.raw_to_si(raw)[0], dtype=float) - m.rates
    return out


def simulate_linear(values: dict[str, Any], lin: LinearLoop, profile: StepProfile, delay: int = 1, ts: float = TS,
                    limits: Any = None, rate_noise: np.ndarray | None = None) -> CL.Run:
    """The controller objects on the linear loop (``delay`` whole samples from sample to action, actuator limits);
    ``rate_noise`` (n, 3) rad/s is added to the rates the controller gets (:func:`board_rate_noise`)."""
    lim = limits if limits is not None else actuator_limits.load()
    lo, hi = np.asarray(lim.lo[1:], dtype=float), np.asarray(lim.hi[1:], dtype=float)
    ctl = fresh_controller({**values, "driver.collective": lin.collective})
    n = round(profile.duration / ts) + 1
    t = np.arange(n) * ts
    x = np.zeros(lin.ad.shape[0])
    ref, y, u = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 4))
    queue = [np.zeros(3)] * delay
    big = 10.0  # rad: diverged
    for k in range(n):
        r = profile.at(t[k])
        uk = ctl.update(r, x[0:3], x[3:6] if rate_noise is None else x[3:6] + rate_noise[k], ts)
        ref[k], y[k], u[k] = r, x[0:3], uk
        queue.append(np.clip(np.asarray(uk[1:], dtype=float), lo, hi))
        act = queue.pop(0)
        x = lin.ad @ x + lin.bd @ act + lin.ed
        if not np.all(np.abs(x[0:3]) < big):
            y[k + 1:] = np.nan
            break
    z = np.zeros((n, 3))
    return CL.Run(t, ref, y, u, z.astype(bool), np.zeros((n, 3, 3)), 0.0, z, y)


# ----------------------------------------------------------------------------- margins
def controller_frf(values: dict[str, Any], w: np.ndarray, ts: float = TS, n: int = 150, eps: float = 1e-4) -> np.ndarray:
    """Frequency response (len(w), 3, 6) of the controller from [roll, pitch, yaw, p, q, r] to
    [U_lat, U_lon, U_ped] at ``w`` rad/s, from its impulse responses (``n`` samples, after one zero
    sample; the tail after n taken as constant: the integral terms); small inputs keep it linear."""
    ctl = fresh_controller(values)
    z0 = np.zeros(3)
    ctl.update(z0, z0, z0, ts)  # primed: the first sample after a reset has no derivative / filter history
    zinv = np.exp(-1j * w * ts)
    powers = zinv[:, None] ** np.arange(n)[None, :]  # (nw, n)
    tail = (zinv**n / (1.0 - zinv))[:, None]
    out = np.zeros((w.size, 3, 6), dtype=complex)
    base = copy.deepcopy(ctl)
    ub = np.array([base.update(z0, z0, z0, ts)[1:] for _ in range(n)])
    for i in range(6 if getattr(ctl, "uses_rates", True) else 3):  # a controller without rates ignores them
        c = copy.deepcopy(ctl)
        m = np.zeros(6)
        m[i] = eps
        h = np.array([c.update(z0, m[:3], m[3:], ts)[1:]] + [c.update(z0, z0, z0, ts)[1:] for _ in range(n - 1)])
        h = (h - ub) / eps
        out[:, :, i] = powers @ h + h[-1][None, :] * tail
    return out


def plant_frf(lin: LinearLoop, w: np.ndarray, ts: float = TS, delay_s: float = TS) -> np.ndarray:
    """Frequency response (len(w), 6, 3) of the discrete plant from u to [roll, pitch, yaw, p, q, r] with the delay."""
    d, v = np.linalg.eig(lin.ad)
    vb = np.linalg.solve(v, lin.bd)  # modal input matrix
    z = np.exp(1j * w * ts)
    g = 1.0 / (z[:, None] - d[None, :])  # (nw, nx)
    out = np.einsum("ij,wj,jk->wik", v[:6], g, vb)
    return out * np.exp(-1j * w * delay_s)[:, None, None]


def loop_margins(kf: np.ndarray, pf: np.ndarray, w: np.ndarray) -> dict[str, tuple[float, float]]:
    """Per loop j (broken at actuator input j, the other loops closed): (gain margin dB, phase margin deg).
    GM: the smallest |20 log10 |L|| where L crosses the negative real axis (an increase or a decrease of the
    loop gain by that much reaches instability; inf: no crossing); PM: 180 - |arg L| at the smallest margin
    of the crossings of |L| = 1 (inf: none). Negative feedback convention: closed loop 1 / (1 + L)."""
    return {axis: _margins(lj) for axis, lj in loop_transfers(kf, pf).items()}


def loop_transfers(kf: np.ndarray, pf: np.ndarray) -> dict[str, np.ndarray]:
    """Per loop j: L_j(w), the loop broken at actuator input j with the other loops closed (:func:`loop_margins`)."""
    mk = np.einsum("wij,wjk->wik", kf, pf)  # u -> u (3 x 3), the controller's sign included
    out: dict[str, np.ndarray] = {}
    for j, axis in enumerate(AXES):
        o = [i for i in range(3) if i != j]
        moo, moj, mjo = mk[:, o][:, :, o], mk[:, o][:, :, [j]], mk[:, [j]][:, :, o]
        out[axis] = -(mk[:, j, j] + (mjo @ np.linalg.solve(np.eye(2)[None] - moo, moj))[:, 0, 0])
    return out


def phase_crossover_w(lj: np.ndarray, w: np.ndarray) -> float:
    """The gain crossover (|L| = 1) that sets the phase margin, rad/s (nan: no crossing)."""
    mag = np.abs(lj)
    best, wc = math.inf, math.nan
    for k in np.flatnonzero(np.sign(mag[:-1] - 1) != np.sign(mag[1:] - 1)):
        f = (mag[k] - 1) / (mag[k] - mag[k + 1])
        z = lj[k] + f * (lj[k + 1] - lj[k])
        pm = 180.0 - abs(math.degrees(math.atan2(z.imag, z.real)))
        if pm < best:
            best, wc = pm, float(w[k] + f * (w[k + 1] - w[k]))
    return wc


def _margins(lj: np.ndarray) -> tuple[float, float]:
    gm, pm = math.inf, math.inf
    im, re = lj.imag, lj.real
    for k in np.flatnonzero(np.sign(im[:-1]) != np.sign(im[1:])):
        f = im[k] / (im[k] - im[k + 1])
        x = re[k] + f * (re[k + 1] - re[k])
        if x < 0:
            gm = min(gm, abs(20 * math.log10(max(-x, 1e-12))))
    mag = np.abs(lj)
    for k in np.flatnonzero(np.sign(mag[:-1] - 1) != np.sign(mag[1:] - 1)):
        f = (mag[k] - 1) / (mag[k] - mag[k + 1])
        z = lj[k] + f * (lj[k + 1] - lj[k])
        pm = min(pm, 180.0 - abs(math.degrees(math.atan2(z.imag, z.real))))
    return gm, pm


FREQS = np.logspace(-2, math.log10(0.999 * math.pi / TS), 300)  # rad/s, up to Nyquist


def margins(values: dict[str, Any], lin: LinearLoop, delay_s: float = TS, w: np.ndarray = FREQS) -> dict[str, tuple[float, float]]:
    """Per-axis (gain margin dB, phase margin deg) of the controller of ``values`` on ``lin``."""
    v = {**values, "driver.collective": lin.collective}
    return loop_margins(controller_frf(v, w), plant_frf(lin, w, delay_s=delay_s), w)


def coulomb_equivalent(p: ModelParams, amplitude_rad: float, w: Sequence[float]) -> ModelParams:
    """``p`` with each axis' viscous friction + the describing function of its Coulomb friction for a sinusoidal
    angle of amplitude ``amplitude_rad`` at ``w[axis]`` rad/s: b_eq = 4 F_c / (pi A w) (the first harmonic of
    F_c sign(theta') for theta' = A w cos(w t), valid while A w >> coulomb_smoothing). Coulomb kept; an axis with
    w nan or <= 0 gets nothing added."""
    if not amplitude_rad > 0:
        raise ValueError(f"amplitude must be > 0 rad, got {amplitude_rad!r}")
    add = [4.0 * fc / (math.pi * amplitude_rad * wi) if math.isfinite(wi) and wi > 0 else 0.0 for fc, wi in zip(p.coulomb, w, strict=True)]
    return replace(p, viscous=tuple(float(b + a) for b, a in zip(p.viscous, add, strict=True)))


def margins_coulomb(values: dict[str, Any], p: ModelParams, amplitude_rad: float, delay_s: float = 0.0,
                    w: np.ndarray = FREQS) -> tuple[dict[str, tuple[float, float]], tuple[float, float, float]]:
    """The margins on the linearisation with :func:`coulomb_equivalent` at each loop's own phase crossover (found on
    the linearisation without it, Coulomb off): (per-axis (GM dB, PM deg), the crossovers rad/s). Not the spec's
    margins (those are :func:`margins` on :func:`linear_loop`, Coulomb off): a figure beside them (heli_bringup README)."""
    v = {**values, "driver.collective": p.hover_collective}
    kf = controller_frf(v, w)
    lts = loop_transfers(kf, plant_frf(linear_loop(p), w, delay_s=delay_s))
    wc = tuple(phase_crossover_w(lts[a], w) for a in AXES)
    lin = linear_loop(coulomb_equivalent(p, amplitude_rad, wc))
    return loop_margins(kf, plant_frf(lin, w, delay_s=delay_s), w), wc  # type: ignore[return-value]


# ----------------------------------------------------------------------------- experiments, scores
def axis_profile(axis: str, start: float = 1.0, dwell: float = 10.0) -> StepProfile:
    """One axis' fig. 4.13 steps, shortened: from 0 to its first fig. 4.13 value at ``start`` s, then to
    its most negative one (the largest step of that axis in fig. 4.13), ``dwell`` s each."""
    j = AXES.index(axis)
    vals = [s[1 + j] for s in FIG_4_13.steps]
    first = next(v for v in vals if v != 0.0)
    other = min(vals, key=lambda v: v * np.sign(first))
    s1 = [0.0, 0.0, 0.0]
    s2 = [0.0, 0.0, 0.0]
    s1[j], s2[j] = first, other
    return StepProfile(((start, *s1), (start + dwell, *s2)), start + 2 * dwell)


def shifted(profile: StepProfile, dt: float) -> StepProfile:
    """``profile`` with every step ``dt`` s later (the hold of the estimator's alignment first)."""
    return StepProfile(tuple((t + dt, *v) for t, *v in profile.steps), profile.duration + dt)


@dataclass
class Score:
    """Criteria of one run against the spec."""

    cost: float
    steps: list[M.StepMetrics]  # on the attitude the controller saw
    ess_truth: list[float]  # e_ss against ground truth, same steps (deg)
    misses: list[PS.Miss]
    effort_tv: float  # servo travel: sum of the steps' total variation (U)
    coupling: list[M.Coupling] = field(default_factory=list)  # held axes' peak deviation while others step (deg)


def step_list(run: CL.Run, spec: PS.PerfSpec, axes: Sequence[str] = AXES, seen: bool = True) -> list[M.StepMetrics]:
    """The judged steps of ``axes`` measured on the attitude the controller saw (or ground truth)."""
    y = run.seen if seen and run.seen is not None else run.rpy
    ends = M.change_times(M.attitude_changes(run.t, run.ref, AXES))  # a step's window ends at any axis' next change
    out = []
    for axis in (a for a in axes if a in spec.axes):
        i = AXES.index(axis)
        u = run.u[:, AXIS_CHANNEL[axis]]
        out += [s for s in PS.axis_steps(axis, run.t, run.ref[:, i], y[:, i], spec, u, ends=ends) if PS.judged(s)]
    return sorted(out, key=lambda s: (s.t_start, AXES.index(s.axis)))


def coupling_list(run: CL.Run, spec: PS.PerfSpec, axes: Sequence[str] = AXES, seen: bool = True) -> list[M.Coupling]:
    """Per step of other axes, each judged held axis' peak deviation from its reference (deg; on the
    attitude the controller saw, or ground truth), in time order."""
    y = run.seen if seen and run.seen is not None else run.rpy
    changes = M.attitude_changes(run.t, run.ref, AXES)
    out = [c for axis in axes if axis in spec.axes
           for c in PS.axis_coupling(axis, run.t, run.ref[:, AXES.index(axis)], y[:, AXES.index(axis)], changes)]
    return sorted(out, key=lambda c: (c.t_start, AXES.index(c.axis)))


def score(run: CL.Run, spec: PS.PerfSpec, axes: Sequence[str] = AXES, effort_weight: float = 0.02) -> Score:
    """Cost (0 = every criterion met with the effort tie-breaker alone) and the misses of ``run``
    (the step criteria, and ``coupling_deg`` where the spec gives it)."""
    steps = step_list(run, spec, axes)
    truth = {(s.axis, round(s.t_start, 2)): s.ess for s in step_list(run, spec, axes, seen=False)}
    if not steps or not np.all(np.isfinite(run.rpy)):
        return Score(1e3, steps, [], [PS.Miss(a, math.nan, "settling_s", math.nan, 0.0) for a in axes if a in spec.axes], math.inf)
    cost, tv = 0.0, 0.0
    y = run.seen if run.seen is not None else run.rpy
    for s in steps:
        a = spec.axes[s.axis]
        cost += max(0.0, s.overshoot_pct - a.overshoot_pct) / max(a.overshoot_pct, 1.0)
        cost += max(0.0, abs(s.ess) - a.ess_deg) / max(a.ess_deg, 0.05)
        # settling: how far outside the band after the allowed time (continuous), + 1 if it never settled
        i = AXES.index(s.axis)
        sel = (run.t >= s.t_start + a.settling_s) & (run.t < s.t_end)
        dev = np.abs(y[sel, i] / RAD_PER_DEG - s.y_ss) - a.band * abs(s.step)
        cost += float(np.sum(np.clip(dev, 0.0, None))) * TS / max(a.band * abs(s.step), 1e-3)
        if not s.settling_time <= a.settling_s:
            cost += 0.5 if math.isfinite(s.settling_time) else 1.0
        # performance and effort tie-breakers (small): time-weighted error, servo travel per degree of step
        e = np.abs(run.ref[(run.t >= s.t_start) & (run.t < s.t_end), i] - y[(run.t >= s.t_start) & (run.t < s.t_end), i]) / RAD_PER_DEG
        cost += 0.01 * float(np.sum(e)) * TS / abs(s.step)
        tv += s.effort_tv
        cost += effort_weight * s.effort_tv / abs(s.step)
    coup = coupling_list(run, spec, axes)
    for c in coup:
        lim = spec.axes[c.axis].coupling_deg
        if lim is not None:
            cost += max(0.0, c.peak_dev - lim) / max(lim, 0.1)
    misses = PS.evaluate(steps, spec) + PS.evaluate_coupling(coup, spec)
    return Score(cost, steps, [truth.get((s.axis, round(s.t_start, 2)), math.nan) for s in steps], misses, tv, coup)


def margin_cost(mg: dict[str, tuple[float, float]], spec: PS.PerfSpec, axes: Sequence[str]) -> float:
    c = 0.0
    for a in axes:
        gm, pm = mg[a]
        c += max(0.0, spec.gain_margin_db - gm) / max(spec.gain_margin_db, 1.0)
        c += max(0.0, spec.phase_margin_deg - pm) / max(spec.phase_margin_deg, 1.0)
    return c


# ----------------------------------------------------------------------------- search
@dataclass
class Settings:
    """How the search runs (defaults sized to the < 5 min PID tune on this 2-core machine)."""

    delay_s: float = 0.0  # s beyond the lockstep graph's timing (TS: the command of k acts from k+1, N3 = N1 + 1)
    linear_evals: int = 100  # Nelder-Mead evaluations per axis in round 1 (nominal model; half that in the later rounds)
    rounds: int = 2  # rounds over the axes (the loops are coupled through the flapping)
    experiments: str = "fig_4_13"  # 'axis': one axis steps at a time (axis_profile); 'fig_4_13': the whole profile, every axis
    # scored on it, so another axis' step inside a step's window (fig. 4.13 has them) counts, as in the review
    dwell_s: float = 10.0  # s per step of the axis experiments (fig. 4.13 holds a step 6-30 s: a shorter window hides a slow tail)
    nonlinear_evals: int = 12  # Nelder-Mead evaluations per axis when the nonlinear check misses
    margin_weight: float = 1.0  # weight of the margin shortfall (relative, per loop) against the step criteria's cost
    margin_aim: tuple[float, float] | None = None  # (dB, deg) the margins' cost aims at instead of the spec's (>= them:
    # room for the truth's distance from the model set, as headroom for the steps); the verdict uses the spec
    headroom: float = 0.8  # the search aims at the step limits x this (overshoot, settling, e_ss): a margin for what the
    # final check and the real graph add (other noise seeds, timing); the verdict uses the spec itself
    margins_all_models: bool = False  # the margins' cost on the worst model the linear pass scores (round 1: the nominal
    # one; later rounds: every model; the verdict judges every model's margins); False: the nominal model's alone
    linear_noise: bool = False  # the linear pass' controller gets the board's rate noise and vibration (board_rate_noise):
    # gains the noise drives into the actuator limits then pay for it there, as in the nonlinear check
    starts: int = 0  # multi-start: before round 1, each axis' cost on this many quasi-random points (Sobol) of its knobs
    # within +-start_decades of the starting gains (log scale, the knob bounds); round 1 starts from the best of them
    start_decades: float = 1.0
    budget_s: float = 240.0  # wall s after which the refinement stops (the final check still runs)
    sensors: CL.Sensors = field(default_factory=CL.Sensors)  # the estimator in the loop (nonlinear runs)
    final_profile: StepProfile = FIG_4_13


@dataclass
class Result:
    """Outcome of :func:`search`."""

    values: dict[str, Any]  # the tuned parameter dict
    knobs: list[Knob]
    before: dict[str, Any]
    final: list[Score]  # per model, full profile, nonlinear with the estimator (tuned)
    final_before: list[Score]  # the same for the starting gains
    margins: list[dict[str, tuple[float, float]]]  # per model (tuned)
    margins_before: list[dict[str, tuple[float, float]]]
    misses: list[PS.Miss]  # worst model's misses (steps) + margin misses of any model
    runs: dict[str, CL.Run]  # nominal full-profile runs: 'before', 'after'
    evals: dict[str, int]
    wall_s: float
    log: list[str] = field(default_factory=list)

    @property
    def met(self) -> bool:
        return not self.misses


Progress = Callable[[str, int], None]  # (stage, evaluations done since the last call)


def search(values: dict[str, Any], ks: Sequence[Knob], models: Sequence[ModelParams], spec: PS.PerfSpec,
           settings: Settings | None = None, progress: Progress | None = None) -> Result:
    """Tune the knobs ``ks`` of ``values`` (module docstring); every model scored, the worst counts."""
    from scipy.optimize import minimize

    st = settings or Settings()
    w0 = time.perf_counter()
    tick = progress or (lambda _s, _n: None)
    delay_n = max(0, round(st.delay_s / TS))
    lins = [linear_loop(m) for m in models]
    lim = actuator_limits.load()
    noise = None
    if st.linear_noise:
        n_max = round(max(p.duration for p in (axis_profile(a, dwell=st.dwell_s) for a in AXES)) / TS) + 1
        noise = board_rate_noise(models[0], max(n_max, round(st.final_profile.duration / TS) + 1), st.sensors.seed)
    axes = [a for a in AXES if a in spec.axes and any(k.axis == a for k in ks)]
    glob = [k for k in ks if k.axis is None]
    groups = [(a, [k for k in ks if k.axis == a or (k.axis is None and a == axes[0])]) for a in axes] or [("all", list(ks))]
    if glob and not axes:
        groups = [("all", list(ks))]
    if st.experiments not in ("axis", "fig_4_13"):
        raise ValueError(f"experiments must be 'axis' or 'fig_4_13', got {st.experiments!r}")
    profiles = {a: axis_profile(a, dwell=st.dwell_s) if st.experiments == "axis" else st.final_profile for a in AXES}
    cur = dict(values)
    target = tightened(spec, st.headroom)
    mg_spec = spec if st.margin_aim is None else replace(spec, gain_margin_db=st.margin_aim[0], phase_margin_deg=st.margin_aim[1])
    evals = {"linear": 0, "nonlinear": 0, "margins": 0}
    log: list[str] = []

    def lin_cost(v: dict[str, Any], axis: str) -> float:
        sel = AXES if axis == "all" else (axis,)
        worst, tot = 0.0, 0.0
        for lin in lins[:n_lin]:
            c = 0.0
            for a in sel:
                try:
                    run = simulate_linear(v, lin, profiles[a], delay_n, limits=lim, rate_noise=noise)
                except (ValueError, ArithmeticError):
                    return 1e4
                c += score(run, target, (a,)).cost
            worst, tot = max(worst, c), tot + c
        evals["linear"] += 1
        tick("linear", 1)
        return worst + 0.1 * tot / n_lin

    def mg_cost(v: dict[str, Any], axis: str) -> float:
        sel = list(AXES) if axis == "all" else [axis]
        evals["margins"] += 1
        judged = [a for a in sel if a in spec.axes]
        try:  # the worst model of those the linear pass scores (round 1: the nominal one; later rounds: every model)
            return st.margin_weight * max(margin_cost(margins(v, lin, st.delay_s), mg_spec, judged)
                                          for lin in (lins[:n_lin] if st.margins_all_models else lins[:1]))
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return 10.0

    def objective(group: list[Knob], axis: str, nonlinear: bool) -> Callable[[np.ndarray], float]:
        def f(x: np.ndarray) -> float:
            v = with_gains(cur, group, x)
            try:
                fresh_controller({**v, "driver.collective": models[0].hover_collective})
            except ValueError:
                return 1e4  # e.g. LQR weights with no stabilising design
            c = nl_cost(v, axis) if nonlinear else lin_cost(v, axis)
            return c + mg_cost(v, axis) if c < 50 else c
        return f

    def nl_cost(v: dict[str, Any], axis: str) -> float:
        sel = AXES if axis == "all" else (axis,)
        worst, tot = 0.0, 0.0
        for m in models:
            c = 0.0
            for a in sel:
                run = CL.simulate(v, shifted(profiles[a], HOLD_S), model_params=m, delay_s=st.delay_s, sensors=st.sensors, limits=lim)
                c += score(run, target, (a,)).cost
            worst, tot = max(worst, c), tot + c
        evals["nonlinear"] += 1
        tick("nonlinear", 1)
        return worst + 0.1 * tot / len(models)

    # (1) linear pass: Nelder-Mead on log-gains, axis by axis; round 1 on the nominal model, then on every model
    n_lin = 1
    for rnd in range(st.rounds):
        n_lin = 1 if rnd == 0 and st.rounds > 1 else len(lins)
        for axis, group in groups:
            x0 = log_gains(cur, group)
            f = objective(group, axis, nonlinear=False)
            c0 = f(x0)
            if rnd == 0 and st.starts > 0:
                pts = start_points(x0, group, st.starts, st.start_decades, seed=[g[0] for g in groups].index(axis))
                costs = [c0, *(f(x) for x in pts[1:])]
                i = int(np.argmin(costs))
                at = ", ".join(f"{k.label} {math.exp(xi):.4g}" for k, xi in zip(group, pts[i], strict=True))
                log.append(f"multi-start {axis}: {len(pts)} points within +-{st.start_decades:g} decades, cost {c0:.3f} -> "
                           f"{costs[i]:.3f} (start {at})")
                if costs[i] < c0:
                    x0, c0 = pts[i], costs[i]
                    cur = with_gains(cur, group, x0)
            r = minimize(f, x0, method="Nelder-Mead", options={"maxfev": st.linear_evals if rnd == 0 else st.linear_evals // 2,
                                                               "xatol": 0.02, "fatol": 1e-4,
                                                               "initial_simplex": _simplex(x0, 0.5 if rnd == 0 else 0.15)})
            if r.fun < c0:
                cur = with_gains(cur, group, r.x)
            log.append(f"linear round {rnd + 1} {axis}: cost {c0:.3f} -> {min(r.fun, c0):.3f} ({r.nfev} evaluations)")
    # (2) nonlinear check per axis (estimator in the loop, delay), short refinement where it misses
    for axis, group in groups:
        f = objective(group, axis, nonlinear=True)
        x0 = log_gains(cur, group)
        c0 = f(x0)
        if c0 < 0.05 * len(models) or time.perf_counter() - w0 > st.budget_s:
            log.append(f"nonlinear check {axis}: cost {c0:.3f}, no refinement")
            continue
        r = minimize(f, x0, method="Nelder-Mead", options={"maxfev": st.nonlinear_evals, "xatol": 0.02, "fatol": 1e-3,
                                                           "initial_simplex": _simplex(x0, 0.25)})
        if r.fun < c0:
            cur = with_gains(cur, group, r.x)
        log.append(f"nonlinear refinement {axis}: cost {c0:.3f} -> {min(r.fun, c0):.3f} ({r.nfev} evaluations)")
    # (3) final check: the full profile on every model, before and after
    final, final_before, runs = [], [], {}
    for i, m in enumerate(models):
        for v, dest, key in ((cur, final, "after"), (values, final_before, "before")):
            run = CL.simulate(v, shifted(st.final_profile, 0.0), model_params=m, delay_s=st.delay_s, sensors=st.sensors, limits=lim)
            dest.append(score(run, spec))
            if i == 0:
                runs[key] = run
            tick("final", 1)
    mgs = [margins(cur, lin, st.delay_s) for lin in lins]
    mgs0 = [margins(values, lin, st.delay_s) for lin in lins]
    worst = max(range(len(models)), key=lambda i: (len(final[i].misses), final[i].cost))
    misses = list(final[worst].misses)
    for mg in mgs:
        misses += [x for x in PS.evaluate_margins(mg, spec) if all((x.axis, x.criterion) != (y.axis, y.criterion) for y in misses)]
    tuned = list(dict.fromkeys(k for _, g in groups for k in g))  # the knobs of the judged axes
    return Result(cur, tuned, dict(values), final, final_before, mgs, mgs0, misses, runs, evals, time.perf_counter() - w0, log)


def tightened(spec: PS.PerfSpec, factor: float) -> PS.PerfSpec:
    """``spec`` with every axis' overshoot, settling and e_ss limit x ``factor`` (the search's target; band, coupling and margins kept)."""
    if not 0.0 < factor <= 1.0:
        raise ValueError(f"headroom must be in (0, 1], got {factor!r}")
    axes = {a: replace(x, overshoot_pct=x.overshoot_pct * factor, settling_s=x.settling_s * factor, ess_deg=x.ess_deg * factor)
            for a, x in spec.axes.items()}
    return replace(spec, axes=axes)


def start_points(x0: np.ndarray, ks: Sequence[Knob], n: int, decades: float = 1.0, seed: int = 0) -> np.ndarray:
    """(n, len(x0)) log-gains: ``x0`` first, then n - 1 scrambled-Sobol points of the box x0 +- ``decades``
    (natural-log units: decades x ln 10) clipped to the knobs' bounds; deterministic for a seed."""
    from scipy.stats import qmc

    x0 = np.asarray(x0, dtype=float)
    lo = np.maximum(x0 - decades * math.log(10.0), [math.log(k.lo) for k in ks])
    hi = np.minimum(x0 + decades * math.log(10.0), [math.log(k.hi) for k in ks])
    if n <= 1:
        return x0[None, :].copy()
    u = qmc.Sobol(d=x0.size, scramble=True, seed=seed).random(int(2 ** math.ceil(math.log2(n - 1))))[: n - 1]
    return np.vstack([x0, lo + u * (hi - lo)])


def _simplex(x0: np.ndarray, step: float) -> np.ndarray:
    """Initial Nelder-Mead simplex: x0 and x0 + step (log units) along each axis."""
    return np.vstack([x0, x0 + step * np.eye(x0.size)])
