"""Equations of motion of the helicopter on the 3-DOF gimbal (pure Python floats; numpy columns for sysid).

Internal frames are the thesis' (section 3.6): rig frame O_0 x forward, y right,
z DOWN (gravity +z); body frame at the pivot with the same axes at level.
State (11 floats): quaternion q0..q3 (body -> O_0, scalar first), body rates p, q, r
(rad/s), main-rotor flapping beta_1c, beta_1s (rad), flybar flapping c, d (rad).

Written with plain floats and the math module on purpose: a 3-vector numpy call
costs more than the whole scalar expression (see bench/bench_plant.py). The same code runs
vectorised for system identification: :func:`rotor_thrust` and :func:`make_derivative` take
``ops`` (:data:`SCALAR_OPS`, or numpy) and parameters holding (B,) arrays
(heli_sysid.batch_model), so the fitted model and the plant cannot drift apart.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

from heli_model_sim.model_params import ModelParams

State = tuple[float, float, float, float, float, float, float, float, float, float, float]
N_STATE = 11


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


# The elementwise functions the equations use: math's on floats (numpy's have the same names).
SCALAR_OPS = SimpleNamespace(sin=math.sin, cos=math.cos, tanh=math.tanh, sqrt=math.sqrt, copysign=math.copysign,
                             clip=_clip, any=bool)


@dataclass(frozen=True)
class RotorOutput:
    """Main-rotor operating point for a held collective (eqs. 3.15/3.16, 3.26)."""

    thrust: float  # T_MR, N (along -z of the tip-path plane; negative = downward)
    inflow: float  # v_i, m/s (signed like the thrust)
    drag_torque: float  # Q_MR, N m (>= 0, opposes the rotor's rotation)


def rotor_thrust(p: ModelParams, u_col: float, rotor_on: bool = True, ops: Any = SCALAR_OPS) -> RotorOutput:
    """Solve thrust and induced inflow of eqs. 3.15a/3.16 (erratum 9: the implicit pair).

    T = K (w_b - v_i), v_i = sqrt(|T| / (2 rho pi R^2)) sign(T), w_b = 2/3 Omega R U_col,
    K = rho Omega R^2 a B c / 4. With s = sqrt(|T|) this is the quadratic
    s^2 + (K / sqrt(2 rho A)) s - K |w_b| = 0, solved exactly (no iteration, no
    algebraic loop) in the cancellation-free form s = 2 K|w_b| / (b + sqrt(b^2 + 4 K|w_b|)).
    The rig does not translate, so w_r = v_hat = 0 (3.15 -> 3.16).

    Blade stall: the collective pitch is held inside +-``stall_pitch`` (rad), so the thrust,
    inflow and drag are bounded for any finite U_col (no overflow, no NaN). Non-finite
    U_col raises ValueError.

    ``ops=numpy``: ``p``'s fields and ``u_col`` may be (B,) arrays (rotor on, rotor_speed != 0,
    finite U_col: the caller's to ensure); thrust, inflow and drag are then (B,) arrays.
    """
    if ops is SCALAR_OPS:
        if not math.isfinite(u_col):
            raise ValueError(f"U_col must be finite, got {u_col}")
        if not rotor_on or p.rotor_speed == 0.0:
            return RotorOutput(0.0, 0.0, 0.0)
    pitch = ops.clip(u_col, -p.stall_pitch, p.stall_pitch)
    area = math.pi * p.rotor_radius**2
    k = p.air_density * p.rotor_speed * p.rotor_radius**2 * p.lift_slope * p.blades * p.blade_chord / 4.0
    w_b = 2.0 / 3.0 * p.rotor_speed * p.rotor_radius * pitch
    b = k / ops.sqrt(2.0 * p.air_density * area)
    c = k * abs(w_b)
    s = 2.0 * c / (b + ops.sqrt(b * b + 4.0 * c))
    t = ops.copysign(s * s, w_b)
    v_i = ops.copysign(ops.sqrt(abs(t) / (2.0 * p.air_density * area)), w_b)
    q = p.drag_a * abs(t) ** 1.5 + p.drag_b
    return RotorOutput(t, v_i, q)


def cyclic_limit(gain_direct: float, gain_flybar: float, stop: float) -> float:
    """|U| beyond which the direct flapping (or flybar) target alone passes the stop (rad / (rad/unit))."""
    g = max(abs(gain_direct), abs(gain_flybar))
    return stop / g if g > 0.0 else 1.0e6


def inertia_about_pivot(p: ModelParams) -> tuple[tuple[float, float, float], ...]:
    """J about the pivot: J_cg + m (|r|^2 I - r r^T) + rig parts (erratum 8), 3x3 rows."""
    ixx, iyy, izz, ixy, ixz, iyz = p.inertia_cg
    x, y, z = p.cg
    m = p.mass
    r2 = x * x + y * y + z * z
    j = [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]
    r = (x, y, z)
    for i in range(3):
        for k in range(3):  # not +=: with (B,) arrays (heli_sysid.batch_model) ixy stands in two places
            j[i][k] = j[i][k] + m * ((r2 if i == k else 0.0) - r[i] * r[k])
        j[i][i] = j[i][i] + p.rig_inertia[i]
    return tuple(tuple(row) for row in j)


def _inv3(a: tuple[tuple[float, float, float], ...]) -> tuple[tuple[float, float, float], ...]:
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c00 = a11 * a22 - a12 * a21
    c01 = a02 * a21 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a10 * c01 + a20 * c02
    if not abs(det) > 0.0:
        raise ValueError("inertia tensor is singular")
    return (
        (c00 / det, c01 / det, c02 / det),
        ((a12 * a20 - a10 * a22) / det, (a00 * a22 - a02 * a20) / det, (a02 * a10 - a00 * a12) / det),
        ((a10 * a21 - a11 * a20) / det, (a01 * a20 - a00 * a21) / det, (a00 * a11 - a01 * a10) / det),
    )


Deriv = Callable[..., tuple[float, ...]]


def make_derivative(p: ModelParams, ops: Any = SCALAR_OPS, inverse: Callable[..., Any] = _inv3) -> Deriv:
    """Return ``f(state, T, Q, u_lat, u_lon, u_ped, rotor_on, friction_on) -> (dstate, T_tr)``.

    Torques about the pivot in body axes (erratum 8), summed as in eq. 3.36:
    main-rotor thrust tilted by flapping (3.17/3.18) x its lever, rotor drag torque
    -Q along the tip-path-plane axis (3.26-3.28), hub spring K_beta beta, gravity
    r_cg x m g_body (3.30-3.32), friction per body axis (3.33, erratum 11), tail rotor
    (3.19-3.25) as a heading hold, and J w' = tau - w x (J w + h_rotor).

    ``ops=numpy`` with ``p``'s fields (B,) arrays: states, inputs and outputs are (B,) arrays,
    ``inverse`` inverts the 3x3 rows of (B,) arrays of J.
    """
    j = inertia_about_pivot(p)
    ji = inverse(j)
    (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = j
    (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = ji
    xc, yc, zc = p.cg
    mg = p.mass * p.g
    xm, ym, zm = p.main_hub
    xt, _yt, zt = p.tail_hub
    # tail-rotor torque per newton of thrust along body +y (eq. 3.20): r_tr x e_y
    tux, tuy, tuz = -zt, 0.0, xt
    bx = i00 * tux + i01 * tuy + i02 * tuz
    by = i10 * tux + i11 * tuy + i12 * tuz
    bz = i20 * tux + i21 * tuy + i22 * tuz
    if ops.any(abs(bz) < 1e-12):
        raise ValueError("tail rotor has no yaw authority (tail hub x = 0)")
    kb = p.hub_stiffness
    t_tr_max = p.tail_thrust_max
    h_spin = p.spin_inertia * p.rotor_speed  # N m s along body +z (rotor turns about +z_down)
    tf_inv = 1.0 / p.tau_f
    ts_inv = 1.0 / p.tau_s
    a_lon, a_c, b_lat, b_d, c_lon, d_lat = p.a_lon, p.a_c, p.b_lat, p.b_d, p.c_lon, p.d_lat
    kx, ky, kz = p.coulomb
    mux, muy, muz = p.viscous
    eps_inv = 1.0 / p.coulomb_smoothing
    sin, cos, tanh, sqrt, clip = ops.sin, ops.cos, ops.tanh, ops.sqrt, ops.clip

    def f(
        s: State, thrust: float, drag: float, u_lat: float, u_lon: float, u_ped: float, rotor_on: bool, friction_on: bool
    ) -> tuple[tuple[float, ...], float]:
        q0, q1, q2, q3, wp, wq, wr, b1c, b1s, fc, fd = s
        # gravity in body axes: m g R^T e_z (third row of R(q)), eq. 3.30
        gx = mg * 2.0 * (q1 * q3 - q0 * q2)
        gy = mg * 2.0 * (q2 * q3 + q0 * q1)
        gz = mg * (1.0 - 2.0 * (q1 * q1 + q2 * q2))
        # eq. 3.32 as r_cg x F_G in body axes
        tx = yc * gz - zc * gy
        ty = zc * gx - xc * gz
        tz = xc * gy - yc * gx
        # angular momentum J w (+ spinning parts), gyroscopic term w x H
        hx = j00 * wp + j01 * wq + j02 * wr
        hy = j10 * wp + j11 * wq + j12 * wr
        hz = j20 * wp + j21 * wq + j22 * wr
        if rotor_on:
            hz += h_spin
            # tip-path-plane axis n (O_3 z, eq. 3.18 direction), normalised
            s1c = sin(b1c)
            s1s = sin(b1s)
            nz = cos(b1c) * cos(b1s)
            inv_n = 1.0 / sqrt(s1c * s1c + s1s * s1s + nz * nz)
            nx = s1c * inv_n
            ny = -s1s * inv_n
            nz *= inv_n
            # thrust F = -T n at the hub (3.17/3.18): r_mr x F; drag torque -Q n (3.27/3.28)
            tx += -thrust * (ym * nz - zm * ny) - drag * nx + kb * b1s
            ty += -thrust * (zm * nx - xm * nz) - drag * ny + kb * b1c
            tz += -thrust * (xm * ny - ym * nx) - drag * nz
            # Mettler flapping with flybar (erratum 7)
            db1c = -wq + (a_lon * u_lon + a_c * fc - b1c) * tf_inv
            db1s = -wp + (b_lat * u_lat + b_d * fd - b1s) * tf_inv
            dfc = -wq + (c_lon * u_lon - fc) * ts_inv
            dfd = -wp + (d_lat * u_lat - fd) * ts_inv
        else:
            db1c = db1s = dfc = dfd = 0.0
        tx -= wq * hz - wr * hy
        ty -= wr * hx - wp * hz
        tz -= wp * hy - wq * hx
        ax = i00 * tx + i01 * ty + i02 * tz
        ay = i10 * tx + i11 * ty + i12 * tz
        az = i20 * tx + i21 * ty + i22 * tz
        if rotor_on:
            # heading hold (3.19, erratum 10): cancel the yaw acceleration of all other
            # torques except the pivot friction, plus the pedal thrust U_ped (N)
            t_tr = -az / bz + u_ped
            # the tail blades have pitch stops: the heading hold cannot ask for more thrust
            t_tr = clip(t_tr, -t_tr_max, t_tr_max)
            ax += t_tr * bx
            ay += t_tr * by
            az += t_tr * bz
        else:
            t_tr = 0.0
        if friction_on:
            fx = -(kx * tanh(wp * eps_inv) + mux * wp)
            fy = -(ky * tanh(wq * eps_inv) + muy * wq)
            fz = -(kz * tanh(wr * eps_inv) + muz * wr)
            ax += i00 * fx + i01 * fy + i02 * fz
            ay += i10 * fx + i11 * fy + i12 * fz
            az += i20 * fx + i21 * fy + i22 * fz
        # quaternion kinematics q' = 1/2 q (x) (0, w) (erratum 3)
        return (
            (
                0.5 * (-q1 * wp - q2 * wq - q3 * wr),
                0.5 * (q0 * wp + q2 * wr - q3 * wq),
                0.5 * (q0 * wq - q1 * wr + q3 * wp),
                0.5 * (q0 * wr + q1 * wq - q2 * wp),
                ax,
                ay,
                az,
                db1c,
                db1s,
                dfc,
                dfd,
            ),
            t_tr,
        )

    return f


ROTATION_PER_STEP = 0.2  # rad: largest body rotation per RK4 step (|w| h); faster spins are sub-stepped
MAX_SUBSTEPS = 512  # per internal step; bounded torques and friction keep |w| far below 512 x 0.2 / h


def make_stepper(p: ModelParams) -> Callable[..., State]:
    """Return ``step(state, n, h, T, Q, u_lat, u_lon, u_ped, rotor_on, friction_on, held)``:
    ``n`` fixed RK4 steps of ``h`` s with the quaternion renormalised after each step.

    ``held``: the gimbal is held still (rates zero, attitude frozen); the rotor states
    still integrate with w = 0.

    Robustness (any finite, bounded input gives a finite state; HeliModel.step bounds the
    inputs): a step whose body rotation |w| h would exceed ROTATION_PER_STEP is split into
    sub-steps, so the RK4 solution of the quaternion kinematics and the gyroscopic term
    stays inside its stability region. A zero or non-finite quaternion norm raises
    ArithmeticError.
    """
    f = make_derivative(p)
    sqrt, ceil = math.sqrt, math.ceil

    def one(s: State, h: float, args: tuple, held: bool) -> State:
        h2 = 0.5 * h
        h6 = h / 6.0
        if held:
            s = (s[0], s[1], s[2], s[3], 0.0, 0.0, 0.0, *s[7:])
        # the stages written out per component (the same float operations in the same order as
        # a + h * k over zip(): bit-identical, without a list and a zip per stage)
        s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10 = s
        a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10 = f(s, *args)[0]
        b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10 = f(
            (s0 + h2 * a0, s1 + h2 * a1, s2 + h2 * a2, s3 + h2 * a3, s4 + h2 * a4, s5 + h2 * a5, s6 + h2 * a6,
             s7 + h2 * a7, s8 + h2 * a8, s9 + h2 * a9, s10 + h2 * a10), *args)[0]
        c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10 = f(
            (s0 + h2 * b0, s1 + h2 * b1, s2 + h2 * b2, s3 + h2 * b3, s4 + h2 * b4, s5 + h2 * b5, s6 + h2 * b6,
             s7 + h2 * b7, s8 + h2 * b8, s9 + h2 * b9, s10 + h2 * b10), *args)[0]
        d0, d1, d2, d3, d4, d5, d6, d7, d8, d9, d10 = f(
            (s0 + h * c0, s1 + h * c1, s2 + h * c2, s3 + h * c3, s4 + h * c4, s5 + h * c5, s6 + h * c6,
             s7 + h * c7, s8 + h * c8, s9 + h * c9, s10 + h * c10), *args)[0]
        if held:
            y0, y1, y2, y3, y4, y5, y6 = s0, s1, s2, s3, s4, s5, s6
        else:
            y0 = s0 + h6 * (a0 + 2.0 * (b0 + c0) + d0)
            y1 = s1 + h6 * (a1 + 2.0 * (b1 + c1) + d1)
            y2 = s2 + h6 * (a2 + 2.0 * (b2 + c2) + d2)
            y3 = s3 + h6 * (a3 + 2.0 * (b3 + c3) + d3)
            y4 = s4 + h6 * (a4 + 2.0 * (b4 + c4) + d4)
            y5 = s5 + h6 * (a5 + 2.0 * (b5 + c5) + d5)
            y6 = s6 + h6 * (a6 + 2.0 * (b6 + c6) + d6)
        n2 = y0 * y0 + y1 * y1 + y2 * y2 + y3 * y3
        if not 0.0 < n2 < math.inf:
            raise ArithmeticError(f"quaternion norm^2 {n2} after an RK4 step")
        inv = 1.0 / sqrt(n2)
        return (y0 * inv, y1 * inv, y2 * inv, y3 * inv, y4, y5, y6,
                s7 + h6 * (a7 + 2.0 * (b7 + c7) + d7), s8 + h6 * (a8 + 2.0 * (b8 + c8) + d8),
                s9 + h6 * (a9 + 2.0 * (b9 + c9) + d9), s10 + h6 * (a10 + 2.0 * (b10 + c10) + d10))

    def step(
        s: State, n: int, h: float, thrust: float, drag: float, u_lat: float, u_lon: float, u_ped: float,
        rotor_on: bool, friction_on: bool, held: bool,
    ) -> State:
        args = (thrust, drag, u_lat, u_lon, u_ped, rotor_on, friction_on)
        for _ in range(n):
            rot = (abs(s[4]) + abs(s[5]) + abs(s[6])) * h  # >= |w| h
            if rot > ROTATION_PER_STEP:
                m = min(ceil(rot / ROTATION_PER_STEP), MAX_SUBSTEPS)
                hm = h / m
                for _ in range(m):
                    s = one(s, hm, args, held)
            else:
                s = one(s, h, args, held)
        return s

    return step
