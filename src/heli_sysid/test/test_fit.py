"""A small output-error fit on short synthetic closed-loop data recovers the parameters it was given."""

from __future__ import annotations

import numpy as np

from heli_controller.excitation import Excitation
from heli_model_sim.model import load_model_params
from heli_sysid import parameters as P
from heli_sysid.fit import fit
from heli_sysid.recording import closed_loop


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


def test_unseparable_parameter_is_held_at_prior():
    """C_lon (cyclic -> flybar) barely acts in a pedal-only run: held at its prior, not fitted."""
    base = load_model_params()
    rec = closed_loop(base, Excitation("multisine", channels=("pedal",), period=10.0), duration=8.0, seed=1)
    res = fit(base, [rec], ["viscous.2", "c_lon"], seg_len=25, max_nfev=8, rounds=2)
    assert "viscous.2" in res.fitted
    assert "c_lon" in res.held and res.value["c_lon"] == P.value_of(base, "c_lon")


def test_covariance_follows_the_keys_not_the_pivot_order():
    """cov is labelled by the keys, not by the pivoted-QR order (b_lat nearly aliases tau_f, so the pivot
    never follows the key order): each key's variance is the same whichever order the keys come in."""
    from heli_sysid.fit import N_LOCAL, identifiability

    rng = np.random.default_rng(0)
    s, m = 3, 42  # m: 7 samples x 6 residuals (attitude, rate)
    jl = rng.standard_normal((s, m, N_LOCAL))
    x, y, z = rng.standard_normal((3, s, m))
    cols = {"tau_f": 10.0 * x, "b_lat": 10.0 * x + 0.5 * y, "viscous.2": 0.1 * z}
    r0 = 0.01 * rng.standard_normal((s, m))
    var = []
    for keys in (["tau_f", "b_lat", "viscous.2"], ["viscous.2", "b_lat", "tau_f"]):
        info = identifiability(r0, np.stack([cols[k] for k in keys], axis=-1), jl, keys, 3, max_rel_ci=np.inf)
        assert info["cov_keys"] == keys and info["separable"] != keys, (info["cov_keys"], info["separable"])
        var.append(dict(zip(keys, np.diag(info["cov"]), strict=True)))
    for k in cols:
        assert np.isclose(var[0][k], var[1][k], rtol=1e-6), (k, var)
