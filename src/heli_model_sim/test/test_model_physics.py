"""Physics sanity of the model core: energy, momentum, RK4 convergence, unit norm,
inflow solution, heading hold, frames at the boundary, hold, parameter validation."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
import yaml

from heli_model_sim import zdown
from heli_model_sim.dynamics import make_derivative, rotor_thrust
from heli_model_sim.model import HeliModel, load_model_params
from heli_model_sim.model_params import ModelParamsError, default_model_file, params_from_dict
from heli_msgs_py.quaternion import angle_between, from_euler_zyx, to_euler_zyx, to_matrix

P = load_model_params()
HOVER = P.hover_collective
RNG = np.random.default_rng(42)


def test_energy_and_vertical_momentum_conserved_with_friction_and_rotors_off() -> None:
    """Pendulum with a 3-D initial spin: energy within 0.1 % over 10 s, and (gravity has no
    vertical torque) the vertical angular momentum too. Checks J w' = tau - w x J w."""
    m = HeliModel(P, rotors_on=False, friction_on=False)
    m.reset(rpy=(0.2, -0.3, 0.1), rates=(0.8, -0.5, 1.2))
    e0 = m.mechanical_energy()

    def l_vert() -> float:
        w = zdown.vec(m.rates)  # z-down body rates
        return float((to_matrix(m.quaternion_zdown) @ (m.inertia @ np.array(w)))[2])

    l0 = l_vert()
    assert e0 > 0.01
    swing = []
    for _ in range(500):  # 10 s
        m.step([0, 0, 0, 0], 0.02)
        assert abs(m.mechanical_energy() - e0) <= 1e-3 * e0
        assert abs(l_vert() - l0) <= 1e-3 * abs(l0)
        swing.append(m.rpy_zdown[1])
    assert np.ptp(swing) > 1.0  # it really swung (rad)


def test_rk4_halving_the_step_changes_5s_trajectory_by_less_than_1e_4_rad() -> None:
    u = [HOVER, 0.05, -0.03, 0.004]
    out = []
    for dt in (0.002, 0.001):
        m = HeliModel(P, dt=dt)
        m.reset(rpy=(0.05, -0.02, 0.0))
        for _ in range(250):
            m.step(u, 0.02)
        out.append(m)
    q0, q1 = out[0].quaternion, out[1].quaternion
    err = 2 * np.linalg.norm(q0 - np.sign(q0 @ q1) * q1)  # rotation angle for small differences (arccos loses it)
    assert err < 1e-4
    assert np.max(np.abs(out[0].rates - out[1].rates)) < 1e-3
    assert angle_between(out[0].quaternion, from_euler_zyx(0.05, -0.02, 0.0)) > 0.1  # it moved


def test_quaternion_stays_unit_norm() -> None:
    m = HeliModel(P)
    m.reset(rates=(1.0, -2.0, 3.0))
    for k in range(1000):
        m.step([HOVER, 0.3 * math.sin(0.1 * k), 0.2, 0.05], 0.02)
        assert abs(np.linalg.norm(m.quaternion) - 1.0) < 1e-12
        assert np.all(np.isfinite(m.rates))


def test_inflow_solves_eqs_3_15a_3_16() -> None:
    k = P.air_density * P.rotor_speed * P.rotor_radius**2 * P.lift_slope * P.blades * P.blade_chord / 4
    area = math.pi * P.rotor_radius**2
    thrusts = []
    for u in (-0.05, -0.01, 0.0, 0.005, HOVER, 0.05, 0.1):
        r = rotor_thrust(P, u)
        w_b = 2 / 3 * P.rotor_speed * P.rotor_radius * u
        assert r.thrust == pytest.approx(k * (w_b - r.inflow), abs=1e-12)  # 3.15a
        assert abs(r.inflow) == pytest.approx(math.sqrt(abs(r.thrust) / (2 * P.air_density * area)), abs=1e-12)  # 3.16a
        assert r.drag_torque == pytest.approx(P.drag_a * abs(r.thrust) ** 1.5 + P.drag_b)  # 3.26
        thrusts.append(r.thrust)
    assert all(a < b for a, b in itertools.pairwise(thrusts))
    assert rotor_thrust(P, 0.05).thrust == pytest.approx(-rotor_thrust(P, -0.05).thrust)
    assert rotor_thrust(P, 0.05, rotor_on=False).thrust == 0.0


def test_heading_hold_cancels_yaw_acceleration_and_pedal_adds_thrust() -> None:
    f = make_derivative(P)
    r = rotor_thrust(P, HOVER)
    for _ in range(20):
        q = RNG.normal(size=4)
        q /= np.linalg.norm(q)
        s = (*q, *RNG.normal(0, 1.0, 3), *RNG.normal(0, 0.1, 4))
        d0, t0 = f(s, r.thrust, r.drag_torque, 0.1, -0.1, 0.0, True, False)
        d1, t1 = f(s, r.thrust, r.drag_torque, 0.1, -0.1, 0.01, True, False)
        assert abs(d0[6]) < 1e-10  # no yaw acceleration without pedal (friction off)
        assert t1 - t0 == pytest.approx(0.01)  # U_ped adds thrust (N)
        assert d1[6] < 0  # thesis: U_ped > 0 -> negative (z-down) yaw


