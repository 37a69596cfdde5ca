"""launch_rig --params-file / --spec: where the file goes in pid_node's command line, and the
files refused before anything starts (one line, exit 2). No processes."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from heli_bringup import launcher, param_io, perf_spec
from heli_controller.node_params import param_specs
from heli_msgs_py.spec import defaults


def _gains(tmp_path, text: str, name: str = "gains.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _pid(argv, tmp_path):
    nodes, _ = launcher.graph(launcher.parse(["--out", str(tmp_path / "run"), *argv]), tmp_path / "bag")
    return next(n for n in nodes if n.name == "pid")


def test_params_files_go_after_the_gains_and_before_set(tmp_path):
    g1 = _gains(tmp_path, "/heli/pid:\n  ros__parameters:\n    pitch:\n      p: 33.0\n", "g1.yaml")
    g2 = _gains(tmp_path, "/**:\n  ros__parameters:\n    yaw.d: 12.0\n", "g2.yaml")
    pid = _pid(["--params-file", str(g1), "--params-file", str(g2), "--set", "pid:pitch.p:=34.0"], tmp_path)
    names = [f.name for f in pid.params_files]
    assert names[-2:] == ["g1.yaml", "g2.yaml"]
    assert names.index("pid_tuned.yaml") < names.index("g1.yaml") and names.index("sim_pid.yaml") < names.index("g1.yaml")
    argv = pid.argv()
    assert argv.index(str(g2.resolve())) < argv.index("pitch.p:=34.0")  # -p (--set) overrides every file


def test_a_full_dump_of_the_controller_passes_the_check(tmp_path):
    vals = {**defaults(param_specs()), "use_sim_time": True}
    p = _gains(tmp_path, param_io.dump("/heli/pid", vals))
    launcher.check_params_file(str(p))  # no exception: every name is the node's, every value its default


@pytest.mark.parametrize(("text", "words"), [
    ("/heli/pid:\n  ros__parameters:\n    pitch.pp: 1.0\n", "pitch.pp: no such parameter"),
    ("/heli/pid:\n  ros__parameters:\n    pitch.p: -5.0\n", "pitch.p: must be in"),
    ("/heli/pid:\n  ros__parameters:\n    controller.type: nope\n", "controller.type: must be one of"),
    ("/heli/cekf:\n  ros__parameters:\n    a: 1\n", "block '/heli/cekf' is not the controller's"),
    ("/heli/plant:\n  ros__parameters: {}\n/heli/pid:\n  ros__parameters:\n    pitch.p: 1.0\n", "block '/heli/plant'"),
    ("pitch.p: [\n", "not valid YAML"),
    ("/heli/pid:\n  other: 1\n", "no ros__parameters for /heli/pid"),
])
def test_bad_params_file_is_one_line_exit_2_before_anything_starts(tmp_path, capsys, text, words):
    p = _gains(tmp_path, text)
    out = tmp_path / "run"
    assert launcher.main(["--out", str(out), "--params-file", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--params-file {p}" in err[0] and words in err[0], err
    assert not out.exists()


def test_missing_params_file_and_bad_spec_exit_2(tmp_path, capsys):
    out = tmp_path / "run"
    assert launcher.main(["--out", str(out), "--params-file", str(tmp_path / "none.yaml")]) == 2
    assert "none.yaml: no such file" in capsys.readouterr().err
    bad = _gains(tmp_path, "roll: {overshoot_pct: 1}\n", "spec.yaml")
    assert launcher.main(["--out", str(out), "--spec", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--spec" in err[0] and "roll.settling_s: missing" in err[0]
    assert not out.exists()


def test_spec_is_loaded_for_the_review(tmp_path):
    a = launcher.parse(["--out", str(tmp_path / "run"), "--spec", str(perf_spec.default_spec_path())])
    launcher.check_inputs(a)
    assert a.spec_loaded == perf_spec.load_default_spec()


@pytest.mark.parametrize("name", ["3211", "multisine"])
def test_excitation_profile_reaches_the_node_as_a_string(tmp_path, name):
    """ROS reads a -p value as YAML: a bare 3211 would be an integer, which the controller refuses."""
    pid = _pid(["--excitation", name], tmp_path)
    assert yaml.safe_load(pid.params["excitation.profile"]) == name
