"""The plant core's equations of motion for many parameter sets / initial states at once (numpy).

The equations are :mod:`heli_model_sim.dynamics`' own (rotor_thrust, make_derivative), run on numpy
columns, so the fitted model and the plant cannot drift apart (thesis z-down frames; flapping erratum 7,
thrust 3.15a/3.16 with stall, drag 3.26-3.28, hub spring, gravity 3.30-3.32, friction 3.33 /
erratum 11, J w' = tau - w x (J w + h) erratum 8, heading hold 3.19 / erratum 10 with its
thrust clamp, cyclic hub stop), vectorised over a batch of B columns: each column has its own
parameter values and state. The output-error fit integrates every data segment and every
finite-difference perturbation of the Jacobian in one batch. ``test_batch_model`` checks it
against :class:`heli_model_sim.model.HeliModel` step by step.

Not reproduced: the sub-stepping of fast spins (the fit rejects data with |w| h > 0.2 rad,
far beyond what the rig does) and the plant's hold (held samples are not fitted).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import fields
from types import SimpleNamespace

import numpy as np

from heli_model_sim.dynamics import make_derivative, rotor_thrust
from heli_model_sim.model_params import ModelParams

_VEC = {"cg": 3, "inertia_cg": 6, "rig_inertia": 3, "imu_position": 3, "main_hub": 3, "tail_hub": 3, "coulomb": 3, "viscous": 3}


def param_columns(base: ModelParams, overrides: Mapping[str, np.ndarray], batch: int) -> dict[str, np.ndarray]:
    """Every ModelParams field as a (B,) array (vector fields as 'cg.0' ...), ``overrides`` replacing some."""
    out: dict[str, np.ndarray] = {}
    for f in fields(ModelParams):
        v = getattr(base, f.name)
        if f.name in _VEC:
            for i in range(_VEC[f.name]):
                out[f"{f.name}.{i}"] = np.full(batch, float(v[i]))
        else:
            out[f.name] = np.full(batch, float(v))
    for k, v in overrides.items():
        if k not in out:
            raise KeyError(f"unknown model parameter {k!r}")
        out[k] = np.broadcast_to(np.asarray(v, dtype=float), (batch,)).copy()
    return out


def param_view(c: Mapping[str, np.ndarray]) -> SimpleNamespace:
    """The columns under ModelParams' field names ((B,) arrays; vector fields tuples of them): the
    parameters heli_model_sim.dynamics' equations read, vectorised."""
    return SimpleNamespace(**{f.name: tuple(c[f"{f.name}.{i}"] for i in range(_VEC[f.name])) if f.name in _VEC else c[f.name]
                              for f in fields(ModelParams)})


def _inverse(j: Sequence[Sequence[np.ndarray]]) -> tuple[tuple[np.ndarray, ...], ...]:
    """Inverse of 3x3 rows of (B,) arrays (per column), in the same form."""
    ji = np.linalg.inv(np.stack([np.stack(row, axis=-1) for row in j], axis=-2))  # (B, 3, 3)
    return tuple(tuple(ji[:, a, b] for b in range(3)) for a in range(3))


