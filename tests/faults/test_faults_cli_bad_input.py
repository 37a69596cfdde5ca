"""Hostile input on the command-line tools, run as real processes (issue 21, items 3-4): the
red-team's model files on launch_rig and sysid, unusable bags on review, unusable files on
param load and calibrate. Each: exit 2, exactly one line on stderr, no traceback, nothing
started or written; ``--debug`` adds the traceback. (DESIGN.md "Command-line tools".)"""

from __future__ import annotations

import importlib.util
import subprocess
import uuid
from pathlib import Path

import pytest

from harness import ROOT, executable, pick_domain_id, ros_env
from heli_bringup.process_guard import processes_with_env

pytestmark = pytest.mark.node  # runs the CLIs as processes

_spec = importlib.util.spec_from_file_location("hostile_models", ROOT / "src" / "heli_model_sim" / "test" / "hostile_models.py")
hostile = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hostile)
CASES = hostile.CASES
TIMEOUT_S = 120.0  # a bad input is refused in ~1-2 s of interpreter start; generous for a loaded CI host


def _run(argv: list[str], mark: str = "", cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``argv`` as a process in a free domain; ``mark``: a value of HELI_CLI_TEST_MARK in its environment
    (every child inherits it)."""
    env = ros_env(pick_domain_id(), extra={"HELI_CLI_TEST_MARK": mark} if mark else None)
    return subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S, check=False)


def _one_line(r: subprocess.CompletedProcess, prog: str, expect: str) -> str:
    err = r.stderr.splitlines()
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert len(err) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert err[0].startswith(f"{prog}: error: ") and expect in err[0], err[0]
    return err[0]


@pytest.mark.parametrize("case", sorted(CASES))
def test_faults_cli_launch_rig_hostile_model_file_refused_before_any_node(tmp_path, case):
    write, expect = CASES[case]
    model = write(tmp_path)
    out = tmp_path / "run"
    mark = uuid.uuid4().hex
    r = _run([str(executable("heli_bringup", "launch_rig")), "--model-file", str(model), "--duration", "5", "--no-review",
              "--out", str(out), "--cpu-latency-us", "-1"], mark)
    line = _one_line(r, "launch_rig", expect)
    assert "--model-file" in line and str(model) in line
    # no graph: the launcher says "simulation run ..." before its first node, and starts nodes with logs in out/logs
    assert r.stdout == "" and not (out / "logs").exists() and not (out / "bag").exists()
    assert processes_with_env({"HELI_CLI_TEST_MARK": mark}) == []  # no child of it left either


@pytest.mark.parametrize("case", sorted(CASES))
def test_faults_cli_sysid_hostile_model_file_refused_before_any_fit(tmp_path, case):
    write, expect = CASES[case]
    model = write(tmp_path)
    out = tmp_path / "twin"
    r = _run([str(executable("heli_sysid", "sysid")), "--bag", str(tmp_path / "some_bag"), "--model-file", str(model),
              "--out", str(out), "--no-progress"])
    line = _one_line(r, "sysid", expect)
    assert "--model-file" in line and str(model) in line
    assert r.stdout == "" and not out.exists() and not any(p.name.startswith(".twin.") for p in tmp_path.iterdir())


def test_faults_cli_launch_rig_bad_set_file_and_usage_one_line(tmp_path):
    """A file given to a node through --set is read as the node will (before anything starts);
    a usage error is one line too."""
    zero = _run([str(executable("heli_bringup", "launch_rig")), "--set", "plant:sensor_file:=/dev/zero", "--out", str(tmp_path / "r")])
    _one_line(zero, "launch_rig", "--set plant:sensor_file: /dev/zero: more than the 1048576 bytes")
    _one_line(_run([str(executable("heli_bringup", "launch_rig")), "--set", "nonode:x:=1", "--out", str(tmp_path / "r")]),
              "launch_rig", "no node 'nonode'")
    _one_line(_run([str(executable("heli_bringup", "launch_rig")), "--duration", "soon"]), "launch_rig", "--duration")
    assert not (tmp_path / "r").exists()


def test_faults_cli_debug_adds_the_traceback(tmp_path):
    """--debug: the same last line, after the traceback."""
    model = CASES["alias_bomb"][0](tmp_path)
    for argv in ([str(executable("heli_bringup", "launch_rig")), "--model-file", str(model), "--out", str(tmp_path / "r")],
                 [str(executable("heli_sysid", "sysid")), "--bag", "b", "--model-file", str(model), "--out", str(tmp_path / "t")]):
        r = _run([*argv, "--debug"])
        assert r.returncode == 2 and "Traceback (most recent call last)" in r.stderr, r.stderr[-2000:]
        assert "alias *a0 not accepted" in r.stderr.splitlines()[-1]


def _bad_bags(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    empty = tmp_path / "empty_bag"
    empty.mkdir()
    zeros = tmp_path / "zeros_bag"
    zeros.mkdir()
    (zeros / "zeros_bag.mcap").write_bytes(b"\0" * 100)
    text = tmp_path / "notes.mcap"
    text.write_text("not a bag\n")
    return {"missing": (tmp_path / "no_bag", "no such bag folder or file"), "no_mcap": (empty, "no .mcap file"),
            "zeros": (zeros, "not an MCAP file"), "text": (text, "not an MCAP file"), "dev_zero": (Path("/dev/zero"), "not a bag folder")}


def test_faults_cli_review_unusable_bag_one_line_no_report(tmp_path):
    for name, (bag, expect) in _bad_bags(tmp_path).items():
        rep = tmp_path / f"rep_{name}"
        r = _run([str(executable("heli_bringup", "review")), str(bag), "--out", str(rep), "--no-progress"])
        _one_line(r, "review", expect)
        assert r.stdout == "" and not rep.exists(), name
    r = _run([str(executable("heli_bringup", "review")), str(tmp_path / "no_bag"), "--compare", "nolabel", "--out", str(tmp_path / "rep")])
    _one_line(r, "review", "expected LABEL=BAG")


@pytest.mark.parametrize("case", ["alias_bomb", "python_tag", "list_root", "empty", "binary", "dev_zero", "directory",
                                  "missing_path", "50_MB"])
def test_faults_cli_param_load_unusable_file_one_line_nothing_sent(tmp_path, case):
    """Checked before rclpy starts: no node runs in this domain, yet the answer is the file's."""
    f = CASES[case][0](tmp_path)
    r = _run([str(executable("heli_bringup", "param")), "load", "/heli/pid", str(f), "--timeout", "1"])
    _one_line(r, "param", str(f))
    assert r.stdout == ""


def test_faults_cli_param_set_unusable_value_one_line(tmp_path):
    for value, expect in (("[1, 2", "not valid YAML"), ("{a: 1}", "value '{a: 1}'")):
        r = _run([str(executable("heli_bringup", "param")), "set", "/heli/pid", "roll.p", value, "--timeout", "1"])
        _one_line(r, "param", expect)


@pytest.mark.parametrize("case", ["binary", "dev_zero", "directory", "missing_path", "list_root", "alias_bomb", "50_MB"])
def test_faults_cli_calibrate_unusable_input_one_line_nothing_written(tmp_path, case):
    """A hostile --csv, or a readable CSV with a hostile --base calibration file."""
    f = CASES[case][0](tmp_path)
    good = tmp_path / "counts.csv"
    good.write_text("ax,ay,az,gx,gy,gz,mx,my,mz\n" + "0,0,256,0,0,0,100,0,0\n" * 3)
    out = tmp_path / "cal.yaml"
    cal = str(executable("heli_interface", "calibrate"))
    for argv in ([cal, "--csv", str(f), "-o", str(out)], [cal, "--csv", str(good), "--base", str(f), "-o", str(out)]):
        if case == "list_root" and "--base" not in argv:
            continue  # a CSV of two lines is a CSV without the count columns: also refused, but not this file's case
        r = _run(argv)
        _one_line(r, "calibrate", str(f))
        assert not out.exists()


@pytest.mark.parametrize("exe", ["plant_node", "hil_node"])
@pytest.mark.parametrize("case", ["negative_ixx", "non_pd_inertia", "rotor_speed_1e308", "alias_bomb", "dev_zero"])
def test_faults_cli_model_node_refuses_hostile_model_file_at_start(tmp_path, exe, case):
    """plant_node / hil_node given the file directly (not through launch_rig): exit 2, one line, at start."""
    write, expect = CASES[case]
    model = write(tmp_path)
    r = _run([str(executable("heli_model_sim", exe)), "--ros-args", "-p", f"model_file:={model}"])
    assert r.returncode == 2 and "Traceback" not in r.stderr, (r.returncode, r.stderr[-2000:])
    lines = (r.stdout + r.stderr).splitlines()
    assert len(lines) == 1 and expect in lines[0] and str(model) in lines[0], lines
