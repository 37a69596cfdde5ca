"""param: list, get, set, describe, dump and load a running node's ROS parameters (what
``ros2 param`` does, for machines without the ros2 CLI), through the node's real parameter services.

    scripts/heli-run heli_bringup param list /heli/pid
    scripts/heli-run heli_bringup param get /heli/pid roll.p roll.i
    scripts/heli-run heli_bringup param set /heli/pid roll.p 40.0
    scripts/heli-run heli_bringup param describe /heli/pid roll.p
    scripts/heli-run heli_bringup param dump /heli/pid > pid_now.yaml
    scripts/heli-run heli_bringup param load /heli/pid pid_now.yaml
    scripts/heli-run heli_bringup param apply /heli/pid gains.yaml [--dry-run]

dump writes the params-file form ``ros2 param dump`` writes; load reads such a file (or any
params file with a ``/**`` block) and types values as ``ros2 param load`` does, so a dump loads
back; load skips read-only parameters (they are fixed at start-up), sets each of the others on its
own and reports every rejection (exit 1 if any), an unknown name included. A value equal to the
node's current one changes nothing there (heli_msgs_py.params), so a dump loaded back is a no-op.
apply takes the same file all or nothing (heli_bringup.gains_apply: the differences printed first,
one atomic request, read back; ``--dry-run`` changes nothing).

Values are YAML scalars or lists (``40.0``, ``true``, ``[0.0, 0.1, 0.0]``, ``fig_4_13``), typed
as the parameter is declared: give floats with a decimal point. A rejected value prints the
node's reason and exits 1, and the node keeps its old value.
"""

from __future__ import annotations

import argparse
import array
import sys
import time
from typing import Any

from heli_msgs_py import cli
from heli_msgs_py.yaml_file import parse, read_text


def _call(node: Any, srv_type: type, name: str, request: Any, timeout: float) -> Any:
    import rclpy

    cli = node.create_client(srv_type, name)
    if not cli.wait_for_service(timeout_sec=timeout):
        raise SystemExit(f"param: no service {name} within {timeout:.0f} s (is the node running, same ROS_DOMAIN_ID?)")
    fut = cli.call_async(request)
    deadline = time.monotonic() + timeout
    while not fut.done():
        if time.monotonic() > deadline:
            raise SystemExit(f"param: {name} did not answer within {timeout:.0f} s")
        rclpy.spin_once(node, timeout_sec=0.05)
    return fut.result()


