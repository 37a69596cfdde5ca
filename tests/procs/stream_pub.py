"""Test helper process: an independent source of the graph's topics for the recorder's fault tests.

    stream_pub.py --n N --rate HZ [--topics imu_raw,attitude,...] [--depth D] [--positions K]
                  [--name NODE] [--type string] [--wait-subs S]

Publishes N samples per topic at HZ with the contract QoS (heli_msgs_py.qos.PUBLISHER_QOS;
``--depth`` overrides its history depth), sample k stamped k * 20 ms, in the order given.
Topics: imu_raw (sensor_msgs/Imu), attitude (QuaternionStamped), actuator_cmd and pid_state
(JointState; pid_state with ``--positions`` values, to make messages big). ``--type string``
publishes std_msgs/String on the same topic names instead (a rogue publisher of another type).
Waits until the first topic has ``--wait-subs`` matched readers, prints ``published N`` at the
end, then waits (at most 30 s) until every sample is acknowledged by the reliable readers
(a stalled reader catches up from the writer history) and exits; SIGINT/SIGTERM stop it.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

import rclpy
from geometry_msgs.msg import QuaternionStamped
from rclpy.duration import Duration
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from heli_msgs_py import convert, topics
from heli_msgs_py.frames import IMU_FRAME
from heli_msgs_py.qos import PUBLISHER_QOS

TYPES = {"imu_raw": Imu, "attitude": QuaternionStamped, "actuator_cmd": JointState, "pid_state": JointState}
NAMES = {"imu_raw": topics.IMU_RAW, "attitude": topics.ATTITUDE, "actuator_cmd": topics.ACTUATOR_CMD, "pid_state": topics.PID_STATE}


def message(kind: str, k: int, positions: int):
    """Sample k of a topic (stamp k * 20 ms)."""
    st = k * 20_000_000
    if kind == "imu_raw":
        return convert.imu_msg(st, [k * 1e-3, -k * 1e-3, 0.5], [0.0, 0.0, 9.80665], IMU_FRAME)
    if kind == "attitude":
        return convert.quaternion_stamped(st, [1.0, 0.0, 0.0, 0.0], "rig")
    if kind == "actuator_cmd":
        return convert.command_msg(st, [0.018315, 0.0, 0.0, 0.0])
    return convert.joint_state(st, [f"v{i}" for i in range(positions)], [float(i + k) for i in range(positions)])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, required=True)
    ap.add_argument("--rate", type=float, required=True)
    ap.add_argument("--topics", default="imu_raw")
    ap.add_argument("--depth", type=int, default=0, help="writer history depth (default: the contract's)")
    ap.add_argument("--positions", type=int, default=8)
    ap.add_argument("--name", default="stream_pub")
    ap.add_argument("--type", default="", choices=["", "string"])
    ap.add_argument("--wait-subs", type=int, default=1)
    a = ap.parse_args()
    stop = {"now": False}

    def on_signal(_s, _f):
        stop["now"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(a.name, namespace=topics.NAMESPACE)
    qos = PUBLISHER_QOS if not a.depth else QoSProfile(reliability=PUBLISHER_QOS.reliability, history=PUBLISHER_QOS.history,
                                                        depth=a.depth, durability=PUBLISHER_QOS.durability)
    kinds = a.topics.split(",")
    pubs = [(k, node.create_publisher(String if a.type else TYPES[k], NAMES[k], qos)) for k in kinds]
    deadline = time.monotonic() + 30.0
    while pubs[0][1].get_subscription_count() < a.wait_subs and not stop["now"]:
        if time.monotonic() > deadline:
            print("no subscriber appeared", flush=True)
            return 2
        time.sleep(0.02)
    # the others' readers too (a reader matched on the first topic discovers the rest at once)
    while not all(p.get_subscription_count() >= a.wait_subs for _, p in pubs) and time.monotonic() < deadline:
        time.sleep(0.02)
    period = 1.0 / a.rate
    t0 = time.monotonic()
    for i in range(a.n):
        if stop["now"]:
            break
        for kind, p in pubs:
            p.publish(message(kind, i, a.positions) if not a.type else String(data=f"rogue {i}"))
        next_t = t0 + (i + 1) * period
        while (left := next_t - time.monotonic()) > 0:
            time.sleep(left)
    print(f"published {a.n}", flush=True)
    deadline = time.monotonic() + 30.0
    for _, p in pubs:
        while not stop["now"] and time.monotonic() < deadline:
            if p.wait_for_all_acked(Duration(seconds=0.2)):
                break
    print("acknowledged", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
