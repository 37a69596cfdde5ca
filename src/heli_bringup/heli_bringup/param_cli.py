"""param: get, set and list a running node's ROS parameters (what ``ros2 param`` does, for
machines without the ros2 CLI), through the node's real parameter services.

    scripts/heli-run heli_bringup param list /heli/pid
    scripts/heli-run heli_bringup param get /heli/pid roll.p roll.i
    scripts/heli-run heli_bringup param set /heli/pid roll.p 40.0

Values are YAML scalars or lists (``40.0``, ``true``, ``[0.0, 0.1, 0.0]``, ``fig_4_13``), typed
as the parameter is declared: give floats with a decimal point. A rejected value prints the
node's reason and exits 1, and the node keeps its old value.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import yaml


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


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    ap = argparse.ArgumentParser(prog="param", description=__doc__.splitlines()[0])
    ap.add_argument("verb", choices=("list", "get", "set"))
    ap.add_argument("node", help="fully qualified node name, e.g. /heli/pid")
    ap.add_argument("args", nargs="*", help="get: NAME...; set: NAME VALUE")
    ap.add_argument("--timeout", type=float, default=10.0, help="s to wait for the node's services")
    a = ap.parse_args(argv)
    if a.verb == "set" and len(a.args) != 2:
        ap.error("set takes NAME VALUE")
    if a.verb == "get" and not a.args:
        ap.error("get takes NAME...")

    import rclpy
    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
    from rclpy.parameter import Parameter, parameter_value_to_python

    rclpy.init(args=None)
    node = rclpy.create_node("param_cli", start_parameter_services=False)
    try:
        node_fqn = a.node.rstrip("/")
        if a.verb == "list":
            res = _call(node, ListParameters, f"{node_fqn}/list_parameters", ListParameters.Request(), a.timeout)
            for n in sorted(res.result.names):
                print(n)
            return 0
        if a.verb == "get":
            res = _call(node, GetParameters, f"{node_fqn}/get_parameters", GetParameters.Request(names=a.args), a.timeout)
            for n, v in zip(a.args, res.values, strict=True):
                print(f"{n}: {parameter_value_to_python(v)!r}")
            return 0
        name, text = a.args
        value = yaml.safe_load(text)
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        r = _call(node, SetParameters, f"{node_fqn}/set_parameters", req, a.timeout).results[0]
        if r.successful:
            print(f"set {name} = {value!r}")
            return 0
        print(f"rejected: {r.reason}", file=sys.stderr)
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
