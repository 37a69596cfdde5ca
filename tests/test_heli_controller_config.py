"""config/pid.yaml is in params-file form, holds table 4.6 and matches the node's declared defaults."""

from __future__ import annotations

import math

from heli_controller.config import TABLE_4_6, cross_check, driver_of, gains_of, load_params
from heli_controller.pid_node import param_specs
from heli_model_sim.model_params import load_model_params
from heli_msgs_py.channels import AXES


def test_yaml_matches_declared_defaults_and_table_4_6():
    values = load_params()  # installed share/heli_controller/config/pid.yaml
    specs = {p.name: p for p in param_specs()}
    assert set(values) == set(specs)
    for name, v in values.items():
        d = specs[name].default
        assert type(v) is type(d), f"{name}: YAML {v!r} has not the declared type of {d!r} (write 30.0, not 30)"
        assert v == d or (isinstance(v, float) and math.isinf(v) and v == d), name
        r = specs[name].check(v) if specs[name].check else None
        assert r is None, (name, r)
    for a in AXES:
        assert (values[f"{a}.p"], values[f"{a}.i"], values[f"{a}.d"]) == TABLE_4_6[a]
    # U_col held: the plant model's hover collective by default (launch_rig and closed_loop set the --model-file's)
    assert values["driver.collective"] == load_model_params().hover_collective > 0.0
    assert cross_check(values) is None
    drv = driver_of(values)
    g = gains_of(values, "yaw", drv)
    assert g.wrap and not gains_of(values, "roll", drv).wrap
    assert g.u_clamp_min == -g.u_clamp_max  # symmetric driver limits -> symmetric PID range


def test_every_numeric_parameter_has_a_finite_range():
    from heli_msgs_py.params import missing_ranges, range_of

    specs = param_specs()
    assert missing_ranges(specs) == []
    for p in specs:
        r = range_of(p)
        if r is not None:
            vals = p.default if isinstance(p.default, list) else [p.default]  # (lists: every element, e.g. lqr.q_rates)
            assert math.isfinite(r.lo) and math.isfinite(r.hi) and all(r.lo <= v <= r.hi for v in vals), p.name
