"""heli_controller's config/lqr_plant.yaml is the hover linear model of the plant core as
`python -m heli_model_sim.linearize` computes it now (heli_controller may not import the
plant, so the model reaches it as this file; this test keeps the one fact in one place)."""

from __future__ import annotations

import numpy as np

from heli_controller.lqr import load_plant
from heli_model_sim.linearize import hover_model


def test_plant_file_is_the_current_hover_linearisation():
    lm = hover_model()
    f = load_plant()
    assert f.states == lm.states
    assert f.collective == lm.collective
    fix = "re-run: python -m heli_model_sim.linearize --out src/heli_controller/config/lqr_plant.yaml"
    assert np.allclose(f.a, lm.a, rtol=1e-9, atol=1e-9), fix
    assert np.allclose(f.b, lm.b, rtol=1e-9, atol=1e-9), fix
