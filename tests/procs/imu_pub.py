"""Test helper process: publishes N sensor_msgs/Imu at a rate on the contract topic/QoS.

Sample k carries gyro = (k, -k, 0.5 k) * 1e-3 rad/s, accel = (0, 0, 9.80665 + k * 1e-6) and
stamp k * 20 ms, so the receiver can check order and values. Waits for a subscriber first.
usage: imu_pub.py N RATE_HZ
"""

import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import Imu

from heli_msgs_py import convert, topics
from heli_msgs_py.frames import IMU_FRAME
from heli_msgs_py.qos import PUBLISHER_QOS


def main() -> int:
    n, rate = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("imu_pub", namespace=topics.NAMESPACE)
    pub = node.create_publisher(Imu, topics.IMU_RAW, PUBLISHER_QOS)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    deadline = time.monotonic() + 20.0
    while pub.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            print("no subscriber appeared", flush=True)
            return 2
        ex.spin_once(timeout_sec=0.02)
    period = 1.0 / rate
    t0 = time.monotonic()
    for k in range(n):
        msg = convert.imu_msg(k * 20_000_000, [k * 1e-3, -k * 1e-3, 0.5 * k * 1e-3], [0.0, 0.0, 9.80665 + k * 1e-6], IMU_FRAME)
        pub.publish(msg)
        # pace on the monotonic clock (absolute schedule, no drift)
        next_t = t0 + (k + 1) * period
        while (remaining := next_t - time.monotonic()) > 0:
            ex.spin_once(timeout_sec=remaining)
    print(f"published {n}", flush=True)
    # keep the writer alive until the reader is gone so reliable data is delivered
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() > 0 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
