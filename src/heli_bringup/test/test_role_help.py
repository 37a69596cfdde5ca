"""Help texts come from the registries: every registered controller / estimator / backend type
(entry-point groups heli_rig.*) is named where a user picks one. No processes."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from heli_bringup import closed_loop, launcher
from heli_controller import controller as ctl
from heli_estimator import registry
from heli_interface import backend

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "rig.launch.py"


def _help(main, capsys) -> str:
    with pytest.raises(SystemExit):
        main(["--help"])
    return " ".join(capsys.readouterr().out.split())  # argparse wraps lines


def test_controller_help_names_every_registered_controller(capsys) -> None:
    spec = importlib.util.spec_from_file_location("rig_launch", LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    texts = {"launch_rig --help": _help(launcher.parse, capsys), "closed_loop --help": _help(closed_loop.main, capsys),
             "rig.launch.py controller:=": mod.ARGUMENTS["controller"][2]}
    assert len(ctl.types()) >= 2
    for where, text in texts.items():
        for name in ctl.types():
            assert name in text, (where, name)


def test_node_parameter_descriptions_name_every_registered_type() -> None:
    from heli_controller.controller_node import param_specs
    from heli_estimator.cekf_node import _specs as estimator_specs
    from heli_interface.interface_node import _specs as interface_specs

    for specs, param, names in ((param_specs(), ctl.TYPE_PARAM, ctl.types()), (estimator_specs(), registry.TYPE_PARAM, registry.types()),
                                (interface_specs(), "backend.type", backend.types())):
        (sp,) = [s for s in specs if s.name == param]
        assert sp.choices == names, param
        for n in names:
            assert n in sp.description, (param, n)
