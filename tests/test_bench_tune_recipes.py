"""bench/bench_tune.py's default tune options (its PID and LQR recipes) are options `tune` takes: they parse and read
their inputs (no tune runs), and the LQR's sets what the recipe names (issue 24)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import bench_tune  # noqa: E402

from heli_bringup import tune  # noqa: E402
from heli_bringup import tuning as T  # noqa: E402


@pytest.mark.parametrize(("ctype", "recipe"), [("pid", bench_tune.pid_recipe), ("lqr", bench_tune.lqr_recipe)])
def test_recipes_are_tune_options(tmp_path, ctype, recipe):
    a = tune.parse(["--controller", ctype, "--out", str(tmp_path / "o"), "--no-progress", *recipe()])
    values, ks = tune.read_inputs(a)[3:5]
    assert ks and values["controller.type"] == ctype and not (tmp_path / "o").exists()
    if ctype == "lqr":
        assert values[T.LQR_DESIGN_DELAY] == 1 and values[T.LQR_RATE_FEEDFORWARD] is True
        assert values[T.LQR_PREFILTER] == T.RATE_FEEDFORWARD_PREFILTER_S and a.margin_weight == 20.0
        assert T.LQR_RATE_FILTER in [k.name for k in ks] and T.LQR_PREFILTER not in [k.name for k in ks]
