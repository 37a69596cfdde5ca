"""Recovery after a backward sim-time jump (issue 11): plant_node restarted, or ~/reset, while
cekf_node and pid_node run in lockstep; printed figures, not a test.

    source scripts/env.sh && python bench/bench_plant_restart.py [--trials 5] [--mode restart|reset]

Each trial runs the loop ~2 s of sim time, then restarts plant_node (SIGINT + a new process) or
calls its ~/reset (sim time back to 0 either way) and measures, on the new run, the sim time of the
first sample from which 50 consecutive samples (1 s) are answered by pid_node's actuator_cmd.
Goal (DESIGN.md): within 1 s of sim time. Also printed: wall s from the restart to that point.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from harness import INSTALL, Procs, RosProbe, wait_for  # noqa: E402

PERIOD_NS = 20_000_000
PLANT_ARGS = ("-p", "start_subscribers:=2", "-p", "start_clock_subscribers:=2", "-p", "hold_s:=0.5")  # imu: cekf + this; /clock: cekf + pid


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--mode", choices=["restart", "reset"], default="restart")
    a = ap.parse_args()
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, JointState
    from std_srvs.srv import Trigger

    from heli_msgs_py import topics
    from heli_msgs_py.timeutil import stamp_to_ns

    DEEP = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=5000)  # noqa: N806 - lose nothing
    tmp = Path(tempfile.mkdtemp(prefix="bench_plant_restart_"))
    procs = Procs(domain_id=int(os.environ["ROS_DOMAIN_ID"]), log_dir=tmp)
    probe = RosProbe("bench_plant_restart")
    lock = threading.Lock()
    imus: list[int] = []
    cmds: list[int] = []
    rec_sim: list[float] = []
    rec_wall: list[float] = []

    def add(lst: list[int]):
        def cb(m) -> None:
            with lock:
                lst.append(stamp_to_ns(m.header.stamp))
        return cb

    probe.node.create_subscription(Imu, topics.IMU_RAW, add(imus), DEEP)
    probe.node.create_subscription(JointState, topics.ACTUATOR_CMD, add(cmds), DEEP)
    ctrl = INSTALL / "heli_controller" / "share" / "heli_controller" / "config"
    est = INSTALL / "heli_estimator" / "share" / "heli_estimator" / "config"
    try:
        procs.node("heli_estimator", "cekf_node", "--params-file", str(est / "cekf.yaml"), "-p", "use_sim_time:=true",
                   "-p", "alignment_samples:=50")
        procs.node("heli_controller", "pid_node", "--params-file", str(ctrl / "pid.yaml"), "-p", "use_sim_time:=true",
                   "-p", "reference.profile:=zero")
        plant = procs.node("heli_model_sim", "plant_node", *PLANT_ARGS, name="plant_0")
        for k in range(a.trials):
            with lock:
                n0 = len(imus)
            wait_for(lambda: len(imus) > n0 + 100 and max(imus[n0:]) >= 2_000_000_000, 60, "2 s of sim time")  # noqa: B023
            if a.mode == "restart":
                procs.stop(plant)
            with lock:
                n_imu, n_cmd = len(imus), len(cmds)
            t0 = time.monotonic()
            if a.mode == "restart":
                plant = procs.node("heli_model_sim", "plant_node", *PLANT_ARGS, name=f"plant_{k + 1}")
            else:
                res = probe.call(Trigger, f"{topics.NAMESPACE}/{topics.PLANT_NODE}/reset", Trigger.Request())
                assert res.success, res.message

            def resumed() -> tuple[int] | None:
                with lock:
                    new = imus[n_imu:]  # noqa: B023
                    got = sorted(set(new[new.index(0):] if 0 in new else []) & set(cmds[n_cmd:]))  # noqa: B023
                for i in range(len(got) - 49):
                    if got[i + 49] - got[i] == 49 * PERIOD_NS:
                        return (got[i],)
                return None

            (t_ns,) = wait_for(resumed, 120, "50 consecutive answered samples", poll=0.02)
            rec_sim.append(t_ns * 1e-9)
            rec_wall.append(time.monotonic() - t0)
            print(f"trial {k + 1}: loop resumed at sim t = {t_ns * 1e-9:.2f} s ({rec_wall[-1]:.2f} s wall after the {a.mode})")
    finally:
        procs.stop_all()
        probe.close()
    s = np.array(rec_sim)
    print(f"{a.mode}: {len(s)} trials, recovery sim s: max {s.max():.2f}, median {np.median(s):.2f}; "
          f"within 1 s: {int((s <= 1.0).sum())}/{len(s)}; wall s to recovery: max {max(rec_wall):.2f}")
    return 0 if len(s) and s.max() <= 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
