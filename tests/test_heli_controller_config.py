"""The controller's params files hold only what differs from the declared defaults (table 4.6 is the
code's), in params-file form, typed and in range; load_params starts from those defaults."""

from __future__ import annotations

import math

from heli_controller.config import TABLE_4_6, cross_check, default_params_file, driver_of, gains_of, load_params
from heli_controller.node_params import param_specs
from heli_model_sim.model_params import load_model_params
from heli_msgs_py.channels import AXES
from heli_msgs_py.param_tree import flatten
from heli_msgs_py.spec import differing


def test_params_files_hold_only_what_differs_from_the_declared_defaults():
    import yaml

    specs = param_specs()
    by_name = {p.name: p for p in specs}
    for name in ("pid.yaml", "pid_tuned.yaml"):
        (section,) = yaml.safe_load(default_params_file(name).read_text()).values()
        values = flatten(section["ros__parameters"] or {})
        assert set(values) <= set(by_name), (name, set(values) - set(by_name))
        assert differing(specs, values) == values, (name, "repeats a code default")
        for k, v in values.items():
            assert type(v) is type(by_name[k].default) and by_name[k].validate(v) is None, (name, k, v)
    assert flatten(yaml.safe_load(default_params_file("pid_tuned.yaml").read_text())["/**"]["ros__parameters"])


def test_loaded_values_are_the_declared_defaults_and_table_4_6():
    values = load_params()  # the declared defaults + installed share/heli_controller/config/pid.yaml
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
