#!/usr/bin/env python3
"""Benchmark of heli_model_sim (prints figures; not a test).

    python bench/bench_plant.py                 # model core: sim s per wall s at the 2 ms step
    python bench/bench_plant.py --graph         # plant_node (lockstep) + a tiny echo commander over DDS
    python bench/bench_plant.py --echo N        # (internal) the echo commander: answers N samples, prints rate

Run inside the workspace environment: bash scripts/setup.sh && source scripts/env.sh.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def bench_core(sim_s: float, repeats: int) -> None:
    from heli_model_sim.dynamics import make_derivative, rotor_thrust
    from heli_model_sim.model import HeliModel, load_model_params

    p = load_model_params()
    u = [p.hover_collective, 0.02, -0.01, 0.002]
    best = float("inf")
    for _ in range(repeats):
        m = HeliModel(p, dt=0.002)
        m.reset()
        n = round(sim_s / 0.02)
        t0 = time.perf_counter()
        for _ in range(n):
            m.step(u, 0.02)
        best = min(best, time.perf_counter() - t0)
    f = make_derivative(p)
    r = rotor_thrust(p, u[0])
    s = m.state_zdown
    k = 20000
    t0 = time.perf_counter()
    for _ in range(k):
        f(s, r.thrust, r.drag_torque, 0.02, -0.01, 0.002, True, True)
    d_us = (time.perf_counter() - t0) / k * 1e6
    per_sample_ms = best / n * 1e3
    print(f"model core: {sim_s:.0f} s simulated in {best:.3f} s wall (best of {repeats}) -> {sim_s / best:.0f}x real time")
    print(f"model core: {per_sample_ms:.3f} ms per 20 ms sample (10 RK4 steps of 2 ms = 40 derivative evaluations)")
    print(f"model core: {d_us:.2f} us per derivative evaluation")


def echo(n: int) -> None:
    """Tiny command process: answer each imu sample with a hover command stamped like it."""
    import rclpy
    from sensor_msgs.msg import Imu, JointState

    from heli_msgs_py import convert, topics
    from heli_msgs_py.qos import PUBLISHER_QOS, RELIABLE_SUB_QOS
    from heli_msgs_py.timeutil import stamp_to_ns

    rclpy.init()
    node = rclpy.create_node("bench_echo", namespace=topics.NAMESPACE)
    pub = node.create_publisher(JointState, topics.ACTUATOR_CMD, PUBLISHER_QOS)
    from heli_model_sim.model_params import load_model_params

    hover = [load_model_params().hover_collective, 0.0, 0.0, 0.0]
    state = {"k": 0, "t0": 0.0, "s0": 0}
    warm = 100

    def on_imu(m: Imu) -> None:
        st = stamp_to_ns(m.header.stamp)
        pub.publish(convert.command_msg(st, hover))
        state["k"] += 1
        if state["k"] == warm:
            state["t0"], state["s0"] = time.perf_counter(), st

    node.create_subscription(Imu, topics.IMU_RAW, on_imu, RELIABLE_SUB_QOS)
    while rclpy.ok() and state["k"] < warm + n:
        rclpy.spin_once(node, timeout_sec=1.0)
    wall = time.perf_counter() - state["t0"]
    sim = (state["k"] - warm) * 0.02
    print(f"graph (plant_node lockstep + echo commander): {n} samples in {wall:.2f} s wall -> "
          f"{n / wall:.0f} samples/s = {sim / wall:.1f}x real time")
    node.destroy_node()
    rclpy.shutdown()


def bench_graph(n: int) -> None:
    plant = subprocess.Popen(
        [str(ROOT / "install/heli_model_sim/lib/heli_model_sim/plant_node"), "--ros-args", "-p", "lockstep_timeout:=0.2",
         "--log-level", "warn"],
        start_new_session=True,
    )
    try:
        subprocess.run([sys.executable, __file__, "--echo", str(n)], check=True, timeout=120)
    finally:
        plant.send_signal(signal.SIGINT)
        try:
            plant.wait(10)
        except subprocess.TimeoutExpired:
            plant.kill()
            plant.wait(5)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sim-s", type=float, default=20.0, help="simulated seconds for the core benchmark")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--graph", action="store_true", help="also run plant_node + echo commander")
    ap.add_argument("--samples", type=int, default=1500, help="samples for --graph")
    ap.add_argument("--echo", type=int, default=0, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.echo:
        echo(a.echo)
        return
    bench_core(a.sim_s, a.repeats)
    if a.graph:
        bench_graph(a.samples)


if __name__ == "__main__":
    main()
