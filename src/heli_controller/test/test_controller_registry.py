"""The controller role (heli_controller.controller): registry by controller.type, the PID as one
implementation giving exactly control_step's output, bad types rejected with a reason."""

from __future__ import annotations

import numpy as np
import pytest

from heli_controller import controller as ctl
from heli_controller.config import driver_of, gains_of, tuned_params
from heli_controller.control import control_step
from heli_controller.pid import Pid
from heli_msgs_py.channels import AXES, pid_state_names


def test_registry_names_and_unknown_type_rejected():
    assert "pid" in ctl.CONTROLLER_TYPES
    v = tuned_params()
    v["controller.type"] = "mpc"
    with pytest.raises(ValueError, match=r"controller.type must be one of .*'pid'.*got 'mpc'"):
        ctl.make_controller(v)
    assert "controller.type must be one of" in ctl.check(v)


def test_every_controller_satisfies_the_protocol_and_has_a_config_block():
    v = tuned_params()
    names = [s.name for s in ctl.all_specs()]
    assert len(names) == len(set(names))  # no two config blocks declare one name
    for name in ctl.CONTROLLER_TYPES:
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
