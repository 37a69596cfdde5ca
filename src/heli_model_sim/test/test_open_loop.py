"""Open-loop cases of thesis section 4.5 as assertions on the model core.

Angles are the THESIS z-down ZYX angles (HeliModel.rpy_zdown) unless a line says FLU
(HeliModel.rpy: pitch and yaw have the opposite sign).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from heli_model_sim.model import HeliModel, load_model_params
from heli_msgs_py.quaternion import angle_between, from_euler_zyx
from heli_msgs_py.units import RAD_PER_DEG

P = load_model_params()
HOVER = P.hover_collective


def run(u, t_end: float, rotors_on: bool = True, sample: float = 0.02) -> tuple[np.ndarray, np.ndarray, HeliModel]:
    """Simulate from level rest; return times, thesis z-down rpy (N, 3) and the model."""
    m = HeliModel(P, dt=0.002, rotors_on=rotors_on)
    m.reset()
    ts, angles = [0.0], [m.rpy_zdown]
    for _ in range(round(t_end / sample)):
        m.step(u, sample)
        ts.append(m.time)
        angles.append(m.rpy_zdown)
    return np.array(ts), np.array(angles), m


def at(ts: np.ndarray, a: np.ndarray, t: float) -> np.ndarray:
    return a[int(np.argmin(np.abs(ts - t)))]


def test_hover_collective_is_thesis_value_and_balances_gravity_torque() -> None:
    assert pytest.approx(0.018315) == HOVER  # erratum 12: not 0.0018135
    m = HeliModel(P)
    m.reset()
    m.step([HOVER, 0, 0, 0], 0.0)  # set the input, no time
    wdot_hover = m._wdot
    m.step([0.5 * HOVER, 0, 0, 0], 0.0)
    wdot_half = m._wdot
    assert abs(wdot_hover[1]) < 1e-6  # rad/s^2: pitch torque balanced at level
    assert abs(wdot_half[1]) > 1e-2  # and it is the collective that balances it


def test_zero_controls_damped_pendulum_in_pitch_settles_at_minus_90_minus_alpha_cg() -> None:
    """4.5.1: zero controls, both rotors stopped -> damped pitch pendulum, theta* = -90 deg - alpha_cg."""
    m = HeliModel(P, rotors_on=False)
    m.reset()
    theta_star = -math.pi / 2 - P.alpha_cg
    energies = []
    first_pitch = None
    for k in range(3000):  # 60 s (settles in ~35 s)
        m.step([0, 0, 0, 0], 0.02)
        q = m.quaternion_zdown
        assert abs(q[1]) < 1e-9 and abs(q[3]) < 1e-9  # rotation stays about y only: roll and yaw unchanged
        if k == 10:
            first_pitch = m.rpy_zdown[1]
        if k % 250 == 249 and m.time < 30.5:
            energies.append(m.mechanical_energy())
    assert first_pitch is not None and first_pitch < 0  # falls nose down (thesis sign)
    assert all(a > b for a, b in itertools.pairwise(energies))  # damped
    q_star = from_euler_zyx(0.0, theta_star, 0.0)
    assert angle_between(m.quaternion_zdown, q_star) < 2 * RAD_PER_DEG
    assert np.all(np.abs(m.rates) < 0.02)


def test_hover_near_still_first_second_then_roll_and_pitch_diverge_by_3s() -> None:
    """4.5.2: U_col = 0.018315, cyclic and pedal 0."""
    ts, a, _ = run([HOVER, 0, 0, 0], 3.0)
    first = a[ts <= 1.0 + 1e-9]
    assert np.max(np.abs(first[:, :2])) < 1.5 * RAD_PER_DEG
    r1, r3 = np.abs(at(ts, a, 1.0)), np.abs(at(ts, a, 3.0))
    assert max(r3[0], r3[1]) > 5 * RAD_PER_DEG
    assert r3[0] > 3 * r1[0] and r3[1] > 3 * r1[1]  # both roll and pitch grow (unstable)


def test_pedal_gives_negative_yaw_thesis_sign_and_less_roll_pitch_than_hover() -> None:
    """4.5.3: U_ped = 0.01 with U_lat = 0.0075 trimming the tail-rotor roll."""
    _ts, a, m = run([HOVER, 0.0075, 0, 0.01], 3.0)
    _, a_hover, _ = run([HOVER, 0, 0, 0], 3.0)
    assert a[-1, 2] < -20 * RAD_PER_DEG  # thesis z-down yaw goes negative
    assert m.rpy[2] > 20 * RAD_PER_DEG  # = positive FLU yaw
    assert np.all(np.diff(a[5:, 2]) < 0)  # monotonic
    assert np.max(np.abs(a[-1, :2])) < np.max(np.abs(a_hover[-1, :2]))


@pytest.mark.parametrize(("u_lat", "u_lon"), [(0.1, 0.0), (0.0, 0.1)])
def test_cyclic_mostly_moves_its_own_axis_and_yaw_stays_near_zero(u_lat: float, u_lon: float) -> None:
    """4.5.4: U_lat = 0.1 -> mostly roll; U_lon = 0.1 -> mostly pitch; no pedal -> yaw ~ 0."""
    ts, a, m = run([HOVER, u_lat, u_lon, 0], 3.0)
    main, other = (0, 1) if u_lat else (1, 0)
    for t in (1.0, 2.0, 3.0):
        v = at(ts, a, t)
        assert abs(v[main]) > abs(v[other]), f"t={t}: {v / RAD_PER_DEG} deg"
    assert a[-1, main] > 10 * RAD_PER_DEG  # positive thesis roll / pitch for a positive cyclic
    if u_lon:
        assert m.rpy[1] < 0  # U_lon > 0 raises the thesis pitch = negative FLU pitch
    early = ts <= 2.0 + 1e-9
    yaw, tilt = np.abs(a[early, 2]), np.max(np.abs(a[early, :2]), axis=1)
    assert np.all(yaw <= 0.2 * tilt + 1e-6) and np.all(yaw < 3 * RAD_PER_DEG)