def test_boundary_frames_flu() -> None:
    m = HeliModel(P)
    rpy = (0.3, -0.4, 1.1)
    m.reset(rpy=rpy, rates=(0.1, 0.2, 0.3))
    assert np.allclose(m.rpy, rpy)
    assert np.allclose(m.rpy_zdown, zdown.rpy(rpy))
    assert np.allclose(m.rates, (0.1, 0.2, 0.3))
    assert np.allclose(m.state_zdown[4:7], (0.1, -0.2, -0.3))
    t = np.diag([1.0, -1.0, -1.0])
    assert np.allclose(to_matrix(m.quaternion), t @ to_matrix(m.quaternion_zdown) @ t)
    # zdown maps are involutions and agree with the ZYX helpers
    for a in RNG.uniform(-1.2, 1.2, (10, 3)):
        assert np.allclose(to_euler_zyx(np.array(zdown.quat(from_euler_zyx(*a)))), zdown.rpy(a))
        assert np.allclose(zdown.quat(zdown.quat(from_euler_zyx(*a))), from_euler_zyx(*a))


def test_specific_force_and_field_at_rest_are_gravity_up_and_rotated_earth_field() -> None:
    m = HeliModel(P, rotors_on=False)
    m.reset()
    assert np.allclose(m.specific_force, (0, 0, P.g), atol=1e-12)  # 1 g up, FLU
    assert np.linalg.norm(m.magnetic_field) == pytest.approx(P.earth_field_total)
    assert m.magnetic_field[2] > 0  # inclination < 0 (southern hemisphere): field points up
    m.reset(rpy=(0.7, -0.3, 2.0))
    r = to_matrix(m.quaternion)
    assert np.allclose(m.specific_force, r.T @ [0, 0, P.g], atol=1e-12)
    assert np.allclose(m.magnetic_field, r.T @ m.earth_field_rig, atol=1e-18)


def test_imu_offset_adds_centripetal_acceleration() -> None:
    p = dataclasses.replace(P, imu_position=(0.1, 0.0, 0.0))
    m = HeliModel(p, rotors_on=False, friction_on=False)
    m.reset(rates=(0.0, 0.0, 2.0))  # spin about the vertical: a = -w^2 r at the IMU
    f = m.specific_force
    assert f[0] == pytest.approx(-(2.0**2) * 0.1, abs=1e-3)


def test_held_gimbal_keeps_attitude_but_rotor_states_integrate() -> None:
    m = HeliModel(P)
    m.reset(rpy=(0.1, 0.2, 0.3))
    q0 = m.quaternion
    m.held = True
    for _ in range(50):
        m.step([HOVER, 0.2, 0.1, 0.05], 0.02)
    assert np.allclose(m.quaternion, q0) and np.allclose(m.rates, 0.0)
    assert m.rotor_state["beta_1s"] > 0.01 and m.rotor_state["beta_1c"] > 0.005
    m.held = False
    m.step([HOVER, 0.2, 0.1, 0.05], 0.2)
    assert angle_between(m.quaternion, q0) > 1e-4


def test_step_rejects_bad_input_and_dt() -> None:
    m = HeliModel(P)
    with pytest.raises(ValueError):
        m.step([float("nan"), 0, 0, 0])
    with pytest.raises(ValueError):
        HeliModel(P, dt=0.004)
    m.step([HOVER, 0, 0, 0], 0.005)  # not a multiple of dt: remainder step
    assert m.time == pytest.approx(0.005)


def test_params_file_validation() -> None:
    with open(default_model_file(), encoding="utf-8") as f:
        d = yaml.safe_load(f)
    assert params_from_dict(d) == P
    bad = yaml.safe_load(yaml.safe_dump(d))
    bad["body"]["masss"] = 1.0
    with pytest.raises(ModelParamsError, match="masss"):
        params_from_dict(bad)
    bad = yaml.safe_load(yaml.safe_dump(d))
    bad["body"]["mass"] = float("nan")
    with pytest.raises(ModelParamsError, match="finite"):
        params_from_dict(bad)
    bad = yaml.safe_load(yaml.safe_dump(d))
    del bad["flapping"]["tau_f"]
    with pytest.raises(ModelParamsError, match="tau_f"):
        params_from_dict(bad)
    bad = yaml.safe_load(yaml.safe_dump(d))
    bad["body"]["cg"] = [0.0, 0.0]
    with pytest.raises(ModelParamsError, match="3 numbers"):
        params_from_dict(bad)
    assert P.mass == 0.670
