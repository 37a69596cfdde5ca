"""The heli rig graph for ``ros2 launch`` (a ROS 2 Jazzy install with launch / launch_ros):

    ros2 launch heli_bringup rig.launch.py [hardware:=true link:=/dev/ttyUSB0 | hil:=true] [duration:=60]
        [realtime:=true rtf:=1.0] [gains:=tuned|thesis] [controller:=TYPE] [profile:=fig_4_13] [out:=DIR] [live:=true] [joints:=true]
        [excitation:=3211] [model_file:=FILE] [set:="pid:roll.p:=30 plant:pacing:=realtime"]

The nodes are the launcher's own graph (heli_bringup.launcher.graph, what ``launch_rig`` starts):
the same executables, node names, namespace /heli, params files in the same order, parameters and
DDS environment (loopback discovery, your ROS_DOMAIN_ID or a free one). Each launch argument is the
``launch_rig`` option of the same name (``-`` as ``_``), declared from and parsed by the launcher's
own parser (its help, its default; flags take true/false).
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

# launch_rig options that only its supervisor uses (no node of the graph changes with them): no
# launch argument; every other option is one, named as the option with '_' for '-'
SUPERVISOR_ONLY = frozenset({"--help", "--debug", "--no-review", "--check", "--spec",  # --spec: the review's
                             "--startup-timeout", "--stall-timeout", "--cpu-latency-us", "--discovery-window", "--on-error"})


def _arguments() -> tuple[dict[str, tuple[str, str, str]], frozenset[str], frozenset[str]]:
    """(launch argument -> (default, the launch_rig option it feeds, help), the flags (true/false),
    the repeatable ones (space separated items)), from launch_rig's own parser."""
    args: dict[str, tuple[str, str, str]] = {}
    flags, repeatable = set(), set()
    for act in launcher.parser()._actions:
        option = max(act.option_strings, key=len, default="")
        if not option.startswith("--") or option in SUPERVISOR_ONLY:
            continue
        name = option[2:].replace("-", "_")
        text = act.help or ""
        if act.nargs == 0:  # store_true
            flags.add(name)
            default, text = "false", f"true: {text}"
        elif isinstance(act.default, list) or act.default is None:
            repeatable.add(name)
            default, text = "", f"{text}; space separated items"
        else:
            default = str(act.default)
        args[name] = (default, option, text)
    return args, frozenset(flags), frozenset(repeatable)


ARGUMENTS, FLAGS, REPEATABLE = _arguments()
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
        elif name in REPEATABLE:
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
