"""Send a gains file (``param dump``'s form: ``/heli/pid:`` / ``ros__parameters``, e.g. tune's
DIR/gains.yaml) to a running node through its parameter services (issue 24, the live path).

    scripts/heli-run heli_bringup param apply /heli/pid gains.yaml --dry-run   # the differences, nothing changed
    scripts/heli-run heli_bringup param apply /heli/pid gains.yaml             # then for real
    (tune --apply /heli/pid gains.yaml [--dry-run] calls the same function)

Unlike ``param load`` (every value on its own, the rest kept), the file is all or nothing: the
parameters that differ from the node's are sent in one atomic request (SetParametersAtomically),
so the node's whole-configuration check sees the new gains together and a rejection changes
nothing; then they are read back. Exit codes (DESIGN.md): 0 applied (or nothing to change, or a
dry run), 1 the node refused (a value, a read-only parameter that differs) or did not answer, 2 a
file the tool cannot use or that names parameters the node does not have (one line, nothing sent).
"""

from __future__ import annotations

import sys
from typing import Any

from heli_bringup import param_io
from heli_bringup.param_cli import _call, _equal, _show
from heli_msgs_py.yaml_file import one_line, read_text

PROG = "gains"


def read_gains(path: str, node: str) -> dict[str, Any]:
    """The file's parameters for ``node`` (typed as ``ros2 param load`` does); OSError / ValueError
    (one line) when unreadable, not YAML, or without a block for the node."""
    return param_io.load(read_text(path), node)


def _err(msg: str) -> None:
    print(f"{PROG}: {msg}", file=sys.stderr, flush=True)


def apply_gains(node: str, path: str, dry_run: bool, timeout: float = 10.0) -> int:
    """Apply the parameters of ``path`` to the running ``node`` (e.g. /heli/pid): print the
    differences (``name: current -> new``), then, unless ``dry_run``, set them atomically and
    read them back. -> exit code (module docstring)."""
    node = "/" + node.strip("/")
    try:
        wanted = read_gains(path, node)
    except (OSError, ValueError) as e:
        _err(f"error: {path}: {one_line(e)}")
        return 2
    import rclpy

    own = not rclpy.ok()
    if own:
        rclpy.init(args=None)
    cli = rclpy.create_node("gains_apply", start_parameter_services=False)
    try:
        return _apply(cli, node, path, wanted, dry_run, timeout)
    except SystemExit as e:  # param_cli._call: no service / no answer within the timeout
        _err(f"failed: {e.code}" if isinstance(e.code, str) else "failed: the node did not answer")
        return 1
    finally:
        cli.destroy_node()
        if own:
            rclpy.try_shutdown()


def _apply(cli: Any, node: str, path: str, wanted: dict[str, Any], dry_run: bool, timeout: float) -> int:
    from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParametersAtomically
    from rclpy.parameter import Parameter, parameter_value_to_python

    declared = set(_call(cli, ListParameters, f"{node}/list_parameters", ListParameters.Request(), timeout).result.names)
    unknown = sorted(n for n in wanted if n not in declared)
    if unknown:
        _err(f"error: {path}: {node} has no parameter {', '.join(unknown)} (nothing sent)")
        return 2
    names = list(wanted)
    now = _call(cli, GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names), timeout).values
    if len(now) != len(names):
        _err(f"failed: {node} answered {len(now)} values for {len(names)} parameters")
        return 1
    current = {n: parameter_value_to_python(v) for n, v in zip(names, now, strict=True)}
    differ = [n for n in names if not _equal(wanted[n], current[n])]
    print(f"{node}: {len(differ)} of {len(names)} parameters of {path} differ from the node's"
          + (" (dry run: nothing changed)" if dry_run else ""), flush=True)
    for n in differ:
        print(f"  {n}: {_show(current[n])!r} -> {_show(wanted[n])!r}", flush=True)
    if not differ:
        return 0
    desc = _call(cli, DescribeParameters, f"{node}/describe_parameters", DescribeParameters.Request(names=differ), timeout)
    read_only = [n for n, d in zip(differ, desc.descriptors, strict=True) if d.read_only]
    if read_only:
        _err(f"refused: {', '.join(read_only)} of {node} {'is' if len(read_only) == 1 else 'are'} read-only "
             f"(set at start: launch_rig --params-file {path}); nothing {'would be ' if dry_run else ''}changed")
        return 1
    if dry_run:
        return 0
    req = SetParametersAtomically.Request(parameters=[Parameter(n, value=wanted[n]).to_parameter_msg() for n in differ])
    r = _call(cli, SetParametersAtomically, f"{node}/set_parameters_atomically", req, timeout).result
    if not r.successful:
        _err(f"refused by {node}: {r.reason or 'no reason given'}; nothing changed")
        return 1
    back = _call(cli, GetParameters, f"{node}/get_parameters", GetParameters.Request(names=differ), timeout).values
    wrong = [n for n, v in zip(differ, back, strict=False) if not _equal(wanted[n], parameter_value_to_python(v))]
    if wrong or len(back) != len(differ):
        _err(f"failed: read back from {node} differs for {', '.join(wrong) or 'some parameters'}")
        return 1
    print(f"applied {len(differ)} parameters to {node}, read back equal ({len(names) - len(differ)} already equal)", flush=True)
    return 0
