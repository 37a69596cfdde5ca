"""The model core never produces a non-finite state from a finite command sequence
(issue 11 item 5), and says so (NonFiniteStateError) instead of storing one."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from heli_model_sim.dynamics import rotor_thrust
from heli_model_sim.model import HeliModel, NonFiniteStateError, load_model_params

P = load_model_params()
HUGE = (1e3, 1e300, sys.float_info.max, -sys.float_info.max, 5e-324, -1e308)


def _random_command(rng: np.random.Generator) -> list[float]:
    """One finite command: per channel small, in the servo range, or any magnitude up to float max."""
    u = []
    for _ in range(4):
        kind = rng.integers(4)
        if kind == 0:
            x = rng.normal(0.0, 0.05)
        elif kind == 1:
            x = rng.uniform(-1.5, 1.5)
        elif kind == 2:
            x = math.copysign(10.0 ** rng.uniform(-320.0, 308.25), rng.uniform(-1, 1))
        else:
            x = float(rng.choice(HUGE))
        assert math.isfinite(x)
        u.append(float(x))
    return u


def _assert_finite(m: HeliModel, where: str) -> None:
    s = m.state_zdown
    assert all(math.isfinite(x) for x in s), f"{where}: state {s}"
    assert abs(math.sqrt(sum(x * x for x in s[:4])) - 1.0) < 1e-9, f"{where}: |q| != 1"
    for name, v in (("rpy", m.rpy), ("specific_force", m.specific_force), ("magnetic_field", m.magnetic_field), ("rates", m.rates)):
        assert np.all(np.isfinite(v)), f"{where}: {name} {v}"
    assert all(math.isfinite(v) for v in m.rotor_state.values()), f"{where}: rotor_state {m.rotor_state}"


@pytest.mark.parametrize("seed", range(24))
def test_random_finite_command_sequences_keep_the_state_finite(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m = HeliModel(P, rotors_on=bool(seed % 5), friction_on=bool(seed % 7))
    m.reset(rpy=rng.uniform(-3, 3, 3), rates=rng.uniform(-5, 5, 3))
    hold = rng.integers(1, 30)  # commands held for several samples, like a stuck controller
    u = _random_command(rng)
    for k in range(120):
        if k % hold == 0:
            u = _random_command(rng)
        duration = 0.02 if rng.random() < 0.9 else float(rng.uniform(0.0, 0.05))
        m.step(u, duration)
        _assert_finite(m, f"seed {seed} step {k} u={u}")
    assert m.time > 1.0


@pytest.mark.parametrize("u_col", [1e3, 1e300, -1e300, sys.float_info.max])
def test_huge_collective_gives_the_stall_thrust_and_a_finite_run(u_col: float) -> None:
    r = rotor_thrust(P, u_col)
    stall = rotor_thrust(P, math.copysign(P.stall_pitch, u_col))
    assert r == stall
    assert abs(r.thrust) > 10 * abs(rotor_thrust(P, P.hover_collective).thrust)  # stall is not zero thrust
    m = HeliModel(P)
    peak = 0.0
    for k in range(500):  # 10 s
        m.step([u_col, 0.0, 0.0, 0.0], 0.02)
        _assert_finite(m, f"U_col={u_col} step {k}")
        peak = max(peak, float(np.abs(m.rates).max()))
    assert peak > 1.0  # rad/s: the stalled rotor really drives the rig


def test_inputs_beyond_the_core_bounds_have_no_further_effect() -> None:
    runs = []
    for scale in (1.0, 1e6):
        m = HeliModel(P)
        for _ in range(100):
            m.step([P.stall_pitch * scale, 1.75 * scale, -1.75 * scale, P.tail_thrust_max * scale], 0.02)
        runs.append(m.state_zdown)
    assert runs[0] == runs[1]
    m = HeliModel(P)
    m.step([P.stall_pitch * 0.5, 0.5, -0.5, 0.5], 0.02)
    assert m.state_zdown != runs[0]  # inside the bounds the inputs do act


def test_a_step_that_would_end_non_finite_raises_and_keeps_the_last_finite_state() -> None:
    m = HeliModel(P)
    m.step([P.hover_collective, 0.0, 0.0, 0.0], 0.02)
    m.reset(rpy=m.rpy, rates=(1e300, 1e300, 1e300), time=m.time)  # finite, but a spin no integrator survives
    bad = m.state_zdown
    t, u = m.time, m.inputs
    with pytest.raises(NonFiniteStateError, match="non-finite"):
        m.step([0.5, 0.0, 0.0, 0.0], 0.02)
    assert m.state_zdown == bad and m.time == t and m.inputs == u
    m.reset()
    m.step([P.hover_collective, 0.0, 0.0, 0.0], 0.02)
    _assert_finite(m, "after reset")


@pytest.mark.parametrize("bad", [[math.nan, 0, 0, 0], [0, math.inf, 0, 0], [0, 0, -math.inf, 0]])
def test_non_finite_inputs_are_refused_and_change_nothing(bad: list[float]) -> None:
    m = HeliModel(P)
    s = m.state_zdown
    with pytest.raises(ValueError, match="non-finite input"):
        m.step(bad, 0.02)
    with pytest.raises(ValueError, match="duration"):
        m.step([0, 0, 0, 0], math.inf)
    assert m.state_zdown == s and m.time == 0.0


def test_fast_spins_are_sub_stepped_not_diverging() -> None:
    """A 300 rad/s spin (0.6 rad per 2 ms step) with rotors off: energy stays within 1e-3."""
    m = HeliModel(P, rotors_on=False, friction_on=False)
    m.reset(rates=(300.0, -50.0, 120.0))
    e0 = m.mechanical_energy()
    for _ in range(50):
        m.step([0, 0, 0, 0], 0.02)
        _assert_finite(m, "spin")
    assert abs(m.mechanical_energy() - e0) < 1e-3 * e0
