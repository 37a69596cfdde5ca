"""The controller role (heli_controller.controller): registry by controller.type, the PID as one
implementation giving exactly control_step's output, bad types rejected with a reason."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest

from heli_controller import controller as ctl
from heli_controller.config import driver_of, gains_of, tuned_params
from heli_controller.control import control_step
from heli_controller.pid import Pid
from heli_msgs_py import plugins
from heli_msgs_py.channels import AXES, pid_state_names


def test_registry_names_and_unknown_type_rejected():
    assert {"pid", "lqr"} <= set(ctl.types()) and ctl.types()[0] == "pid"
    v = tuned_params()
    v["controller.type"] = "mpc"
    with pytest.raises(ValueError, match=r"controller.type must be one of .*'pid'.*got 'mpc'"):
        ctl.make_controller(v)
    assert "controller.type must be one of" in ctl.check(v)


def test_every_controller_satisfies_the_protocol_and_has_a_config_block():
    v = tuned_params()
    names = [s.name for s in ctl.all_specs()]
    assert len(names) == len(set(names))  # no two config blocks declare one name
    for name in ctl.types():
        v["controller.type"] = name
        c = ctl.make_controller(v)
        assert isinstance(c, ctl.Controller)
        u = c.update([0.1, -0.05, 0.2], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.02)
        assert len(u) == 4 and np.all(np.isfinite(u))
        assert len(c.state_values()) == len(pid_state_names())
        c.reset()


def test_pid_implementation_is_control_step():
    v = tuned_params()
    c = ctl.make_controller(v)
    drv = driver_of(v)
    pids = {a: Pid(gains_of(v, a, drv)) for a in AXES}
    rng = np.random.default_rng(1)
    for _ in range(50):
        ref, y = rng.normal(0, 0.2, 3), rng.normal(0, 0.2, 3)
        u_ref, vals = control_step(pids, drv, ref, y, 0.02)
        assert list(c.update(ref, y, rng.normal(0, 1, 3), 0.02)) == u_ref  # the rates do not enter the PID
        assert c.state_values() == vals
    assert not c.uses_rates


def test_a_controller_of_another_distribution_is_found_by_its_entry_point(tmp_path, monkeypatch):
    """A distribution outside this repository (here: a dist-info on sys.path) declaring one line in
    heli_rig.controllers is a controller.type, its specs() in all_specs(), with no edit here."""
    (tmp_path / "hold_ctl.py").write_text(textwrap.dedent("""
        from heli_msgs_py.spec import Spec, in_range

        class Hold:
            uses_rates = False

            def __init__(self, values):
                self.u = values.get("hold.u_lat", 0.0)

            @staticmethod
            def specs():
                return [Spec("hold.u_lat", 0.25, "constant U_lat", in_range(-1.0, 1.0))]

            @staticmethod
            def check(values):
                return None

            def reset(self):
                pass

            def update(self, ref_rpy, rpy, rates, dt):
                return (0.0, self.u, 0.0, 0.0)

            def state_values(self):
                return [0.0] * 24

            def configure(self, values):
                self.u = values["hold.u_lat"]
    """))
    info = tmp_path / "hold_ctl-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: hold-ctl\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[heli_rig.controllers]\nhold = hold_ctl:Hold\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    plugins.refresh()
    try:
        assert "hold" in ctl.types() and ctl.types()[0] == "pid"
        assert "hold.u_lat" in [s.name for s in ctl.all_specs()]
        c = ctl.make_controller({"controller.type": "hold", "hold.u_lat": -0.5})
        assert isinstance(c, ctl.Controller) and c.update([0, 0, 0], [0, 0, 0], [0, 0, 0], 0.02) == (0.0, -0.5, 0.0, 0.0)
    finally:
        monkeypatch.undo()
        sys.modules.pop("hold_ctl", None)
        plugins.refresh()
    assert "hold" not in ctl.types()


def test_two_distributions_claiming_one_type_are_refused(tmp_path, monkeypatch):
    for d, target in (("a_ctl-0.1.dist-info", "a_mod:A"), ("b_ctl-0.1.dist-info", "b_mod:B")):
        (tmp_path / d).mkdir()
        (tmp_path / d / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {d.split('-')[0]}\nVersion: 0.1\n")
        (tmp_path / d / "entry_points.txt").write_text(f"[heli_rig.controllers]\ntwin = {target}\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    plugins.refresh()
    try:
        with pytest.raises(ValueError, match=r"controller.type 'twin' is registered twice .*a_mod:A \| b_mod:B"):
            ctl.controller_class("twin")
    finally:
        monkeypatch.undo()
        plugins.refresh()


def test_pid_rate_mode_takes_the_body_rates_per_axis():
    """derivative_on 'rate' on every axis: the controller uses the rates (the node then waits for them), and each
    axis' D term is -Kd times its own body rate (p roll, q pitch, r yaw); a bad mode is refused by check()."""
    v = {**tuned_params(), **{f"{a}.derivative_on": "rate" for a in AXES}}
    c = ctl.make_controller(v)
    assert c.uses_rates and type(c).uses_rates_of(v) and not type(c).uses_rates_of(tuned_params())
    w = [0.3, -0.2, 0.1]
    c.update([0.0] * 3, [0.0] * 3, w, 0.02)
    d = np.asarray(c.state_values()).reshape(len(AXES), -1)[:, 5]  # PID_STATE_FIELDS 'd'
    assert d == pytest.approx([-v[f"{a}.d"] * w[i] for i, a in enumerate(AXES)], abs=1e-12)
    assert "derivative_on must be one of" in ctl.check({**v, "pitch.derivative_on": "gyro"})


def test_pid_rate_params_file_sets_only_the_rate_mode():
    """config/pid_rate.yaml (loaded after pid.yaml + pid_tuned.yaml): derivative_on 'rate' on every axis, nothing else."""
    from heli_controller.config import default_params_file, load_params

    base = tuned_params()
    v = load_params(default_params_file(), default_params_file("pid_tuned.yaml"), default_params_file("pid_rate.yaml"))
    assert {k for k in v if v[k] != base[k]} == {f"{a}.derivative_on" for a in AXES}
    assert all(v[f"{a}.derivative_on"] == "rate" for a in AXES) and ctl.make_controller(v).uses_rates
