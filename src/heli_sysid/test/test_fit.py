"""A small output-error fit on short synthetic closed-loop data recovers the parameters it was given."""

from __future__ import annotations

import numpy as np
import pytest

from heli_controller.excitation import Excitation
from heli_model_sim.model import load_model_params
from heli_model_sim.model_params import check_physical
from heli_sysid import parameters as P
from heli_sysid.fit import N_LOCAL, fit, select, uncertainty
from heli_sysid.recording import closed_loop


@pytest.mark.slow  # ~12 s under load: a fit over two closed-loop recordings
def test_recovers_three_parameters():
    base = load_model_params()
    keys = ["tau_f", "b_lat", "viscous.2"]
    truth_vals = {k: P.value_of(base, k) * f for k, f in zip(keys, (0.8, 1.25, 1.2), strict=True)}
    truth = P.with_values(base, truth_vals)
    rec = closed_loop(truth, Excitation("multisine", channels=("lateral", "longitudinal", "pedal"), period=10.0), duration=13.0, seed=3)
    res = fit(base, [rec], keys, seg_len=25, max_nfev=15, rounds=2)
    assert set(res.fitted) == set(keys), res.held
    for k in keys:
        err = res.value[k] / truth_vals[k] - 1.0
        assert abs(err) < 0.05, (k, res.value[k], truth_vals[k], res.ci95.get(k))
        assert abs(res.value[k] - truth_vals[k]) < max(res.ci95[k], 0.01 * abs(truth_vals[k])) * 1.5, (k, res.ci95[k])
    assert res.rms_att_deg < 0.5
    check_physical(res.params(base))  # the twin sysid writes is a physical model (issue 21)


@pytest.mark.slow
def test_unseparable_parameter_is_held_at_prior():
    """C_lon (cyclic -> flybar) barely acts in a pedal-only run: held at its prior, not fitted."""
    base = load_model_params()
    rec = closed_loop(base, Excitation("multisine", channels=("pedal",), period=10.0), duration=8.0, seed=1)
    res = fit(base, [rec], ["viscous.2", "c_lon"], seg_len=25, max_nfev=8, rounds=2)
    assert "viscous.2" in res.fitted
    assert "c_lon" in res.held and res.value["c_lon"] == P.value_of(base, "c_lon")


def _synthetic(seed: int = 0, s: int = 30, m: int = 42, coloured: float = 0.0):
    """Segments' local Jacobians, three global columns (b_lat nearly a copy of tau_f) and residuals
    (AR(1) in time with coefficient ``coloured`` within each segment; a sample = 6 residuals)."""
    rng = np.random.default_rng(seed)
    jl = rng.standard_normal((s, m, N_LOCAL))
    x, y, z = rng.standard_normal((3, s, m))
    cols = {"tau_f": 10.0 * x, "b_lat": 10.0 * x + 0.5 * y, "viscous.2": 0.1 * z}
    e = rng.standard_normal((s, m))
    for k in range(6, m):
        e[:, k] += coloured * e[:, k - 6]
    return jl, cols, 0.01 * e


def test_covariance_follows_the_fitted_keys():
    """cov is labelled by the fitted keys in the caller's order: each key's variance is the same whichever
    order the keys come in."""
    jl, cols, r0 = _synthetic()
    var = []
    for keys in (["tau_f", "b_lat", "viscous.2"], ["viscous.2", "b_lat", "tau_f"]):
        u = uncertainty(r0, np.stack([cols[k] for k in keys], axis=-1), jl, keys, keys)
        assert u.fitted == keys
        var.append(dict(zip(keys, np.diag(u.cov), strict=True)))
    for k in cols:
        assert np.isclose(var[0][k], var[1][k], rtol=1e-6), (k, var)


def test_coloured_residuals_widen_the_interval():
    """Strongly autocorrelated residuals give a wider interval than white ones of the same size."""
    keys = ["viscous.2"]
    out = []
    for rho in (0.0, 0.9):
        jl, cols, r0 = _synthetic(seed=1, coloured=rho)
        r0 = r0 / np.std(r0) * 0.01
        u = uncertainty(r0, cols["viscous.2"][..., None], jl, keys, keys)
        out.append(float(u.ci95()[0]))
    assert out[1] > 2.0 * out[0], out


def test_correlated_pair_held_and_held_prior_widens_the_other():
    """A pair with |r| > 0.95: one is held at its prior, and its prior uncertainty widens the other's interval
    (data part narrow, total wide): never 'identified' narrow while it moves with a wrong prior."""
    jl, cols, r0 = _synthetic(seed=2)
    keys = ["tau_f", "b_lat", "viscous.2"]
    jg = np.stack([cols[k] for k in keys], axis=-1)
    fitted, held, u = select(r0, jg, jl, keys, max_rel_ci=10.0)
    assert len(held) == 1 and next(iter(held)) in ("tau_f", "b_lat") and "not separable from" in next(iter(held.values()))
    other = ({"tau_f", "b_lat"} - set(held)).pop()
    i = fitted.index(other)
    data = 1.96 * np.sqrt(u.cov_data[i, i])
    assert u.ci95()[i] > 5.0 * data, (u.ci95()[i], data)
    assert u.alias.shape == (2, 1) and abs(u.alias[i, 0]) > 0.5
