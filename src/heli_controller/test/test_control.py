"""control_step: the node's per-sample computation; a non-finite result is never returned."""

from __future__ import annotations

import math

import pytest

from heli_controller.config import driver_of, gains_of, load_params
from heli_controller.control import NonFiniteOutput, control_step
from heli_controller.pid import Pid, PidGains
from heli_msgs_py.channels import AXES, pid_state_names


def _pids(values):
    drv = driver_of(values)
    return {a: Pid(gains_of(values, a, drv)) for a in AXES}, drv


def test_step_matches_the_pids_and_the_driver():
    values = load_params()
    pids, drv = _pids(values)
    u, vals = control_step(pids, drv, [0.0, 0.0, 0.0], [0.01, 0.0, 0.0], 0.02)
    assert len(u) == 4 and len(vals) == len(pid_state_names())
    assert u[0] == values["driver.collective"]
    assert u[1] == pytest.approx(values["driver.lateral.gain"] * values["roll.p"] * -0.01)
    assert all(math.isfinite(x) for x in u + vals)


def test_non_finite_output_raises_instead_of_returning():
    values = load_params()
    pids, drv = _pids(values)
    # gains beyond anything the node's parameter ranges accept (the core alone allows them)
    pids["roll"] = Pid(PidGains(p=1e308, u_clamp_min=-math.inf, u_clamp_max=math.inf))
    with pytest.raises(NonFiniteOutput, match="non-finite"):
        control_step(pids, drv, [0.0, 0.0, 0.0], [-10.0, 0.0, 0.0], 0.02)
