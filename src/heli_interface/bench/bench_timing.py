"""Interface timing figures (tables 4.1/4.2, N1/N2/N3) on the pty emulator, printed.

Run (workspace environment sourced):
    python src/heli_interface/bench/bench_timing.py [--seconds 20] [--backend serial|i2c]
Starts firmware_emulator (serial) and interface_node, answers every imu/data_raw sample
with an actuator_cmd stamped with the sample stamp (like pid_node) and prints the node's
/diagnostics timing figures at the end.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "tests"))

from harness import executable, ros_env, wait_for  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--backend", choices=["serial", "i2c"], default="serial")
    a = ap.parse_args()
    env = ros_env(int(os.environ.get("ROS_DOMAIN_ID", "0")))
    tmp = Path(tempfile.mkdtemp(prefix="heli_bench_"))
    procs = []
    try:
        args = ["-p", "diagnostics_period_s:=1.0"]
        if a.backend == "serial":
            procs.append(
                subprocess.Popen(
                    [executable("heli_interface", "firmware_emulator"), "--link", str(tmp / "tty")],
                    env=env,
                    stdout=subprocess.DEVNULL,
                    start_new_session=True,
                )
            )
            wait_for(lambda: (tmp / "tty").exists(), 10, "pty")
            args += ["-p", f"serial.port:={tmp / 'tty'}"]
        else:
            args += ["-p", "backend.type:=i2c", "-p", "i2c.bus:=fake"]
        procs.append(
            subprocess.Popen(
                [executable("heli_interface", "interface_node"), "--ros-args", *args],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        )
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import Imu

        from heli_msgs_py import topics
        from heli_msgs_py.convert import command_msg, imu_to_numpy
        from heli_msgs_py.qos import PUBLISHER_QOS, RELIABLE_SUB_QOS

        rclpy.init()
        n = rclpy.create_node("bench_controller", namespace=topics.NAMESPACE)
        pub = n.create_publisher(type(command_msg(0, [0.0] * 4)), topics.ACTUATOR_CMD, PUBLISHER_QOS)
        n.create_subscription(
            Imu, topics.IMU_RAW, lambda m: pub.publish(command_msg(imu_to_numpy(m)[0], [0.0, 0.0, 0.0, 0.0])), RELIABLE_SUB_QOS
        )
        last: dict[str, str] = {}

        def on_diag(arr: DiagnosticArray) -> None:
            for st in arr.status:
                if st.name.endswith(": timing"):
                    last.clear()
                    last.update({kv.key: kv.value for kv in st.values})

        n.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, RELIABLE_SUB_QOS)
        end = time.monotonic() + a.seconds
        while time.monotonic() < end:
            rclpy.spin_once(n, timeout_sec=0.05)
        print(f"backend {a.backend}, {a.seconds:.0f} s, window of the last <= 500 samples:")
        for k, v in last.items():
            print(f"  {k}: {v}")
        n.destroy_node()
        rclpy.shutdown()
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGINT)
            p.wait(10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
