"""Test helper process on the rig's side of the two-host tests: watches interface_node's fail-safe
and calls its ~/clear_failsafe when told (the operator on the rig).

usage: failsafe_probe.py    prints "fs <wall ns> <state> <trips> <ignored_while_latched> <esc_state>"
                            for each /diagnostics fail-safe status of /heli/interface; on SIGUSR1
                            calls ~/clear_failsafe and prints "clear <wall ns> <True|False> <message>".
Runs until SIGINT / SIGTERM. Wall ns = time.time_ns() (one kernel: the same clock as every other
process of the test, namespaces or not).
"""

from __future__ import annotations

import signal
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from std_srvs.srv import Trigger

from heli_msgs_py import topics
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.qos import RELIABLE_SUB_QOS

STATUS = f"{topics.INTERFACE_NODE}: fail-safe"


def main() -> int:
    rclpy.init()
    node = rclpy.create_node("failsafe_probe", namespace=topics.NAMESPACE)
    clear = node.create_client(Trigger, f"{topics.NAMESPACE}/{topics.INTERFACE_NODE}/clear_failsafe")
    asked = {"n": 0}
    signal.signal(signal.SIGUSR1, lambda *_: asked.__setitem__("n", asked["n"] + 1))

    def on_diag(m: DiagnosticArray) -> None:
        for st in m.status:
            if st.name.endswith(STATUS):
                v = values_of(st)
                print(f"fs {time.time_ns()} {v.get('state')} {v.get('trips')} {v.get('ignored_while_latched')} {v.get('esc_state')}",
                      flush=True)

    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, RELIABLE_SUB_QOS)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    print("probe up", flush=True)
    done = 0
    try:
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.02)
            if asked["n"] > done and clear.service_is_ready():
                done = asked["n"]
                fut = clear.call_async(Trigger.Request())
                ex.spin_until_future_complete(fut, timeout_sec=5.0)
                res = fut.result()
                ok, msg = (res.success, res.message) if res is not None else (False, "no answer in 5 s")
                print(f"clear {time.time_ns()} {ok} {msg}", flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
