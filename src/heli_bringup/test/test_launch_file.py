"""rig.launch.py describes launch_rig's graph (launch itself is not installable here, so the
launch file's plain-data part is compared with the launcher's graph and its launch part is read
as source)."""

from __future__ import annotations

import ast
import importlib.util
import inspect
from pathlib import Path

import pytest
import yaml

from heli_bringup import launcher
from heli_model_sim.model_params import default_model_file, load_model_params
from heli_msgs_py import topics as T

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "rig.launch.py"

# keyword arguments of launch_ros.actions.Node (Jazzy) and of the ExecuteProcess it extends
NODE_KWARGS = {"executable", "package", "name", "namespace", "exec_name", "parameters", "remappings", "ros_arguments",
               "arguments", "additional_env", "output", "respawn", "respawn_delay", "cwd", "env", "sigterm_timeout",
               "sigkill_timeout", "emulate_tty", "prefix", "shell", "log_cmd", "on_exit"}


def _load():
    spec = importlib.util.spec_from_file_location("heli_bringup_rig_launch", LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


rig = _load()
MODEL = str(default_model_file())  # a model file that exists (launch_rig reads its hover_collective)

# (launch arguments, the launch_rig command line a user types for the same run)
CASES = [
    ({"out": "/tmp/heli-run-a"}, ["--out", "/tmp/heli-run-a"]),
    ({"out": "/tmp/heli-run-b", "realtime": "true", "rtf": "2.5", "gains": "thesis", "profile": "step_roll", "duration": "12"},
     ["--out", "/tmp/heli-run-b", "--realtime", "--rtf", "2.5", "--gains", "thesis", "--profile", "step_roll", "--duration", "12"]),
    ({"out": "/tmp/heli-run-c", "hardware": "true", "link": "/dev/ttyUSB0", "live": "true"},
     ["--out", "/tmp/heli-run-c", "--hardware", "--link", "/dev/ttyUSB0", "--live"]),
    ({"out": "/tmp/heli-run-d", "set": "pid:roll.p:=30 plant:real_time_factor:=0.5"},
     ["--out", "/tmp/heli-run-d", "--set", "pid:roll.p:=30", "--set", "plant:real_time_factor:=0.5"]),
    ({"out": "/tmp/heli-run-h", "excitation": "3211", "model_file": MODEL},
     ["--out", "/tmp/heli-run-h", "--excitation", "3211", "--model-file", MODEL]),
]


@pytest.mark.parametrize(("values", "argv"), CASES, ids=["sim", "sim-realtime-thesis", "hardware-live", "set", "sysid"])
def test_launch_file_starts_launch_rigs_graph(values, argv):
    a = launcher.parse(argv)
    nodes, src = launcher.graph(a, launcher.run_dir(a.out) / "bag")
    specs = [*nodes, src]
    described = rig.node_descriptions(values)
    assert [d["name"] for d in described] == [s.name for s in specs]  # same nodes, same start order
    for d, s in zip(described, specs, strict=True):
        assert (d["package"], d["executable"], d["namespace"], d["arguments"]) == (s.pkg, s.exe, T.NAMESPACE, s.args)
        files = [p for p in d["parameters"] if isinstance(p, str)]
        assert files == [str(f) for f in s.params_files] and all(Path(f).is_file() for f in files)
        overrides = [p for p in d["parameters"] if isinstance(p, dict)]
        assert d["parameters"][: len(files)] == files  # overrides after the files, as -p after --params-file
        assert overrides == ([{k: rig.parameter_value(v) for k, v in s.params.items()}] if s.params else [])
        assert set(d) <= NODE_KWARGS
    # the contract's node names; sim or hardware source
    source = T.INTERFACE_NODE if "--hardware" in argv else T.PLANT_NODE
    expected = [T.RECORDER_NODE, T.ESTIMATOR_NODE, T.CONTROLLER_NODE, *([T.LIVE_VIEW_NODE] if "--live" in argv else []), source]
    assert [d["name"] for d in described] == expected


def test_parameter_values_are_typed_as_on_the_command_line():
    texts = ("2", "60.0", "true", "lockstep", "/tmp/x/bag", "")
    assert [rig.parameter_value(v) for v in texts] == [2, 60.0, True, "lockstep", "/tmp/x/bag", ""]
    d = {n["name"]: n for n in rig.node_descriptions({"out": "/tmp/heli-run-e", "duration": "7"})}
    over = d[T.PLANT_NODE]["parameters"][-1]
    assert over["end_time"] == 7.0 and over["pacing"] == "lockstep" and over["start_subscribers"] == 2
    assert d[T.ESTIMATOR_NODE]["parameters"][-1] == {"use_sim_time": True}
    assert d[T.RECORDER_NODE]["parameters"][-1] == {"output": "/tmp/heli-run-e/bag", "planned_duration": 7.0}


def test_every_node_gets_the_dds_rules(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    for d in rig.node_descriptions({"out": "/tmp/heli-run-f"}):
        env = d["additional_env"]
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["ROS_DOMAIN_ID"] == "42"
        assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
        assert {k: v for k, v in launcher.ros_env(42).items() if k in env} == env  # what launch_rig gives its children
    monkeypatch.delenv("ROS_DOMAIN_ID")
    ids = {int(d["additional_env"]["ROS_DOMAIN_ID"]) for d in rig.node_descriptions({"out": "/tmp/heli-run-g"})}
    assert len(ids) == 1 and 1 <= ids.pop() <= 100  # a free one, the same for every node


def test_every_launch_rig_option_is_a_launch_argument():
    tree = ast.parse(inspect.getsource(launcher.parser))
    options = {c.args[0].value for c in ast.walk(tree)
               if isinstance(c, ast.Call) and isinstance(c.func, ast.Attribute) and c.func.attr == "add_argument"}
    assert "--hardware" in options and "--cpu-latency-us" in options
    mirrored = {option for _default, option, _help in rig.ARGUMENTS.values()}
    assert options - rig.SUPERVISOR_ONLY == mirrored
    assert rig.SUPERVISOR_ONLY - {"--help", "--debug"} <= options, "SUPERVISOR_ONLY names an option launch_rig no longer has"
    # each argument says what its option says: flags take true/false, repeatable ones space separated items
    assert rig.ARGUMENTS["hardware"] == ("false", "--hardware", "true: interface_node (real rig / emulator) instead of plant_node")
    assert rig.ARGUMENTS["duration"][:2] == ("60.0", "--duration") and rig.ARGUMENTS["model_file"][1] == "--model-file"
    assert {"set", "params_file"} == rig.REPEATABLE and {"hardware", "hil", "live", "joints", "joint_aiding"} <= rig.FLAGS


def test_flag_arguments_are_checked():
    assert rig.launcher_argv({"hardware": "True", "live": "0"})[:1] == ["--hardware"]
    with pytest.raises(ValueError, match="hardware"):
        rig.launcher_argv({"hardware": "yes please"})


def test_launch_part_hands_every_description_to_node():
    """generate_launch_description (not run here) declares every argument and passes each node
    description whole to launch_ros Node."""
    tree = ast.parse(LAUNCH_FILE.read_text())
    gen = next(f for f in tree.body if isinstance(f, ast.FunctionDef) and f.name == "generate_launch_description")
    calls = [c for c in ast.walk(gen) if isinstance(c, ast.Call) and isinstance(c.func, ast.Name)]
    node_calls = [c for c in calls if c.func.id == "Node"]
    assert len(node_calls) == 1
    (call,) = node_calls
    assert not call.args and [k.arg for k in call.keywords] == [None, "output"]  # Node(**description, output=...)
    declare = [c for c in calls if c.func.id == "DeclareLaunchArgument"]
    assert declare and "ARGUMENTS" in ast.unparse(gen)
    assert any(isinstance(c.func, ast.Name) and c.func.id == "node_descriptions" for c in calls)
    imported = {a.name for n in ast.walk(gen) if isinstance(n, ast.ImportFrom) for a in n.names}
    assert {"LaunchDescription", "DeclareLaunchArgument", "OpaqueFunction", "Node", "LaunchConfiguration"} <= imported


def test_launch_file_is_installed():
    share = launcher.share_dir("heli_bringup")
    assert share is not None and (share / "launch" / "rig.launch.py").is_file()


@pytest.mark.parametrize("argv", [["--out", "/tmp/heli-run-i"], ["--out", "/tmp/heli-run-j", "--hardware"]])
def test_controller_holds_the_model_hover_collective(argv):
    """U_col of the controller comes from the plant model (belt_cpx.yaml), the one source."""
    nodes, _ = launcher.graph(launcher.parse(argv), Path("/tmp/heli-run-i/bag"))
    pid = next(n for n in nodes if n.name == T.CONTROLLER_NODE)
    assert float(pid.params["driver.collective"]) == load_model_params().hover_collective > 0.0


def test_model_file_sets_controller_and_plant_hover_collective(tmp_path):
    """--model-file: the controller holds that model's hover collective and the plant starts at it."""
    doc = yaml.safe_load(Path(MODEL).read_text())
    (block,) = [b for b in doc.values() if isinstance(b, dict) and "hover_collective" in b]
    block["hover_collective"] = 0.0251
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump(doc))
    nodes, src = launcher.graph(launcher.parse(["--out", str(tmp_path / "run"), "--model-file", str(other)]), tmp_path / "bag")
    pid = next(n for n in nodes if n.name == T.CONTROLLER_NODE)
    assert float(pid.params["driver.collective"]) == 0.0251
    assert yaml.safe_load(src.params["initial_command"]) == [0.0251, 0.0, 0.0, 0.0]
    hil_args = launcher.parse(["--out", str(tmp_path / "hil"), "--hil", "--model-file", str(other)])
    nodes, _ = launcher.graph(hil_args, tmp_path / "hil" / "bag")
    hil = next(n for n in nodes if n.name == T.HIL_NODE)  # the firmware in the loop runs that model too
    assert hil.params["model_file"] == str(other.resolve())
    assert float(next(n for n in nodes if n.name == T.CONTROLLER_NODE).params["driver.collective"]) == 0.0251


@pytest.mark.parametrize("node", [T.PLANT_NODE, T.HIL_NODE])
def test_set_model_file_checked_like_model_file(tmp_path, node):
    """A model given through --set NODE:model_file:= is validated before the graph is built (issue 21)."""
    bad = tmp_path / "neg.yaml"
    doc = yaml.safe_load(Path(MODEL).read_text())
    doc["body"]["inertia_cg"][0] = -0.003
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(launcher.cli.InputError, match=rf"--set {node}:model_file: {bad}: body.inertia_cg"):
        launcher.graph(launcher.parse(["--out", str(tmp_path / "r"), "--set", f"{node}:model_file:={bad}"]), tmp_path / "bag")


def test_launcher_runs_the_role_executables_with_the_nodes_params_files(tmp_path):
    """estimator_node / controller_node (not the aliases cekf_node / pid_node) under the contract's
    node names, each with its package's <node>.yaml; both executable names of a role stay
    installed and run the same main."""
    from importlib.metadata import entry_points

    a = launcher.parse(["--out", str(tmp_path / "run")])
    nodes, _ = launcher.graph(a, tmp_path / "bag")
    by = {n.name: n for n in nodes}
    assert (by[T.ESTIMATOR_NODE].exe, by[T.CONTROLLER_NODE].exe) == ("estimator_node", "controller_node")
    assert by[T.ESTIMATOR_NODE].params_files[0].name == "cekf.yaml"
    assert by[T.CONTROLLER_NODE].params_files[0].name == "pid.yaml"
    assert launcher.package_params("heli_estimator", T.ESTIMATOR_NODE)[0].name == "cekf.yaml"
    scripts = {ep.name: ep.value for ep in entry_points(group="console_scripts")}
    assert scripts["estimator_node"] == scripts["cekf_node"] == "heli_estimator.cekf_node:main"
    assert scripts["controller_node"] == scripts["pid_node"] == "heli_controller.controller_node:main"
    for pkg, exe in (("heli_estimator", "cekf_node"), ("heli_controller", "pid_node"),
                     ("heli_estimator", "estimator_node"), ("heli_controller", "controller_node")):
        assert launcher.executable(pkg, exe).is_file()


def test_joints_calibration_goes_to_the_sensor_source_and_is_checked_first(tmp_path):
    """--joints-calibration FILE (a `calibrate joints` output): --joints, FILE after the source's other params files;
    a file without joints.* values or with a bad polynomial is one line (InputError) before anything starts."""
    good = tmp_path / "joints.yaml"
    good.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"joints.chain": "yaw,pitch,roll",
                                                                "joints.gimbal_pitch.coeffs": [0.01, 5.2, 0.0, 0.1]}}}))
    for argv, source in ((["--hil"], T.INTERFACE_NODE), ([], T.PLANT_NODE)):
        a = launcher.parse(["--out", str(tmp_path / "r"), *argv, "--joints-calibration", str(good)])
        _, src = launcher.graph(a, tmp_path / "bag")
        assert src.name == source and src.params_files[-1] == good.resolve()
        assert src.params["serial.joint_fields" if argv else "joint_fields"] == "3"
    d = {n["name"]: n for n in rig.node_descriptions({"out": str(tmp_path / "l"), "joints_calibration": str(good)})}
    assert str(good.resolve()) in d[T.PLANT_NODE]["parameters"]
    for bad, why in (({"/**": {"ros__parameters": {"seed": 1}}}, "no joints.. parameters"),
                     ({"/**": {"ros__parameters": {"joints.gimbal_roll.coeffs": [0.1]}}}, "2..6 coefficients")):
        f = tmp_path / "bad.yaml"
        f.write_text(yaml.safe_dump(bad))
        with pytest.raises(launcher.cli.InputError, match=f"--joints-calibration: .*{why}"):
            launcher.graph(launcher.parse(["--out", str(tmp_path / "r"), "--joints-calibration", str(f)]), tmp_path / "bag")
