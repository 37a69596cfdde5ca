"""Test helper process: a node whose life is heli_msgs_py.executor.run (tests/test_executor.py).

It publishes a counter (std_msgs/Int64 on /heli/exec_count) from a 1 ms timer and echoes every
message of /heli/exec_in, so callbacks publish all the time when a signal arrives. Its
finalize publishes -1 (a last word, which needs a live context, like the interface's neutral
line) and prints 'finalized'.
usage: executor_node.py [--ignore-sigint]   (SIGINT ignored before run(), as `node &` leaves it)
"""

import signal
import sys

from rclpy.node import Node
from std_msgs.msg import Int64

from heli_msgs_py import executor
from heli_msgs_py.qos import PUBLISHER_QOS


class CounterNode(Node):
    def __init__(self) -> None:
        super().__init__("exec_node", namespace="/heli")
        self.pub = self.create_publisher(Int64, "exec_count", PUBLISHER_QOS)
        self.n = 0
        self.create_timer(0.001, self._tick)
        self.create_subscription(Int64, "exec_in", lambda m: self.pub.publish(m), PUBLISHER_QOS)

    def _tick(self) -> None:
        self.n += 1
        self.pub.publish(Int64(data=self.n))


def _finalize(node: CounterNode) -> None:
    node.pub.publish(Int64(data=-1))
    print(f"finalized after {node.n} ticks ({executor.STOP.reason or 'no stop request'})", flush=True)


def main() -> int:
    if "--ignore-sigint" in sys.argv:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return executor.run(CounterNode, "executor_node", [a for a in sys.argv if a != "--ignore-sigint"], finalize=_finalize)


if __name__ == "__main__":
    sys.exit(main())
