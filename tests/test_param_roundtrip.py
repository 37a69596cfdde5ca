"""Every node's parameters, as a ROS user meets them (issues 11 and 12): each numeric parameter
publishes a finite range in its descriptor, a ``ros2 param dump``-style file loads back through
the parameter services, and an integer typed for a double parameter is accepted.

The dump/load go through the `param` executable (heli_bringup.param_io mirrors ros2param's
file form and value typing), against the real nodes."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest
import yaml
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, ListParameters

from harness import executable, ros_env, wait_for

pytestmark = pytest.mark.node

NUMERIC = {ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER_ARRAY,
           ParameterType.PARAMETER_DOUBLE_ARRAY}
OWN = {"use_sim_time", "start_type_description_service"}  # rclpy's own parameters


def _nodes(tmp: Path) -> dict[str, tuple[str, str, list[str]]]:
    return {
        "/heli/plant": ("heli_model_sim", "plant_node", ["-p", "start_subscribers:=100"]),
        "/heli/cekf": ("heli_estimator", "cekf_node", []),
        "/heli/pid": ("heli_controller", "pid_node", []),
        "/heli/recorder": ("heli_bringup", "recorder", ["-p", f"output:={tmp / 'bag'}"]),
        "/heli/interface": ("heli_interface", "interface_node", ["-p", "backend.type:=i2c", "-p", "i2c.bus:=fake"]),
    }


def _param(domain_id: int, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(executable("heli_bringup", "param")), *args], env=ros_env(domain_id),
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("fqn", ["/heli/plant", "/heli/cekf", "/heli/pid", "/heli/recorder", "/heli/interface"])
def test_every_numeric_parameter_has_a_finite_range_and_a_dump_loads_back(procs, probe, tmp_path, fqn):
    pkg, exe, extra = _nodes(tmp_path)[fqn]
    procs.node(pkg, exe, "-r", "__ns:=/heli", *extra)
    wait_for(lambda: fqn in [f"{ns.rstrip('/')}/{n}" for n, ns in probe.node.get_node_names_and_namespaces()], 30, f"{fqn} up")
    names = [n for n in probe.call(ListParameters, f"{fqn}/list_parameters", ListParameters.Request(), 30).result.names
             if n not in OWN and not n.startswith("qos_overrides.")]
    desc = probe.call(DescribeParameters, f"{fqn}/describe_parameters", DescribeParameters.Request(names=names), 30).descriptors
    no_range = [d.name for d in desc if d.type in NUMERIC and not (d.floating_point_range or d.integer_range)]
    assert no_range == [], f"{fqn}: numeric parameters without a published range: {no_range}"
    for d in desc:
        for r in (*d.floating_point_range, *d.integer_range):
            assert math.isfinite(r.from_value) and math.isfinite(r.to_value), d.name

    dumped = _param(procs.domain_id, "dump", fqn)
    assert dumped.returncode == 0, dumped.stderr
    assert ".inf" not in dumped.stdout and ".nan" not in dumped.stdout, dumped.stdout
    doc = yaml.safe_load(dumped.stdout)
    assert set(doc) == {fqn} and "ros__parameters" in doc[fqn]
    f = tmp_path / "dump.yaml"
    f.write_text(dumped.stdout)
    loaded = _param(procs.domain_id, "load", fqn, str(f))
    assert loaded.returncode == 0, f"{fqn}: {loaded.stdout}{loaded.stderr}"
    assert "rejected" not in loaded.stderr


def test_integer_for_a_double_parameter_on_the_command_line_and_at_run_time(procs, probe):
    pid = procs.node("heli_controller", "pid_node", "-r", "__ns:=/heli", "-p", "roll.p:=30")
    wait_for(lambda: "/heli/pid" in [f"{ns.rstrip('/')}/{n}" for n, ns in probe.node.get_node_names_and_namespaces()]
             or not pid.alive(), 30, "pid_node up")
    assert pid.alive(), pid.log()
    assert probe.get_parameters("/heli/pid", ["roll.p"])["roll.p"] == 30.0
    r = _param(procs.domain_id, "set", "/heli/pid", "roll.p", "35")
    assert r.returncode == 0, r.stderr
    assert probe.get_parameters("/heli/pid", ["roll.p"])["roll.p"] == 35.0
    assert "Traceback" not in pid.log()
