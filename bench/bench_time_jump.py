"""Recovery of cekf_node + pid_node after a backward jump of sim time (issue 11), printed.

    source scripts/env.sh && python bench/bench_time_jump.py [--trials 10] [--run-s 0.5]

cekf_node and pid_node run as real processes (use_sim_time, alignment_samples 5); this process
plays the plant from its own rclpy probe (tests/loop_driver.py): per sample k it publishes /clock,
imu/mag and imu/data_raw stamped k and waits (up to 2 s wall) for the actuator_cmd answering it
(lockstep). Each trial runs --run-s of sim time, then sim time goes back to 0 (a plant restart:
/clock 0, samples from 0 again) and the trial measures the sim time of the first sample answered
by a command after the jump (0.000 s = the very first one). A sample that reaches a node before
the /clock it was sent after is judged against the old clock and may cost one sample (20 ms).
Goal (DESIGN.md): resume within 1 s of sim time.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from loop_driver import TS, ImuDriver, S  # noqa: E402

from harness import Procs, RosProbe, Timeout, wait_for  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--run-s", type=float, default=0.5, help="sim s of normal samples before each jump")
    a = ap.parse_args()
    from sensor_msgs.msg import JointState

    from heli_msgs_py import topics
    from heli_msgs_py.timeutil import stamp_to_ns

    tmp = Path(tempfile.mkdtemp(prefix="bench_time_jump_"))
    procs = Procs(domain_id=int(os.environ["ROS_DOMAIN_ID"]), log_dir=tmp)
    probe = RosProbe("bench_time_jump")
    rec: list[float] = []
    try:
        procs.node("heli_estimator", "cekf_node", "-p", "use_sim_time:=true", "-p", "alignment_samples:=5", "-p", "mag_wait:=0.05")
        procs.node("heli_controller", "pid_node", "-p", "use_sim_time:=true")
        cmds: set[int] = set()

        def on_cmd(m: JointState) -> None:
            with probe.lock:
                cmds.add(stamp_to_ns(m.header.stamp))

        probe.node.create_subscription(JointState, topics.ACTUATOR_CMD, on_cmd, 50)
        loop = ImuDriver(probe)
        loop.ready()
        wait_for(lambda: probe.node.count_publishers(topics.absolute(topics.ACTUATOR_CMD)) > 0, 20.0, "pid_node up")

        def step(t_ns: int, timeout: float) -> bool:
            loop.tick(t_ns)
            loop.send(t_ns)
            try:
                wait_for(lambda: t_ns in cmds, timeout, "command")
                return True
            except Timeout:
                return False

        t0 = 10 * S
        while not step(t0, 2.0):  # warm up until commands come through both nodes
            t0 += TS
        for k in range(a.trials):
            t = t0 + TS
            while t < t0 + round(a.run_s * S):
                step(t, 2.0)
                t += TS
            t_back = 0  # the jump: sim time back to 0
            while not step(t_back, 2.0):
                t_back += TS
                if t_back > 2 * S:
                    raise SystemExit("no command within 2 s of sim time after the jump")
            rec.append(t_back * 1e-9)
            print(f"trial {k + 1}: jump {t * 1e-9:.2f} s -> 0 s, first command answers the sample at {t_back * 1e-9:.3f} s")
            t0 = t_back
    finally:
        probe.close()
        procs.stop_all()
    r = np.array(rec)
    print(f"recovery after a backward jump (sim s, {len(r)} trials): median {np.median(r):.3f}, max {r.max():.3f} (goal <= 1 s)")
    return 0 if r.max() <= 1.0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
