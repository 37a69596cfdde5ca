"""The plant core's equations of motion for many parameter sets / initial states at once (numpy).

Same equations as :mod:`heli_model_sim.dynamics` (thesis z-down frames; flapping erratum 7,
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

import numpy as np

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


def rotor(c: Mapping[str, np.ndarray], u_col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Thrust T (N) and drag torque Q (N m) per column for the collective ``u_col`` (eqs. 3.15a/3.16, 3.26)."""
    pitch = np.clip(u_col, -c["stall_pitch"], c["stall_pitch"])
    rho, om, r = c["air_density"], c["rotor_speed"], c["rotor_radius"]
    area = np.pi * r**2
    k = rho * om * r**2 * c["lift_slope"] * c["blades"] * c["blade_chord"] / 4.0
    w_b = 2.0 / 3.0 * om * r * pitch
    b = k / np.sqrt(2.0 * rho * area)
    cc = k * np.abs(w_b)
    s = 2.0 * cc / (b + np.sqrt(b * b + 4.0 * cc))
    t = np.copysign(s * s, w_b)
    q = c["drag_a"] * np.abs(t) ** 1.5 + c["drag_b"]
    return t, q


class BatchModel:
    """Vectorised plant: ``step(s, u, duration)`` with s (11, B) z-down states and u (4, B) inputs."""

    def __init__(self, base: ModelParams, overrides: Mapping[str, np.ndarray] | None = None, batch: int = 1, dt: float = 0.002) -> None:
        c = param_columns(base, overrides or {}, batch)
        self.c = c
        self.batch = batch
        self.dt = dt
        m = c["mass"]
        r = np.stack([c["cg.0"], c["cg.1"], c["cg.2"]])  # (3, B)
        i6 = [c[f"inertia_cg.{i}"] for i in range(6)]
        j = np.empty((batch, 3, 3))
        j[:, 0, 0], j[:, 1, 1], j[:, 2, 2] = i6[0], i6[1], i6[2]
        j[:, 0, 1] = j[:, 1, 0] = i6[3]
        j[:, 0, 2] = j[:, 2, 0] = i6[4]
        j[:, 1, 2] = j[:, 2, 1] = i6[5]
        r2 = (r * r).sum(axis=0)
        for a in range(3):
            for b in range(3):
                j[:, a, b] += m * ((r2 if a == b else 0.0) - r[a] * r[b])
            j[:, a, a] += c[f"rig_inertia.{a}"]
        self.inertia = j  # (B, 3, 3) about the pivot
        ji = np.linalg.inv(j)
        self.j = [[j[:, a, b] for b in range(3)] for a in range(3)]
        self.ji = [[ji[:, a, b] for b in range(3)] for a in range(3)]
        xt, zt = c["tail_hub.0"], c["tail_hub.2"]
        tu = (-zt, np.zeros(batch), xt)  # r_tr x e_y (eq. 3.20)
        self.tb = [sum(self.ji[a][b] * tu[b] for b in range(3)) for a in range(3)]
        self.h_spin = c["spin_inertia"] * c["rotor_speed"]
        lat = np.maximum(np.abs(c["b_lat"]), np.abs(c["d_lat"]))
        lon = np.maximum(np.abs(c["a_lon"]), np.abs(c["c_lon"]))
        self.lat_max = np.where(lat > 0, c["flap_stop"] / np.where(lat > 0, lat, 1.0), 1e6)
        self.lon_max = np.where(lon > 0, c["flap_stop"] / np.where(lon > 0, lon, 1.0), 1e6)

    def deriv(self, s: np.ndarray, thrust: np.ndarray, drag: np.ndarray, u_lat: np.ndarray, u_lon: np.ndarray,
              u_ped: np.ndarray) -> np.ndarray:
        """ds/dt (11, B) of make_derivative (rotors on, friction on)."""
        c = self.c
        q0, q1, q2, q3, wp, wq, wr, b1c, b1s, fc, fd = s
        mg = c["mass"] * c["g"]
        xc, yc, zc = c["cg.0"], c["cg.1"], c["cg.2"]
        xm, ym, zm = c["main_hub.0"], c["main_hub.1"], c["main_hub.2"]
        gx = mg * 2.0 * (q1 * q3 - q0 * q2)
        gy = mg * 2.0 * (q2 * q3 + q0 * q1)
        gz = mg * (1.0 - 2.0 * (q1 * q1 + q2 * q2))
        tx = yc * gz - zc * gy
        ty = zc * gx - xc * gz
        tz = xc * gy - yc * gx
        j, ji, tb = self.j, self.ji, self.tb
        hx = j[0][0] * wp + j[0][1] * wq + j[0][2] * wr
        hy = j[1][0] * wp + j[1][1] * wq + j[1][2] * wr
        hz = j[2][0] * wp + j[2][1] * wq + j[2][2] * wr + self.h_spin
        s1c, s1s = np.sin(b1c), np.sin(b1s)
        nz = np.cos(b1c) * np.cos(b1s)
        inv_n = 1.0 / np.sqrt(s1c * s1c + s1s * s1s + nz * nz)
        nx, ny, nz = s1c * inv_n, -s1s * inv_n, nz * inv_n
        kb = c["hub_stiffness"]
        tx = tx - thrust * (ym * nz - zm * ny) - drag * nx + kb * b1s
        ty = ty - thrust * (zm * nx - xm * nz) - drag * ny + kb * b1c
        tz = tz - thrust * (xm * ny - ym * nx) - drag * nz
        tf_inv, ts_inv = 1.0 / c["tau_f"], 1.0 / c["tau_s"]
        db1c = -wq + (c["a_lon"] * u_lon + c["a_c"] * fc - b1c) * tf_inv
        db1s = -wp + (c["b_lat"] * u_lat + c["b_d"] * fd - b1s) * tf_inv
        dfc = -wq + (c["c_lon"] * u_lon - fc) * ts_inv
        dfd = -wp + (c["d_lat"] * u_lat - fd) * ts_inv
        tx = tx - (wq * hz - wr * hy)
        ty = ty - (wr * hx - wp * hz)
        tz = tz - (wp * hy - wq * hx)
        ax = ji[0][0] * tx + ji[0][1] * ty + ji[0][2] * tz
        ay = ji[1][0] * tx + ji[1][1] * ty + ji[1][2] * tz
        az = ji[2][0] * tx + ji[2][1] * ty + ji[2][2] * tz
        t_tr = np.clip(-az / tb[2] + u_ped, -c["tail_thrust_max"], c["tail_thrust_max"])  # heading hold, eq. 3.19
        ax = ax + t_tr * tb[0]
        ay = ay + t_tr * tb[1]
        az = az + t_tr * tb[2]
        eps_inv = 1.0 / c["coulomb_smoothing"]
        fx = -(c["coulomb.0"] * np.tanh(wp * eps_inv) + c["viscous.0"] * wp)
        fy = -(c["coulomb.1"] * np.tanh(wq * eps_inv) + c["viscous.1"] * wq)
        fz = -(c["coulomb.2"] * np.tanh(wr * eps_inv) + c["viscous.2"] * wr)
        ax = ax + ji[0][0] * fx + ji[0][1] * fy + ji[0][2] * fz
        ay = ay + ji[1][0] * fx + ji[1][1] * fy + ji[1][2] * fz
        az = az + ji[2][0] * fx + ji[2][1] * fy + ji[2][2] * fz
        return np.stack((
            0.5 * (-q1 * wp - q2 * wq - q3 * wr),
            0.5 * (q0 * wp + q2 * wr - q3 * wq),
            0.5 * (q0 * wq - q1 * wr + q3 * wp),
            0.5 * (q0 * wr + q1 * wq - q2 * wp),
            ax, ay, az, db1c, db1s, dfc, dfd,
        ))

    def step(self, s: np.ndarray, u: np.ndarray, duration: float) -> np.ndarray:
        """Hold ``u`` (4, B) = [U_col, U_lat, U_lon, U_ped] for ``duration`` s (RK4 steps of dt, as HeliModel.step)."""
        u = np.broadcast_to(np.asarray(u, dtype=float).reshape(4, -1), (4, self.batch))
        thrust, drag = rotor(self.c, u[0])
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
