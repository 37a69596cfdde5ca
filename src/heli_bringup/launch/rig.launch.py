"""The heli rig graph for ``ros2 launch`` (a ROS 2 Jazzy install with launch / launch_ros):

    ros2 launch heli_bringup rig.launch.py [hardware:=true link:=/dev/ttyUSB0 | hil:=true] [duration:=60]
        [realtime:=true rtf:=1.0] [gains:=tuned|thesis] [controller:=TYPE] [profile:=fig_4_13] [out:=DIR] [live:=true] [joints:=true]
        [excitation:=3211] [model_file:=FILE] [set:="pid:roll.p:=30 plant:pacing:=realtime"]

The nodes are the launcher's own graph (heli_bringup.launcher.graph, what ``launch_rig`` starts):
the same executables, node names, namespace /heli, params files in the same order, parameters and
DDS environment (loopback discovery, your ROS_DOMAIN_ID or a free one). Each launch argument is the
``launch_rig`` option of the same name, parsed by the launcher's own parser.
Differences from launch_rig (it is a supervisor, launch is not): all nodes start at once (the
plant's start_subscribers holds lockstep sample 0 until cekf and the recorder are matched; launch_rig
also waits for pid), the run goes on after ``duration`` (sim time stops there: plant end_time)
until Ctrl-C, no review afterwards (``ros2 run heli_bringup review DIR/bag``), no PM QoS request.
Only this module's plain-data part runs in this workspace's tests (no launch package there).
"""

from __future__ import annotations

import os
import shlex
from typing import Any

import yaml

from heli_bringup import launcher
from heli_msgs_py import topics as T

# launch argument -> (default, launch_rig option it feeds, help). Flags take true/false.
ARGUMENTS: dict[str, tuple[str, str, str]] = {
    "hardware": ("false", "--hardware", "true: interface_node (real rig / emulator) instead of plant_node"),
    "hil": ("false", "--hil", "true: firmware in the loop (implies hardware): hil_node runs the plant and the rig's firmware in simavr"),
    "link": ("", "--link", "hardware: serial device of the interface (e.g. /dev/ttyUSB0)"),
    "link_param": ("serial.port", "--link-param", "hardware: interface_node parameter that takes link"),
    "duration": ("60.0", "--duration", "scenario length, s of sim time (the plant's end_time)"),
    "out": ("", "--out", "run folder (the bag goes to OUT/bag); default runs/rig_<date>_<time>"),
    "realtime": ("false", "--realtime", "true: plant paced in real time instead of lockstep"),
    "rtf": ("1.0", "--rtf", "real-time factor with realtime:=true"),
    "gains": ("tuned", "--gains", "PID gains: thesis = table 4.6, tuned = pid.yaml + pid_tuned.yaml"),
    "controller": ("", "--controller", launcher.controller_help()),
    "profile": ("", "--profile", "pid_node reference.profile (default from sim_pid.yaml: fig_4_13)"),
    "live": ("false", "--live", "true: also start live_view (Foxglove WebSocket on 127.0.0.1:8765)"),
    "joint_aiding": ("false", "--joint-aiding", "true: the pots and the estimator's joint aiding (estimator.joint_aiding)"),
    "joints": ("false", "--joints", "true: gimbal joint pots (simulated by the plant; on hardware 3 ADC fields): /heli/joint_states"),
    "joints_calibration": ("", "--joints-calibration", "joints.* params from `calibrate joints` for the sensor source (implies joints)"),
    "excitation": ("", "--excitation", "pid_node excitation.profile (doublet, 3211, multisine, chirp) on a hover reference"),
    "model_file": ("", "--model-file", "simulation: plant model YAML of belt_cpx.yaml's schema (e.g. sysid's model.yaml)"),
    "nice": ("0", "--nice", "start the nodes at this nice value (< 0 needs CAP_SYS_NICE)"),
    "set": ("", "--set", "extra parameters, space separated NODE:NAME:=VALUE items"),
    "params_file": ("", "--params-file", "params files of the controller (/heli/pid, e.g. tune's gains.yaml), space separated: "
                    "after the gains, before set"),
    "part": ("", "--part", "rig or station: one half of a graph split over two machines (the same ROS_DOMAIN_ID on both)"),
    "split": ("", "--split", "with part: interface (default) = the plant alone on the rig, the rest on the station; "
                             "loop = source, estimator, controller and a recorder on the rig, a recorder on the station"),
    "graph": ("", "--graph", "with part: the graph's name, the same on both halves (default from the domain and split)"),
}
FLAGS = frozenset({"hardware", "hil", "realtime", "live", "joints", "joint_aiding"})
# set for every node even when the environment has them already: DESIGN.md "DDS on these machines"
ALWAYS_SET = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION")


def launcher_argv(values: dict[str, str]) -> list[str]:
    """launch_rig's command line for the launch argument ``values`` (missing ones: defaults)."""
    argv: list[str] = []
    for name, (default, option, _help) in ARGUMENTS.items():
        v = str(values.get(name, default)).strip()
        if name in FLAGS:
            if v.lower() not in ("true", "false", "1", "0"):
                raise ValueError(f"launch argument {name}:={v!r}: expected true or false")
            if v.lower() in ("true", "1"):
                argv.append(option)
        elif name in ("set", "params_file"):  # repeatable options
            for item in shlex.split(v):
                argv += [option, item]
        elif v:
            argv += [option, v]
    return argv


def parameter_value(text: str) -> Any:
    """A ``-p name:=text`` value as ROS reads it (YAML: 2 -> int, 60.0 -> float, true -> bool)."""
    return yaml.safe_load(text) if text != "" else ""


def node_descriptions(values: dict[str, str]) -> list[dict[str, Any]]:
    """launch_ros ``Node`` keyword arguments for every process of launch_rig's graph, in its start
    order (the sensor source last); plain data, no launch import."""
    a = launcher.parse(launcher_argv(values))
    nodes, src = launcher.graph(a, launcher.run_dir(a.out) / "bag")
    members = [*nodes, src]
    if a.part:  # one half of a split graph: its nodes, the caller's discovery range (launch_rig --part)
        half, half_src = launcher.split_graph(a, nodes, src)
        members = [*half, *([half_src] if half_src else [])]
    env = launcher.ros_env(launcher.pick_domain_id(), keep_range=bool(a.part))
    # what launch_rig changes in its children's environment, and always the DDS rules
    additional_env = {k: v for k, v in env.items() if os.environ.get(k) != v or k in ALWAYS_SET}
    out = []
    for n in members:
        parameters: list[Any] = [str(f) for f in n.params_files]
        if n.params:  # after the files, as launch_rig's -p items: they win
            parameters.append({k: parameter_value(v) for k, v in n.params.items()})
        out.append({
            "package": n.pkg,
            "executable": n.exe,
            "name": n.name,
            "namespace": T.NAMESPACE,
            "arguments": list(n.args),
            "parameters": parameters,
            "additional_env": dict(additional_env),
        })
    return out


def generate_launch_description():
    """The LaunchDescription: arguments, then the nodes built when the arguments are known."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def nodes(context, *_args, **_kwargs):
        values = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
        described = node_descriptions(values)
        env = described[0]["additional_env"]
        info = LogInfo(msg=f"heli rig: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} "
                           f"ROS_AUTOMATIC_DISCOVERY_RANGE={env['ROS_AUTOMATIC_DISCOVERY_RANGE']}, "
                           f"nodes {[d['name'] for d in described]}")
        return [info, *(Node(**d, output="screen") for d in described)]

    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, _option, text) in ARGUMENTS.items()]
    return LaunchDescription([*declared, OpaqueFunction(function=nodes)])
