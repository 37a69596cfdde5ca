"""The vectorised model equals the plant core (HeliModel) step by step, per column."""

from __future__ import annotations

import numpy as np

from heli_model_sim.model import HeliModel, load_model_params
from heli_sysid import parameters as P
from heli_sysid.batch_model import BatchModel, initial_state, simulate


def _inputs(n, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack([0.018315 + 0.01 * rng.standard_normal(n), 0.3 * rng.standard_normal(n),
                            0.3 * rng.standard_normal(n), 0.1 * rng.standard_normal(n)])


def test_equals_helimodel():
    p = load_model_params()
    u = _inputs(60, 1)
    m = HeliModel(p)
    m.reset(rpy=(0.05, -0.02, 0.1))
    qs, ws = [m.quaternion], [m.rates]
    for uk in u:
        m.step(uk, 0.02)
        qs.append(m.quaternion)
        ws.append(m.rates)
    q2, w2 = simulate(p, u, rpy0=(0.05, -0.02, 0.1))
    assert np.abs(np.array(qs) - q2).max() < 1e-12
    assert np.abs(np.array(ws) - w2).max() < 1e-12


def test_columns_have_their_own_parameters():
    base = load_model_params()
    vals = [{"tau_f": 0.04, "cg.2": -0.006}, {"inertia_cg.0": 0.004, "hub_stiffness": 0.06}]
    keys = ("tau_f", "cg.2", "inertia_cg.0", "hub_stiffness")
    bm = BatchModel(base, {k: np.array([v.get(k, P.value_of(base, k)) for v in vals]) for k in keys}, 2)
    m0 = HeliModel(base)
    s = initial_state(np.tile(m0.quaternion_zdown, (2, 1)), np.zeros((2, 3)))
    u = _inputs(30, 2)
    models = [HeliModel(P.with_values(base, v)) for v in vals]
    for uk in u:
        s = bm.step(s, np.tile(uk[:, None], (1, 2)), 0.02)
        for m in models:
            m.step(uk, 0.02)
    for i, m in enumerate(models):
        assert np.abs(s[:, i] - np.array(m.state_zdown)).max() < 1e-12
