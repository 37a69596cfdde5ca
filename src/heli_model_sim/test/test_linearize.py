"""linearize: central-difference Jacobians, and the hover linear model against the nonlinear core."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_model_sim.linearize import STATES, hover_model, jacobians
from heli_model_sim.model import HeliModel, load_model_params


def test_jacobians_of_an_analytic_function():
    def f(x, u):
        return np.array([math.sin(x[0]) * x[1] + u[0] ** 2, x[0] * u[1], math.exp(x[1]) - u[0] * u[1]])

    x0, u0 = np.array([0.3, -0.7]), np.array([0.5, 2.0])
    a, b = jacobians(f, x0, u0)
    assert a == pytest.approx(np.array([[math.cos(0.3) * -0.7, math.sin(0.3)], [2.0, 0.0], [0.0, math.exp(-0.7)]]), abs=1e-8)
    assert b == pytest.approx(np.array([[1.0, 0.0], [0.0, 0.3], [-2.0, -0.5]]), abs=1e-8)


def test_hover_model_structure():
    lm = hover_model()
    assert lm.a.shape == (10, 10) and lm.b.shape == (10, 3) and lm.states == STATES
    assert lm.collective == load_model_params().hover_collective
    assert lm.a[0:3, 3:6] == pytest.approx(np.eye(3))  # level: Euler rates = body rates
    assert lm.a[6:, 0:3] == pytest.approx(0.0)  # flapping does not see the attitude (erratum 7)
    assert np.all(np.linalg.eigvals(lm.a[6:, 6:]).real < 0)  # ... and is stable on its own
    assert max(np.linalg.eigvals(lm.a).real) > 0.5  # the gimbal at hover is unstable (CG above the pivot)
    assert np.max(np.abs(lm.residual)) < 0.5  # hover is close to an equilibrium of the core


def _linear_sim(lm, x0: np.ndarray, du: np.ndarray, t: float, h: float = 1e-3) -> np.ndarray:
    x = x0.copy()
    f = lambda x: lm.a @ x + lm.b @ du + lm.residual  # noqa: E731
    for _ in range(round(t / h)):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.mark.parametrize("du", [(0.02, 0.0, 0.0), (0.0, 0.02, 0.0), (0.0, 0.0, 0.002)])
def test_linear_model_predicts_the_nonlinear_core_near_hover(du):
    """Small input steps from hover (friction off, as in the linear model): the attitude and
    rates after 0.3 s agree with the linear prediction within 5 % of the motion."""
    lm = hover_model()
    p = load_model_params()
    m = HeliModel(p, friction_on=False)
    x0 = np.zeros(10)
    x0[:3] = [0.002, -0.001, 0.003]
    x0[3:6] = [0.01, -0.005, 0.002]
    m.reset(rpy=x0[:3], rates=x0[3:6])
    m.step([p.hover_collective, *du], duration=0.3)
    y_nl = np.concatenate([m.rpy, m.rates])
    y_lin = _linear_sim(lm, x0, np.array(du), 0.3)[:6]
    motion = np.max(np.abs(y_nl - x0[:6]))
    assert motion > 1e-3
    assert np.max(np.abs(y_nl - y_lin)) < 0.05 * motion, (y_nl, y_lin)
