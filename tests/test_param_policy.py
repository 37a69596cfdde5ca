"""The run-time parameter policy (docs/INTERFACES.md "Run-time parameter policy"): the start-up
set of every node, as the code declares it, is the one the document lists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from heli_msgs_py import params as P

DOC = Path(__file__).resolve().parents[1] / "docs" / "INTERFACES.md"


def _specs() -> dict[str, list[P.Param]]:
    from heli_bringup.live_view_node import SPECS as live_view
    from heli_bringup.recorder_node import SPECS as recorder
    from heli_controller.controller_node import param_specs
    from heli_estimator.cekf_node import _specs as cekf
    from heli_interface.interface_node import _specs as interface
    from heli_model_sim.hil_node import SPECS as hil
    from heli_model_sim.plant_node import SPECS as plant

    return {"plant_node": plant, "estimator_node": cekf(), "controller_node": param_specs(), "interface_node": interface(),
            "recorder": recorder, "live_view": live_view, "hil_node": hil}


def _documented() -> dict[str, list[str]]:
    text = DOC.read_text().split("## Run-time parameter policy", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| (\w+) \| (`.*`) \|$", text, re.M)
    return {node: re.findall(r"`([^`]+)`", names) for node, names in rows}


@pytest.mark.parametrize("node", ["plant_node", "estimator_node", "controller_node", "interface_node", "recorder", "live_view", "hil_node"])
def test_start_up_set_in_interfaces_md_is_the_codes(node: str) -> None:
    specs = _specs()[node]
    assert _documented().get(node) == P.startup_names(specs)
    # the role types are in it (DESIGN.md), and use_sim_time everywhere
    assert "use_sim_time" in P.startup_names(specs)
    assert all(p.read_only for p in specs if p.name.endswith(".type"))


def test_realtime_catch_up_stays_inside_the_controllers_stale_window() -> None:
    """plant_node's realtime_max_catch_up (samples of sim time a late tick publishes at once: /clock that far ahead of
    the estimator's answers) is below the controller's stale_samples (its stale window in samples of sim time), with a
    sample left for the answer's hop: a catch-up never reads as a stale attitude (heli_model_sim README, Realtime)."""
    from heli_controller.controller_node import param_specs
    from heli_model_sim.plant_node import SPECS as plant

    catch_up = next(p.default for p in plant if p.name == "realtime_max_catch_up")
    stale = next(p.default for p in param_specs() if p.name == "stale_samples")
    assert catch_up < stale, (catch_up, stale)
