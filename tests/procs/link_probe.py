"""Test helper process for the two-host tests: a publisher or a subscriber of std_msgs/String.

usage: link_probe.py pub RATE_HZ   publish "k <wall ns>" on /heli/link_probe at RATE_HZ until SIGINT
       link_probe.py sub           print "recv k <monotonic ns>" per message received (best effort,
                                   so a sample lost on the link stays lost: the gap shows in k)
       link_probe.py diag          print each /diagnostics status as one JSON line: name, level
                                   (0 OK, 1 WARN, 2 ERROR), message, values
The publisher uses the contract's PUBLISHER_QOS; the subscriber SENSOR_SUB_QOS.
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from std_msgs.msg import String

from heli_msgs_py import topics
from heli_msgs_py.qos import PUBLISHER_QOS, RELIABLE_SUB_QOS, SENSOR_SUB_QOS

TOPIC = "link_probe"


def publish(rate_hz: float) -> None:
    node = rclpy.create_node("link_probe_pub", namespace=topics.NAMESPACE)
    pub = node.create_publisher(String, TOPIC, PUBLISHER_QOS)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    period = 1.0 / rate_hz
    t0 = time.monotonic()
    k = 0
    print("publishing", flush=True)
    while rclpy.ok():
        pub.publish(String(data=f"{k} {time.time_ns()}"))
        k += 1
        next_t = t0 + k * period  # absolute schedule on the monotonic clock
        while (remaining := next_t - time.monotonic()) > 0:
            ex.spin_once(timeout_sec=remaining)


def subscribe() -> None:
    node = rclpy.create_node("link_probe_sub", namespace=topics.NAMESPACE)

    def cb(m: String) -> None:
        print(f"recv {m.data.split()[0]} {time.monotonic_ns()}", flush=True)

    node.create_subscription(String, TOPIC, cb, SENSOR_SUB_QOS)
    print("subscribed", flush=True)
    rclpy.spin(node)


def diagnostics() -> None:
    node = rclpy.create_node("diag_probe", namespace=topics.NAMESPACE)

    def cb(m: DiagnosticArray) -> None:
        for st in m.status:
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
            print(json.dumps({"name": st.name, "level": level, "message": st.message,
                              "values": {kv.key: kv.value for kv in st.values}}), flush=True)

    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, cb, RELIABLE_SUB_QOS)
    print("subscribed", flush=True)
    rclpy.spin(node)


def main() -> int:
    rclpy.init()
    try:
        if sys.argv[1] == "pub":
            publish(float(sys.argv[2]))
        elif sys.argv[1] == "diag":
            diagnostics()
        else:
            subscribe()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
