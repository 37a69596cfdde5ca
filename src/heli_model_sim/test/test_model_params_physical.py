"""Physical validation of model files (issue 21): hostile files give one ModelParamsError line,
every number has a bound written beside it, the shipped model passes."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from pathlib import Path

import pytest
import yaml

from heli_model_sim import model_params as mp
from heli_model_sim.model import HeliModel
from heli_model_sim.model_params import ModelParamsError, check_physical, default_model_file, load_model_params

# the hostile files' generator beside this file (tests/faults/test_faults_cli_bad_input.py loads it the same way)
_spec = importlib.util.spec_from_file_location("hostile_models", Path(__file__).with_name("hostile_models.py"))
_hostile = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_hostile)
CASES = _hostile.CASES
P = load_model_params()


@pytest.mark.parametrize("case", sorted(CASES))
def test_hostile_model_file_one_clear_error(tmp_path, monkeypatch, case):
    """Each hostile file: ModelParamsError, one line naming the file and what is wrong; files over
    1 MB (and /dev/zero) are refused before the YAML parser sees them."""
    write, expect = CASES[case]
    path = write(tmp_path)
    if case in ("50_MB", "dev_zero"):
        import heli_msgs_py.yaml_file as yf

        monkeypatch.setattr(yf, "parse", lambda *a: pytest.fail("parsed a file over the size limit"))
    with pytest.raises(ModelParamsError) as e:
        load_model_params(path)
    msg = str(e.value)
    assert "\n" not in msg and len(msg) < 400, msg
    assert expect in msg and str(path) in msg, msg


def test_every_number_has_a_bound_with_its_reason():
    """The one table: every ModelParams field has a YAML key with finite bounds and a unit/why."""
    keys = [k for sec in mp._LAYOUT.values() for k in sec.values()]
    assert {k.name for k in keys} == {f.name for f in dataclasses.fields(mp.ModelParams)}
    for k in keys:
        assert math.isfinite(k.lo) and math.isfinite(k.hi) and k.lo < k.hi and len(k.why) > 10, k


def test_shipped_model_is_inside_its_bounds_and_unchanged():
    check_physical(P)
    assert P.mass == 0.670 and P.rotor_speed == 230.0 and P.inertia_cg[:3] == (0.0030, 0.0085, 0.0075)


@pytest.mark.parametrize(("change", "expect"), [
    ({"rig_inertia": (-1e-4, 1.5e-4, 2.5e-4)}, "body.rig_inertia"),
    ({"inertia_cg": (0.003, 0.0085, 0.0075, 0.0, 0.006, 0.0)}, "not positive definite"),
    ({"rotor_speed": 1200.0}, "main_rotor.speed"),
    ({"rotor_radius": 0.9, "rotor_speed": 400.0}, "tip speed"),
    ({"blade_chord": 0.15, "rotor_radius": 0.1}, "less than the radius"),
    ({"blades": 2.5}, "whole number"),
    ({"hover_collective": 0.3}, "stall pitch"),
    ({"tau_f": 0.001}, "flapping.tau_f"),
    ({"a_c": 40.0}, "flapping.A_c"),
    ({"mass": 0.0}, "body.mass"),
    ({"hub_stiffness": 1e6}, "main_rotor.hub_stiffness"),
])
def test_unphysical_params_refused_by_every_model(change, expect):
    """HeliModel (plant_node, closed loops, sysid's truths) refuses what the file loader refuses."""
    bad = dataclasses.replace(P, **change)
    with pytest.raises(ModelParamsError, match=expect):
        check_physical(bad)
    with pytest.raises(ModelParamsError, match=expect):
        HeliModel(bad)


def test_bounds_given_in_file_units(tmp_path):
    """Degrees in the file are checked in degrees: stall 31 deg is out, 29 deg in."""
    d = yaml.safe_load(default_model_file().read_text())
    for deg, ok in ((29.0, True), (31.0, False)):
        d["main_rotor"]["stall_pitch_deg"] = deg
        f = tmp_path / f"stall{deg:g}.yaml"
        f.write_text(yaml.safe_dump(d))
        if ok:
            assert load_model_params(f).stall_pitch == pytest.approx(math.radians(deg))
        else:
            with pytest.raises(ModelParamsError, match=r"stall_pitch_deg: 31 outside \(0, 30\]"):
                load_model_params(f)
