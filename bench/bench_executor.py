"""A/B benchmark: heli_msgs_py.executor.LeanExecutor vs rclpy's SingleThreadedExecutor.

    source scripts/env.sh && python bench/bench_executor.py [--seconds 3] [--rounds 3] [--burst 2000]

One node under test (a subscription that answers on a second topic, plus a 100 Hz timer and
a service, the shape of our nodes) is spun either by LeanExecutor or by
``heli_msgs_py.executor.spin_rclpy`` (SingleThreadedExecutor, the fallback of the version
guard). A driver node in the same process (its own context and thread, always LeanExecutor,
so its cost is the same on both sides) measures:

- ping-pong round trips per second (the driver publishes the next ping when the answer
  arrives: the per-message cost of a loop like the lockstep graph's hops);
- burst callbacks per second (``--burst`` messages published at once into a keep-all
  reliable subscription: how fast the node's callbacks drain a queue).

The rounds alternate A and B, so load changes on the machine hit both; the figures printed
are medians over the rounds and the lean / rclpy ratio.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import threading
import time

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int64
from std_srvs.srv import Trigger

from heli_msgs_py.executor import LeanExecutor, StopRequest, rclpy_version, spin_rclpy

DEEP = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


class Spun:
    """A node in its own context, spun on a thread by the chosen executor until closed."""

    def __init__(self, name: str, kind: str) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, namespace="/heli_bench", context=self.ctx)
        self.kind = kind
        self.stop = StopRequest()
        self.thread: threading.Thread | None = None

    def start(self) -> None:
        if self.kind == "lean":
            ex = LeanExecutor(self.node, stop=self.stop)
            self.thread = threading.Thread(target=ex.spin, daemon=True)
        else:
            self.thread = threading.Thread(target=spin_rclpy, args=(self.node, self.stop), daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.stop.request("done")
        if self.thread is not None:
            self.thread.join(10.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def node_under_test(kind: str) -> Spun:
    s = Spun(f"bx_{kind}", kind)
    n = s.node
    pong = n.create_publisher(Int64, "bx_pong", DEEP)
    count = [0]

    def on_ping(m: Int64) -> None:
        count[0] += 1
        pong.publish(m)

    n.create_subscription(Int64, "bx_ping", on_ping, DEEP)
    n.create_timer(0.01, lambda: None)
    n.create_service(Trigger, "~/trigger", lambda _q, r: r)
    s.start()
    return s


def measure(kind: str, seconds: float, burst: int) -> tuple[float, float]:
    """(round trips / s, burst callbacks / s) of one node under executor ``kind``."""
    dut = node_under_test(kind)
    drv = Spun(f"bx_driver_{kind}", "lean")
    ping = drv.node.create_publisher(Int64, "bx_ping", DEEP)
    got = [0]
    done = threading.Event()
    state = {"mode": "idle", "target": 0}

    def on_pong(m: Int64) -> None:
        got[0] += 1
        if state["mode"] == "pingpong":
            ping.publish(Int64(data=m.data + 1))
        elif state["mode"] == "burst" and got[0] >= state["target"]:
            done.set()

    drv.node.create_subscription(Int64, "bx_pong", on_pong, DEEP)
    drv.start()
    try:
        deadline = time.monotonic() + 30.0
        while (ping.get_subscription_count() == 0 or drv.node.count_publishers("/heli_bench/bx_pong") == 0) and time.monotonic() < deadline:
            time.sleep(0.05)
        if ping.get_subscription_count() == 0:
            raise SystemExit(f"{kind}: the node under test was not discovered in 30 s")
        state["mode"] = "pingpong"
        ping.publish(Int64(data=0))
        time.sleep(0.5)  # warm-up
        n0, t0 = got[0], time.perf_counter()
        time.sleep(seconds)
        rtt = (got[0] - n0) / (time.perf_counter() - t0)
        state["mode"] = "idle"
        time.sleep(0.3)  # the last round trip drains
        got[0] = 0
        state.update(mode="burst", target=burst)
        t0 = time.perf_counter()
        for k in range(burst):
            ping.publish(Int64(data=k))
        done.wait(60.0)
        cbs = got[0] / (time.perf_counter() - t0)
        return rtt, cbs
    finally:
        drv.close()
        dut.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="s of ping-pong per round and executor")
    ap.add_argument("--rounds", type=int, default=3, help="A/B rounds (alternating)")
    ap.add_argument("--burst", type=int, default=2000, help="messages per burst")
    a = ap.parse_args(argv)
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST" or not os.environ.get("ROS_DOMAIN_ID"):
        print("run after `source scripts/env.sh` (LOCALHOST discovery, own ROS_DOMAIN_ID)", file=sys.stderr)
        return 2
    res: dict[str, list[tuple[float, float]]] = {"lean": [], "rclpy": []}
    for r in range(a.rounds):
        for kind in (("lean", "rclpy") if r % 2 == 0 else ("rclpy", "lean")):
            rtt, cbs = measure(kind, a.seconds, a.burst)
            res[kind].append((rtt, cbs))
            print(f"round {r + 1} {kind:5s}: {rtt:8.0f} round trips/s, {cbs:8.0f} burst callbacks/s", flush=True)
    med = {k: (statistics.median(x[0] for x in v), statistics.median(x[1] for x in v)) for k, v in res.items()}
    print(f"\nrclpy {rclpy_version()}, {a.rounds} rounds x {a.seconds:g} s, burst {a.burst} (medians)")
    print("| executor | round trips/s | burst callbacks/s |\n|---|---|---|")
    for k in ("lean", "rclpy"):
        print(f"| {k} | {med[k][0]:.0f} | {med[k][1]:.0f} |")
    print(f"| lean / rclpy | {med['lean'][0] / med['rclpy'][0]:.2f}x | {med['lean'][1] / med['rclpy'][1]:.2f}x |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
