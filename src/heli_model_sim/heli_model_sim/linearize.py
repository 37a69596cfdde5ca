"""Linear model of the plant core about hover, by finite differences (pure, no ROS).

    lm = hover_model(load_model_params())      # LinearModel: x' = A (x - x0) + B (u - u0)
    python -m heli_model_sim.linearize [--model belt_cpx.yaml] [--out FILE]   # writes the YAML

State (FLU, :data:`STATES`): ZYX roll, pitch, yaw (rad), body rates p, q, r (rad/s), and the
four flapping angles of the model core as it keeps them (beta_1c, beta_1s, flybar c, d; rad,
erratum 7's Mettler form). Inputs (:data:`INPUTS`): U_lat, U_lon, U_ped about the trim
u0 = (hover_collective, 0, 0, 0), U_col held at the model's hover_collective (belt_cpx.yaml).
The derivative is dynamics.make_derivative's (thrust and drag for the held collective), with
the quaternion rate replaced by the FLU ZYX Euler-angle kinematics; central differences.
Friction is off in the linear model (the Coulomb term, k tanh(w / eps), has a slope k / eps
at rest that no linear controller should count on; the integral action takes it as a
disturbance). heli_controller's LQR designs on this model (config/lqr_plant.yaml, written by
this module; tests/test_heli_controller_lqr_plant.py checks that the file is this model).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from heli_model_sim import zdown
from heli_model_sim.dynamics import make_derivative, rotor_thrust
from heli_model_sim.model_params import ModelParams, load_model_params
from heli_msgs_py.kinematics import euler_rates
from heli_msgs_py.quaternion import from_euler_zyx

STATES: tuple[str, ...] = ("roll", "pitch", "yaw", "p", "q", "r", "beta_1c", "beta_1s", "flybar_c", "flybar_d")
INPUTS: tuple[str, ...] = ("lateral", "longitudinal", "pedal")
EPS = 1e-6  # finite-difference step (rad, rad/s, model input units)


def flu_derivative(params: ModelParams, u_col: float, friction_on: bool = False) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """f(x, u) -> x' of the plant core in the coordinates of :data:`STATES` / :data:`INPUTS`."""
    f = make_derivative(params)
    rotor = rotor_thrust(params, u_col, True)

    def fx(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        q = zdown.quat(from_euler_zyx(float(x[0]), float(x[1]), float(x[2])))
        w = zdown.vec(x[3:6])
        s = (*q, *w, *(float(v) for v in x[6:10]))
        ds, _ = f(s, rotor.thrust, rotor.drag_torque, float(u[0]), float(u[1]), float(u[2]), True, friction_on)  # type: ignore[arg-type]
        return np.concatenate([euler_rates(x[0:3], x[3:6]), zdown.vec(ds[4:7]), ds[7:11]])

    return fx


def jacobians(f: Callable[[np.ndarray, np.ndarray], np.ndarray], x0: np.ndarray, u0: np.ndarray,
              eps: float = EPS) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) = (df/dx, df/du) at (x0, u0) by central differences with step ``eps``."""
    x0, u0 = np.asarray(x0, dtype=float), np.asarray(u0, dtype=float)
    m = np.asarray(f(x0, u0)).size
    a = np.empty((m, x0.size))
    b = np.empty((m, u0.size))
    for j in range(x0.size):
        d = np.zeros(x0.size)
        d[j] = eps
        a[:, j] = (f(x0 + d, u0) - f(x0 - d, u0)) / (2 * eps)
    for j in range(u0.size):
        d = np.zeros(u0.size)
        d[j] = eps
        b[:, j] = (f(x0, u0 + d) - f(x0, u0 - d)) / (2 * eps)
    return a, b


@dataclass(frozen=True)
class LinearModel:
    """x' = A (x - x0) + B (u - u0) + residual, continuous time; u = (U_lat, U_lon, U_ped)."""

    a: np.ndarray  # (10, 10), 1/s
    b: np.ndarray  # (10, 3)
    collective: float  # U_col held (the model's hover_collective)
    residual: np.ndarray  # (10,) f(x0, u0): how far hover is from an equilibrium of the core
    states: tuple[str, ...] = STATES
    inputs: tuple[str, ...] = INPUTS


def hover_model(params: ModelParams | None = None, eps: float = EPS) -> LinearModel:
    """The plant core linearised about level hover, rates and flapping zero, U_col = hover_collective."""
    p = params if params is not None else load_model_params()
    f = flu_derivative(p, p.hover_collective)
    x0, u0 = np.zeros(len(STATES)), np.zeros(len(INPUTS))
    a, b = jacobians(f, x0, u0, eps)
    return LinearModel(a, b, float(p.hover_collective), f(x0, u0))


def to_yaml(lm: LinearModel, source: str) -> str:
    """The plant file heli_controller's LQR reads (full float precision)."""
    def rows(m: np.ndarray) -> str:
        return "\n".join("  - [" + ", ".join(repr(float(v)) for v in r) + "]" for r in m)

    return (
        f"# Linear model of the plant core about hover, written by `python -m heli_model_sim.linearize`\n"
        f"# from {source}: x' = A x + B u (continuous time, FLU, friction off). Do not edit: re-run it\n"
        f"# after changing the model (tests/test_heli_controller_lqr_plant.py compares the two).\n"
        f"states: [{', '.join(lm.states)}]\n"
        f"inputs: [{', '.join(lm.inputs)}]\n"
        f"collective: {lm.collective!r}   # U_col held: the model's hover_collective\n"
        f"A:\n{rows(lm.a)}\n"
        f"B:\n{rows(lm.b)}\n"
    )


def main(argv: list[str] | None = None) -> None:
    """Write (or print) the hover linear model of a model file."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="", help="model YAML (default: share/heli_model_sim/config/belt_cpx.yaml)")
    ap.add_argument("--out", default="", help="output file (default: stdout)")
    a = ap.parse_args(argv)
    params = load_model_params(a.model) if a.model else load_model_params()
    text = to_yaml(hover_model(params), Path(a.model).name if a.model else "belt_cpx.yaml")
    if a.out:
        Path(a.out).write_text(text)
    else:
        print(text, end="")


if __name__ == "__main__":
    main()
