"""Every node params file in src/*/config holds only what differs from the code (issue 26): no
name the node does not declare, no value equal to what the node would have without the file (the
declared default, or for a scenario overlay the value of the files loaded before it), each value
typed and in range as its Spec says. No processes."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from heli_bringup import live_view_node, recorder_node
from heli_bringup.launcher import is_params_file
from heli_controller.node_params import param_specs as controller_specs
from heli_estimator.cekf_node import _specs as estimator_specs
from heli_interface.interface_node import _specs as interface_specs
from heli_model_sim import hil_node, plant_node
from heli_msgs_py import topics as T
from heli_msgs_py.param_tree import flatten
from heli_msgs_py.spec import Spec, defaults, differing

SRC = Path(__file__).resolve().parents[1] / "src"

# params file -> (the node it is for, its specs, the files loaded before it in launch_rig's order)
FILES = {
    "heli_model_sim/config/plant.yaml": (T.PLANT_NODE, lambda: plant_node.SPECS, []),
    "heli_model_sim/config/hil.yaml": (T.HIL_NODE, lambda: hil_node.SPECS, []),
    "heli_interface/config/interface.yaml": (T.INTERFACE_NODE, interface_specs, []),
    "heli_estimator/config/cekf.yaml": (T.ESTIMATOR_NODE, estimator_specs, []),
    "heli_estimator/config/thesis.yaml": (T.ESTIMATOR_NODE, estimator_specs, []),
    "heli_controller/config/pid.yaml": (T.CONTROLLER_NODE, controller_specs, []),
    "heli_controller/config/pid_tuned.yaml": (T.CONTROLLER_NODE, controller_specs, ["heli_controller/config/pid.yaml"]),
    "heli_controller/config/pid_rate.yaml": (T.CONTROLLER_NODE, controller_specs,
                                             ["heli_controller/config/pid.yaml", "heli_controller/config/pid_tuned.yaml"]),
    "heli_controller/config/pid_lead.yaml": (T.CONTROLLER_NODE, controller_specs, ["heli_controller/config/pid.yaml"]),
    "heli_bringup/config/recorder.yaml": (T.RECORDER_NODE, lambda: recorder_node.SPECS, []),
    "heli_bringup/config/live_view.yaml": (T.LIVE_VIEW_NODE, lambda: live_view_node.SPECS, []),
    "heli_bringup/config/sim_plant.yaml": (T.PLANT_NODE, lambda: plant_node.SPECS, ["heli_model_sim/config/plant.yaml"]),
    "heli_bringup/config/sim_cekf.yaml": (T.ESTIMATOR_NODE, estimator_specs, ["heli_estimator/config/cekf.yaml"]),
    "heli_bringup/config/sim_pid.yaml": (T.CONTROLLER_NODE, controller_specs, ["heli_controller/config/pid.yaml"]),
}


def _values(rel: str) -> dict:
    (section,) = yaml.safe_load((SRC / rel).read_text()).values()
    return flatten(section["ros__parameters"] or {})


def problems(values: dict, specs: list[Spec], before: dict | None = None) -> list[str]:
    """What is wrong with a params file's ``values`` for a node with ``specs`` (``before``: the
    values the files loaded before it set): unknown names, repeats, bad types or ranges."""
    by_name = {s.name: s for s in specs}
    base = {**defaults(specs), **(before or {})}
    out = [f"{k}: not a parameter of the node" for k in values if k not in by_name]
    kept = differing([Spec(k, v, "") for k, v in base.items() if k in values], values)
    out += [f"{k}: {values[k]!r} repeats the value it has without this file" for k in values if k in by_name and k not in kept]
    for k, v in values.items():
        if k in by_name:
            d = by_name[k].default
            if type(v) is not type(d):
                out.append(f"{k}: {v!r} is not of the declared type of {d!r}")
            elif (why := by_name[k].validate(v)) is not None:
                out.append(f"{k}: {why}")
    return out


def test_every_node_params_file_is_checked_here():
    found = {str(p.relative_to(SRC)) for p in SRC.glob("*/config/*.yaml")
             if is_params_file(p, tuple(n for n, _, _ in FILES.values()))}
    assert found == set(FILES), (found - set(FILES), set(FILES) - found)


@pytest.mark.parametrize("rel", sorted(FILES))
def test_params_file_holds_only_what_differs_from_the_code(rel):
    _node, specs, before = FILES[rel]
    prior: dict = {}
    for b in before:
        prior.update(_values(b))
    assert problems(_values(rel), specs(), prior) == []


def test_the_check_finds_a_repeat_an_unknown_name_and_a_bad_value():
    specs = plant_node.SPECS
    assert problems({"hold_s": 0.0}, specs) == ["hold_s: 0.0 repeats the value it has without this file"]
    assert problems({"hold_s": 2.0}, specs, {"hold_s": 2.0}) == ["hold_s: 2.0 repeats the value it has without this file"]
    assert problems({"hold_s": 0.0}, specs, {"hold_s": 2.0}) == []  # an overlay may restore the default
    assert problems({"no_such": 1}, specs) == ["no_such: not a parameter of the node"]
    assert problems({"seed": 1.0}, specs) == ["seed: 1.0 is not of the declared type of 0"]
    assert problems({"lockstep_clock_every": 500}, specs)[0].startswith("lockstep_clock_every: ")
