"""The offline closed loop refuses a non-physical model before it simulates (issue 21)."""

from __future__ import annotations

import dataclasses

import pytest

from heli_bringup.closed_loop import simulate
from heli_model_sim.model_params import ModelParamsError, load_model_params


@pytest.mark.parametrize(("change", "expect"), [
    ({"inertia_cg": (-0.003, 0.0085, 0.0075, 0.0, 0.0, 0.0)}, "inertia_cg"),
    ({"inertia_cg": (0.003, 0.0085, 0.0075, 0.008, 0.0, 0.0)}, "not positive definite"),
    ({"rotor_speed": 1e308}, "main_rotor.speed"),
])
def test_closed_loop_refuses_unphysical_model(change, expect):
    with pytest.raises(ModelParamsError, match=expect):
        simulate(model_params=dataclasses.replace(load_model_params(), **change), t_end=0.1)
