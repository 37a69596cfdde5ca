"""HeliModel: the nonlinear helicopter-on-gimbal plant (pure Python, no ROS).

Integrates :mod:`heli_model_sim.dynamics` (thesis z-down frames inside) with fixed-step
RK4 and exposes everything at the boundary in REP-103 FLU (docs/INTERFACES.md):

    p = load_model_params()
    m = HeliModel(p, dt=0.002)
    m.reset(rpy=(0, 0, 0), rates=(0, 0, 0))     # FLU ZYX, rad / rad/s
    m.step([U_col, U_lat, U_lon, U_ped], duration=0.02)
    m.quaternion, m.rates, m.rpy, m.specific_force, m.magnetic_field, m.rotor_state

Input sign conventions are the thesis': U_lon > 0 raises the z-down pitch (a negative
FLU pitch), U_ped > 0 gives a negative z-down yaw (positive FLU yaw).

Any finite input sequence gives a finite state: the core has the rotor's own physical
bounds (blade stall of the collective, the hub stop for the cyclic, the tail rotor's
largest thrust; belt_cpx.yaml) and sub-steps fast spins (dynamics.make_stepper). Should a
step still end non-finite, :meth:`HeliModel.step` raises :class:`NonFiniteStateError` and
keeps the last finite state. (The actuators' own limits, heli_msgs_py.actuator_limits,
are applied by plant_node before the model.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from heli_model_sim import zdown
from heli_model_sim.dynamics import State, cyclic_limit, inertia_about_pivot, make_derivative, make_stepper, rotor_thrust
from heli_model_sim.model_params import ModelParams, check_physical, load_model_params
from heli_msgs_py.channels import ROTOR_STATE_NAMES
from heli_msgs_py.quaternion import from_euler_zyx, to_euler_zyx

__all__ = ["HeliModel", "ModelParams", "NonFiniteStateError", "load_model_params"]

MAX_DT = 0.002  # s, DESIGN.md: internal step <= 2 ms


class NonFiniteStateError(ArithmeticError):
    """A step ended in a non-finite state; the model kept its last finite state."""


def _rt_apply(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """R(q)^T v: a rig-frame vector in body axes (q maps body -> rig)."""
    w, x, y, z = q
    vx, vy, vz = v
    return (
        (1 - 2 * (y * y + z * z)) * vx + 2 * (x * y + w * z) * vy + 2 * (x * z - w * y) * vz,
        2 * (x * y - w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z + w * x) * vz,
        2 * (x * z + w * y) * vx + 2 * (y * z - w * x) * vy + (1 - 2 * (x * x + y * y)) * vz,
    )


def earth_field_rig_zdown(p: ModelParams) -> tuple[float, float, float]:
    """Earth field (T) in the z-down rig frame from intensity, inclination, declination, heading."""
    f, inc, dec, hdg = p.earth_field_total, p.earth_field_inclination, p.earth_field_declination, p.rig_heading
    n = f * math.cos(inc) * math.cos(dec)
    e = f * math.cos(inc) * math.sin(dec)
    d = f * math.sin(inc)
    return (n * math.cos(hdg) + e * math.sin(hdg), -n * math.sin(hdg) + e * math.cos(hdg), d)


class HeliModel:
    """Helicopter on the 3-DOF gimbal; see the module docstring for the API."""

    def __init__(self, params: ModelParams | None = None, dt: float = MAX_DT, rotors_on: bool = True, friction_on: bool = True) -> None:
        if not (0.0 < dt <= MAX_DT):
            raise ValueError(f"internal step dt must be in (0, {MAX_DT}] s, got {dt}")
        self.params = params if params is not None else load_model_params()
        check_physical(self.params)  # every path to a model (plant_node, closed loops, sysid's truths): a physical one
        self.dt = float(dt)
        self.rotors_on = bool(rotors_on)  # main + tail rotor spinning (thesis 4.5.1: both stopped)
        self.friction_on = bool(friction_on)
        self.held = False  # gimbal held still (plant_node's hold_s)
        self.inertia = np.array(inertia_about_pivot(self.params))  # kg m^2 about the pivot, z-down body axes
        self._f = make_derivative(self.params)
        self._step = make_stepper(self.params)
        self._field_rig = earth_field_rig_zdown(self.params)
        p = self.params
        # physical bounds of the inputs inside the rotor (module docstring)
        self._lat_max = cyclic_limit(p.b_lat, p.d_lat, p.flap_stop)
        self._lon_max = cyclic_limit(p.a_lon, p.c_lon, p.flap_stop)
        self._ped_max = p.tail_thrust_max
        self._u = (0.0, 0.0, 0.0, 0.0)
        self._rotor = rotor_thrust(self.params, 0.0, self.rotors_on)
        self._rotor_key: tuple[float, bool] = (0.0, self.rotors_on)
        self.reset()

    # --- state ---------------------------------------------------------------
    def reset(self, rpy: Sequence[float] = (0.0, 0.0, 0.0), rates: Sequence[float] = (0.0, 0.0, 0.0), time: float = 0.0) -> None:
        """Initial FLU ZYX attitude (rad) and FLU body rates (rad/s); rotor planes at rest."""
        q = zdown.quat(from_euler_zyx(*[float(a) for a in rpy]))
        w = zdown.vec(rates)
        self._s: State = (*q, *w, 0.0, 0.0, 0.0, 0.0)  # type: ignore[assignment]
        self.time = float(time)
        self._update_outputs()

    @property
    def state_zdown(self) -> State:
        """Internal state tuple (thesis z-down frames)."""
        return self._s

    def _rotor_for(self, u_col: float) -> None:
        key = (u_col, self.rotors_on)
        if key != self._rotor_key:
            self._rotor = rotor_thrust(self.params, u_col, self.rotors_on)  # inflow solved for the held input
            self._rotor_key = key

    def step(self, u: Sequence[float], duration: float = 0.02) -> None:
        """Advance ``duration`` s holding ``u = [U_col, U_lat, U_lon, U_ped]`` (fixed RK4 steps of dt).

        Raises ValueError on a non-finite input or duration (nothing changes) and
        NonFiniteStateError if the step ends non-finite (state and time stay as they were).
        """
        u_col, u_lat, u_lon, u_ped = (float(x) for x in u)
        if not all(math.isfinite(x) for x in (u_col, u_lat, u_lon, u_ped)):
            raise ValueError(f"non-finite input {list(u)}")
        if not 0.0 <= duration < math.inf:
            raise ValueError(f"duration must be finite and >= 0, got {duration}")
        # cyclic beyond the hub stops and pedal beyond the tail's thrust have no further effect
        u_lat = min(max(u_lat, -self._lat_max), self._lat_max)
        u_lon = min(max(u_lon, -self._lon_max), self._lon_max)
        u_ped = min(max(u_ped, -self._ped_max), self._ped_max)
        prev_u, prev_rotor, prev_key = self._u, self._rotor, self._rotor_key
        self._u = (u_col, u_lat, u_lon, u_ped)
        self._rotor_for(u_col)
        r = self._rotor
        n = int(duration / self.dt + 1e-9)
        rest = duration - n * self.dt
        args = (r.thrust, r.drag_torque, u_lat, u_lon, u_ped, self.rotors_on, self.friction_on, self.held)
        try:
            s = self._step(self._s, n, self.dt, *args)
            if rest > 1e-12:
                s = self._step(s, 1, rest, *args)
            bad = not all(math.isfinite(x) for x in s)
        except ArithmeticError as e:  # OverflowError, ZeroDivisionError, the stepper's norm check
            bad, s = True, (str(e),)  # type: ignore[assignment]
        if bad:
            self._u, self._rotor, self._rotor_key = prev_u, prev_rotor, prev_key
            raise NonFiniteStateError(f"step of {duration} s from t={self.time:.6g} s with u={list(u)} ended non-finite: {s}")
        self._s = s
        self.time += duration
        self._update_outputs()

    def _update_outputs(self) -> None:
        u_col, u_lat, u_lon, u_ped = self._u
        self._rotor_for(u_col)
        r = self._rotor
        s = self._s
        if self.held:
            s = (*s[:4], 0.0, 0.0, 0.0, *s[7:])
        ds, self._t_tr = self._f(s, r.thrust, r.drag_torque, u_lat, u_lon, u_ped, self.rotors_on, self.friction_on)
        self._wdot = (0.0, 0.0, 0.0) if self.held else ds[4:7]

    # --- outputs (FLU at the boundary) -----------------------------------------
    @property
    def quaternion(self) -> np.ndarray:
        """wxyz, body FLU in the rig frame (z up, x = initial heading)."""
        return np.array(zdown.quat(self._s[:4]))

    @property
    def quaternion_zdown(self) -> np.ndarray:
        """wxyz, thesis body in O_0 (z down)."""
        return np.array(self._s[:4])

    @property
    def rates(self) -> np.ndarray:
        """Body rates FLU, rad/s (zero while held)."""
        return np.zeros(3) if self.held else np.array(zdown.vec(self._s[4:7]))

    @property
    def rpy(self) -> np.ndarray:
        """FLU ZYX [roll, pitch, yaw], rad (pitch/yaw = -thesis z-down angles)."""
        return to_euler_zyx(self.quaternion, check=False)

    @property
    def rpy_zdown(self) -> np.ndarray:
        """Thesis ZYX [phi, theta, psi] in z-down frames, rad."""
        return to_euler_zyx(self.quaternion_zdown, check=False)

    @property
    def specific_force(self) -> np.ndarray:
        """Body FLU specific force at the IMU, m/s^2 (REP-145: +g up at rest)."""
        return np.array(self._specific_force_flu())

    def _specific_force_flu(self) -> tuple[float, float, float]:
        p = self.params
        wx, wy, wz = (0.0, 0.0, 0.0) if self.held else self._s[4:7]
        ax, ay, az = self._wdot
        rx, ry, rz = p.imu_position
        # pivot is fixed: a = w' x r + w x (w x r)
        cx, cy, cz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        acc = (
            ay * rz - az * ry + wy * cz - wz * cy,
            az * rx - ax * rz + wz * cx - wx * cz,
            ax * ry - ay * rx + wx * cy - wy * cx,
        )
        gb = _rt_apply(self._s[:4], (0.0, 0.0, p.g))
        return zdown.vec((acc[0] - gb[0], acc[1] - gb[1], acc[2] - gb[2]))

    @property
    def magnetic_field(self) -> np.ndarray:
        """Body FLU magnetic field, T (earth field of the YAML, rotated)."""
        return np.array(zdown.vec(_rt_apply(self._s[:4], self._field_rig)))

    def outputs_finite(self) -> bool:
        """Every value a sample publishes is finite: state (attitude, rates), specific force,
        field and rotor state (the same floats the properties return, without their arrays)."""
        r = self._rotor
        vals = (*self._s, *self._specific_force_flu(), *_rt_apply(self._s[:4], self._field_rig), r.thrust, self._t_tr, r.inflow)
        return all(map(math.isfinite, vals))

    @property
    def earth_field_rig(self) -> np.ndarray:
        """Earth field in the FLU rig frame, T."""
        return np.array(zdown.vec(self._field_rig))

    @property
    def rotor_state(self) -> dict[str, float]:
        """T_mr (N), beta_1c, beta_1s, flybar_c, flybar_d (rad, thesis sign), T_tr (N), v_i (m/s)."""
        s = self._s
        vals = (self._rotor.thrust, s[7], s[8], s[9], s[10], self._t_tr, self._rotor.inflow)
        return dict(zip(ROTOR_STATE_NAMES, (float(v) for v in vals), strict=True))

    @property
    def inputs(self) -> tuple[float, float, float, float]:
        """The last input [U_col, U_lat, U_lon, U_ped]."""
        return self._u

    def mechanical_energy(self) -> float:
        """1/2 w^T J w + potential of the CG (J), the rig's bottom CG position = 0."""
        p = self.params
        w = np.array(self._s[4:7])
        gb = _rt_apply(self._s[:4], (0.0, 0.0, p.g))  # gravity in body axes
        # z-down: potential = -m g . r_cg ; lowest possible value -m g l_cg
        pot = -p.mass * (gb[0] * p.cg[0] + gb[1] * p.cg[1] + gb[2] * p.cg[2]) + p.mass * p.g * p.cg_lever
        return float(0.5 * w @ self.inertia @ w + pot)
