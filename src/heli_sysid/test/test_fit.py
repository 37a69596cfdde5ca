"""A small output-error fit on short synthetic closed-loop data recovers the parameters it was given."""

from __future__ import annotations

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