class BatchModel:
    """Vectorised plant: ``step(s, u, duration)`` with s (11, B) z-down states and u (4, B) inputs."""

    def __init__(self, base: ModelParams, overrides: Mapping[str, np.ndarray] | None = None, batch: int = 1, dt: float = 0.002) -> None:
        c = param_columns(base, overrides or {}, batch)
        self.c = c
        self.batch = batch
        self.dt = dt
        self.p = param_view(c)
        self._f = make_derivative(self.p, ops=np, inverse=_inverse)
        lat = np.maximum(np.abs(c["b_lat"]), np.abs(c["d_lat"]))
        lon = np.maximum(np.abs(c["a_lon"]), np.abs(c["c_lon"]))
        self.lat_max = np.where(lat > 0, c["flap_stop"] / np.where(lat > 0, lat, 1.0), 1e6)
        self.lon_max = np.where(lon > 0, c["flap_stop"] / np.where(lon > 0, lon, 1.0), 1e6)

    def deriv(self, s: np.ndarray, thrust: np.ndarray, drag: np.ndarray, u_lat: np.ndarray, u_lon: np.ndarray,
              u_ped: np.ndarray) -> np.ndarray:
        """ds/dt (11, B): heli_model_sim.dynamics.make_derivative's, vectorised (rotors on, friction on)."""
        return np.stack(self._f(s, thrust, drag, u_lat, u_lon, u_ped, True, True)[0])

    def step(self, s: np.ndarray, u: np.ndarray, duration: float) -> np.ndarray:
        """Hold ``u`` (4, B) = [U_col, U_lat, U_lon, U_ped] for ``duration`` s (RK4 steps of dt, as HeliModel.step)."""
        u = np.broadcast_to(np.asarray(u, dtype=float).reshape(4, -1), (4, self.batch))
        r = rotor_thrust(self.p, u[0], ops=np)  # T (N), Q (N m) per column, eqs. 3.15a/3.16, 3.26
        thrust, drag = r.thrust, r.drag_torque
        u_lat = np.clip(u[1], -self.lat_max, self.lat_max)
        u_lon = np.clip(u[2], -self.lon_max, self.lon_max)
        u_ped = np.clip(u[3], -self.c["tail_thrust_max"], self.c["tail_thrust_max"])
        n = int(duration / self.dt + 1e-9)
        rest = duration - n * self.dt
        hs = [self.dt] * n + ([rest] if rest > 1e-12 else [])
        args = (thrust, drag, u_lat, u_lon, u_ped)
        for h in hs:
            k1 = self.deriv(s, *args)
            k2 = self.deriv(s + 0.5 * h * k1, *args)
            k3 = self.deriv(s + 0.5 * h * k2, *args)
            k4 = self.deriv(s + h * k3, *args)
            s = s + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
            s[:4] /= np.sqrt((s[:4] ** 2).sum(axis=0))
        return s


def initial_state(q_zdown: np.ndarray, w_zdown: np.ndarray, flap: np.ndarray | None = None) -> np.ndarray:
    """(11, B) state from quaternions (B, 4), rates (B, 3) and flapping (B, 4) (default 0), z-down."""
    q = np.asarray(q_zdown, dtype=float)
    b = q.shape[0]
    f = np.zeros((b, 4)) if flap is None else np.asarray(flap, dtype=float)
    return np.concatenate([q.T, np.asarray(w_zdown, dtype=float).T, f.T])


def flu_from_zdown_quat(q: np.ndarray) -> np.ndarray:
    """(..., 4) z-down quaternions -> FLU (w, x, -y, -z) (heli_model_sim.zdown, vectorised)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, 1.0, -1.0, -1.0])


def flu_from_zdown_vec(v: np.ndarray) -> np.ndarray:
    """(..., 3) z-down vectors -> FLU (x, -y, -z)."""
    return np.asarray(v, dtype=float) * np.array([1.0, -1.0, -1.0])


def simulate(base: ModelParams, u: Sequence[Sequence[float]], rpy0: Sequence[float] = (0.0, 0.0, 0.0), ts: float = 0.02,
             dt: float = 0.002, overrides: Mapping[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop run of one column from ``rpy0`` (FLU) with inputs ``u`` (N, 4): (quaternions FLU (N+1, 4), rates FLU (N+1, 3))."""
    from heli_model_sim import zdown
    from heli_msgs_py.quaternion import from_euler_zyx

    bm = BatchModel(base, {k: np.array([v]) for k, v in (overrides or {}).items()}, 1, dt)
    q0 = np.array(zdown.quat(from_euler_zyx(*rpy0)))[None]
    s = initial_state(q0, np.zeros((1, 3)))
    qs, ws = [s[:4, 0].copy()], [s[4:7, 0].copy()]
    for uk in np.asarray(u, dtype=float):
        s = bm.step(s, uk[:, None], ts)
        qs.append(s[:4, 0].copy())
        ws.append(s[4:7, 0].copy())
    return flu_from_zdown_quat(np.array(qs)), flu_from_zdown_vec(np.array(ws))