def _equal(a: Any, b: Any) -> bool:
    """A file's value equals the node's (an integer or a '1e-06' string in the file equals the node's double)."""
    if isinstance(a, (list, tuple, array.array)) and isinstance(b, (list, tuple, array.array)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    num = (int, float)
    if isinstance(a, str) and isinstance(b, float):  # '1e-06': a string as ros2 types it, a number to the node
        try:
            return float(a) == b
        except ValueError:
            return False
    if isinstance(a, num) and isinstance(b, num) and not isinstance(a, bool) and not isinstance(b, bool):
        return float(a) == float(b)
    return a == b


def _show(v: Any) -> Any:
    """A parameter value for printing: arrays as plain lists."""
    return list(v) if isinstance(v, array.array) else v


def main(argv: list[str] | None = None) -> int:
    """CLI entry point: 0 done, 1 the node refused a value (or did not answer), 2 a file or value the
    tool cannot use (one line, nothing sent; heli_msgs_py.cli)."""
    ap = cli.ArgumentParser(prog="param", description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("verb", choices=("list", "get", "set", "describe", "dump", "load", "apply"))
    ap.add_argument("node", help="fully qualified node name, e.g. /heli/pid")
    ap.add_argument("args", nargs="*", help="get/describe: NAME...; set: NAME VALUE; load, apply: FILE")
    ap.add_argument("--timeout", type=float, default=10.0, help="s to wait for the node's services")
    ap.add_argument("--dry-run", action="store_true",
                    help="apply: print the differences (current -> new), change nothing")
    a = ap.parse_args(argv)
    if a.verb == "set" and len(a.args) != 2:
        ap.error("set takes NAME VALUE")
    if a.verb == "get" and not a.args:
        ap.error("get takes NAME...")
    if a.verb in ("load", "apply") and len(a.args) != 1:
        ap.error(f"{a.verb} takes FILE")
    if a.dry_run and a.verb != "apply":
        ap.error("--dry-run is for apply")
    if a.verb == "apply":  # all or nothing, the differences first (heli_bringup.gains_apply)
        from heli_bringup.gains_apply import apply_gains

        return apply_gains(a.node, a.args[0], a.dry_run, a.timeout)
    return cli.guard("param", a.debug, lambda: _main(a))


def _main(a: argparse.Namespace) -> int:
    import rclpy
    from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
    from rclpy.parameter import Parameter, parameter_value_to_python

    from heli_bringup import param_io

    if a.verb == "load":
        with cli.inputs():  # size cap, UTF-8 (heli_msgs_py.yaml_file): the message names the file
            text = read_text(a.args[0])
        with cli.inputs(a.args[0]):  # safe loader without aliases, then the node's block
            loaded = param_io.load(text, a.node.rstrip("/"))
    if a.verb == "set":
        with cli.inputs(f"value {a.args[1]!r}"):
            value = parse(a.args[1], "value")
            set_msg = Parameter(a.args[0], value=value).to_parameter_msg()

    rclpy.init(args=None)
    node = rclpy.create_node("param_cli", start_parameter_services=False)
    try:
        node_fqn = a.node.rstrip("/")
        if a.verb == "list":
            res = _call(node, ListParameters, f"{node_fqn}/list_parameters", ListParameters.Request(), a.timeout)
            for n in sorted(res.result.names):
                print(n)
            return 0
        if a.verb == "dump":
            names = _call(node, ListParameters, f"{node_fqn}/list_parameters", ListParameters.Request(), a.timeout).result.names
            res = _call(node, GetParameters, f"{node_fqn}/get_parameters", GetParameters.Request(names=names), a.timeout)
            print(param_io.dump(node_fqn, {n: parameter_value_to_python(v) for n, v in zip(names, res.values, strict=True)}), end="")
            return 0
        if a.verb in ("get", "describe", "set", "load"):
            wanted = list(loaded) if a.verb == "load" else a.args[:1] if a.verb == "set" else a.args
            declared = set(_call(node, ListParameters, f"{node_fqn}/list_parameters", ListParameters.Request(), a.timeout).result.names)
            unknown = [n for n in wanted if n not in declared]
            if unknown and a.verb != "load":
                print(f"param: {node_fqn} has no parameter {', '.join(unknown)} (`param list {node_fqn}` lists them)", file=sys.stderr)
                return 1
        if a.verb == "describe":
            res = _call(node, DescribeParameters, f"{node_fqn}/describe_parameters", DescribeParameters.Request(names=a.args), a.timeout)
            for d in res.descriptors:
                rng = ""
                if d.floating_point_range:
                    rng = f" range [{d.floating_point_range[0].from_value:g}, {d.floating_point_range[0].to_value:g}]"
                elif d.integer_range:
                    rng = f" range [{d.integer_range[0].from_value}, {d.integer_range[0].to_value}]"
                ro = " (read-only)" if d.read_only else ""
                print(f"{d.name}: {Parameter.Type(d.type).name.lower()}{rng}{ro}: {d.description}")
            return 0
        if a.verb == "load":
            for n in unknown:
                print(f"rejected {n}: {node_fqn} has no such parameter", file=sys.stderr)
            names = [n for n in loaded if n in declared]
            desc = _call(node, DescribeParameters, f"{node_fqn}/describe_parameters", DescribeParameters.Request(names=names), a.timeout)
            read_only = {n for n, d in zip(names, desc.descriptors, strict=True) if d.read_only}
            todo = {n: loaded[n] for n in names if n not in read_only}
            now = _call(node, GetParameters, f"{node_fqn}/get_parameters", GetParameters.Request(names=list(todo)), a.timeout).values
            differ = None  # (the node answers no values when one name vanished meanwhile)
            if len(now) == len(todo):
                differ = sum(not _equal(v, parameter_value_to_python(c)) for v, c in zip(todo.values(), now, strict=True))
            req = SetParameters.Request(parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in todo.items()])
            results = _call(node, SetParameters, f"{node_fqn}/set_parameters", req, a.timeout).results
            bad = [(n, r.reason) for n, r in zip(todo, results, strict=True) if not r.successful]
            for n, why in bad:
                print(f"rejected {n}: {why}", file=sys.stderr)
            print(f"loaded {len(todo) - len(bad)} of {len(todo)} parameters"
                  + (f", {differ} of them different from the node's values" if differ is not None else "")
                  + f" ({len(read_only)} read-only skipped"
                  + (f", {len(unknown)} unknown" if unknown else "") + ")")
            return 1 if bad or unknown else 0
        if a.verb == "get":
            res = _call(node, GetParameters, f"{node_fqn}/get_parameters", GetParameters.Request(names=a.args), a.timeout)
            for n, v in zip(a.args, res.values, strict=True):
                print(f"{n}: {_show(parameter_value_to_python(v))!r}")
            return 0
        name = a.args[0]
        req = SetParameters.Request(parameters=[set_msg])
        r = _call(node, SetParameters, f"{node_fqn}/set_parameters", req, a.timeout).results[0]
        if r.successful:  # the value as the node stored it (a '1e-06' string taken as 1e-06)
            got = _call(node, GetParameters, f"{node_fqn}/get_parameters", GetParameters.Request(names=[name]), a.timeout)
            print(f"set {name} = {_show(parameter_value_to_python(got.values[0])) if got.values else value!r}")
            return 0
        print(f"rejected: {r.reason}", file=sys.stderr)
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
