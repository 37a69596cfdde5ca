"""bench/bench_tune.py's default tune options (its PID and LQR recipes) are options `tune` takes: they parse and read
their inputs (no tune runs), and the LQR's sets what the recipe names (issue 24)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from heli_bringup import tune
from heli_bringup import tuning as T

# bench/ scripts are not a package (run by hand, not installed): load the file itself, as test_manifests expects
_spec = importlib.util.spec_from_file_location("bench_tune", Path(__file__).resolve().parents[1] / "bench" / "bench_tune.py")
bench_tune = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_tune)


@pytest.mark.parametrize(("ctype", "recipe"), [("pid", bench_tune.pid_recipe), ("lqr", bench_tune.lqr_recipe)])
def test_recipes_are_tune_options(tmp_path, ctype, recipe):
    a = tune.parse(["--controller", ctype, "--out", str(tmp_path / "o"), "--no-progress", *recipe()])
    values, ks = tune.read_inputs(a)[3:5]
    assert ks and values["controller.type"] == ctype and not (tmp_path / "o").exists()
    if ctype == "lqr":
        assert values[T.LQR_DESIGN_DELAY] == 1 and values[T.LQR_RATE_FEEDFORWARD] is True
        assert values[T.LQR_PREFILTER] == T.RATE_FEEDFORWARD_PREFILTER_S and a.margin_weight == 20.0
        assert T.LQR_RATE_FILTER in [k.name for k in ks] and T.LQR_PREFILTER not in [k.name for k in ks]
