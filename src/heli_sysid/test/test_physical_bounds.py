"""Every model sysid can write, and every truth bench_sysid.py perturbs, passes the physical
validation of heli_model_sim.model_params (issue 21): the fit's factor bounds are cut to it."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from heli_model_sim.model import HeliModel
from heli_model_sim.model_params import ModelParamsError, check_physical, default_model_file, load_model_params, params_from_dict
from heli_msgs_py.yaml_file import load_mapping
from heli_sysid import parameters as P

BASE = load_model_params()
KEYS = [c.key for c in P.CANDIDATES]


def _writes(values: dict[str, float]) -> None:
    """The model.yaml sysid would write for ``values`` loads (as cli.run checks) and builds a plant."""
    doc = P.yaml_with_values(load_mapping(default_model_file()), values)
    p = params_from_dict(doc)
    HeliModel(p)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_bench_sysid_truths_are_physical(seed):
    """bench_sysid.py's truths: every default-set candidate x U(0.7, 1.3), rng 100 + seed."""
    rng = np.random.default_rng(100 + seed)
    tv = {k: P.value_of(BASE, k) * rng.uniform(0.7, 1.3) for k in P.DEFAULT_SET}
    check_physical(P.with_values(BASE, tv))
    _writes(tv)


@pytest.mark.parametrize("factor", [0.7, 1.3])
def test_bench_extremes_together_are_physical(factor):
    _writes({k: P.value_of(BASE, k) * factor for k in P.DEFAULT_SET})


def test_every_fit_inside_the_factor_bounds_is_physical():
    """The fit keeps each factor in factor_bounds: each candidate at either end, and all at
    their lower / upper ends together, is a model sysid may write; just past an end is not."""
    prior = {k: P.value_of(BASE, k) for k in KEYS}
    lb, ub = P.factor_bounds(KEYS, prior)
    assert np.all(lb >= 0.2) and np.all(ub <= 5.0) and np.all(lb < 1.0) and np.all(ub > 1.0)
    for ends in (lb, ub):
        _writes({k: prior[k] * f for k, f in zip(KEYS, ends, strict=True)})
    for (i, k), ends in itertools.product(enumerate(KEYS), (lb, ub)):
        _writes({k: prior[k] * ends[i]})
    cut = [(k, lb[i], ub[i]) for i, k in enumerate(KEYS) if lb[i] > 0.2 or ub[i] < 5.0]
    assert cut, "belt_cpx.yaml's x0.2-x5 range never reaches a physical bound (then this test shows nothing)"
    for k, lo, hi in cut:
        past = {k: prior[k] * (hi * 1.01 if hi < 5.0 else lo * 0.99)}
        with pytest.raises(ModelParamsError):
            _writes(past)


def test_factor_bounds_follow_the_prior():
    """A prior near a bound leaves the fit less room: A_c = 2.5 rad/rad (bound 3) -> factor <= 1.2."""
    import dataclasses

    prior = {k: P.value_of(dataclasses.replace(BASE, a_c=2.5), k) for k in ("a_c", "cg.2")}
    lb, ub = P.factor_bounds(["a_c", "cg.2"], prior)
    assert ub[0] == pytest.approx(1.2) and lb[0] == 0.2
    assert lb[1] == 0.2 and ub[1] == 5.0  # cg z -5 mm: x5 = -25 mm, far inside +-0.5 m (a negative prior)
