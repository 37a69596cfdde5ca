"""Issue 11 item 4: restarting plant_node while cekf_node and pid_node run (sim time goes back
to 0). The restarted plant publishes /clock from 0 again, and the loop must resume: commands
answer samples again within 1 s of sim time after the restart."""

from __future__ import annotations

import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from harness import INSTALL, wait_for
from heli_model_sim.model_params import load_model_params
from heli_msgs_py import topics
from heli_msgs_py.timeutil import stamp_to_ns

pytestmark = pytest.mark.node
PERIOD_NS = 20_000_000
RESUME_S = 1.0  # sim s: DESIGN.md, a node resumes within 1 s of sim time after a backward jump
CTRL = INSTALL / "heli_controller" / "share" / "heli_controller" / "config"
EST = INSTALL / "heli_estimator" / "share" / "heli_estimator" / "config"
DEEP = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=5000)  # the probe loses nothing


def test_faults_plant_restart_loop_resumes(procs, probe) -> None:
    imus: list[int] = []
    cmds: list[int] = []
    clocks = probe.collect(Clock, topics.CLOCK)

    def on_imu(m: Imu) -> None:
        with probe.lock:
            imus.append(stamp_to_ns(m.header.stamp))

    def on_cmd(m: JointState) -> None:
        with probe.lock:
            cmds.append(stamp_to_ns(m.header.stamp))

    probe.node.create_subscription(Imu, topics.IMU_RAW, on_imu, DEEP)
    probe.node.create_subscription(JointState, topics.ACTUATOR_CMD, on_cmd, DEEP)
    cekf = procs.node("heli_estimator", "cekf_node", "--params-file", str(EST / "cekf.yaml"),
                      "-p", "use_sim_time:=true", "-p", "alignment_samples:=50")
    pid = procs.node("heli_controller", "pid_node", "--params-file", str(CTRL / "pid.yaml"),
                     "-p", "use_sim_time:=true", "-p", "reference.profile:=zero",
                     "-p", f"driver.collective:={load_model_params().hover_collective!r}")
    # imu readers: cekf + probe; /clock readers: cekf, pid, probe (they see the jump before the data)
    plant_args = ("-p", "start_subscribers:=2", "-p", "start_clock_subscribers:=3", "-p", "hold_s:=0.5", "-p", "diagnostics_period:=0.5")
    plant = procs.node("heli_model_sim", "plant_node", *plant_args, name="plant_1")
    wait_for(lambda: len(set(cmds) & set(imus)) >= 150, 60, "150 samples answered before the restart")
    assert procs.stop(plant) == 0
    with probe.lock:
        n_imu, n_cmd, n_clock = len(imus), len(cmds), len(clocks)
        t_before = max(imus)
    assert t_before >= 149 * PERIOD_NS  # stamps 0 .. 149 answered: sim time ran on before the restart

    procs.node("heli_model_sim", "plant_node", *plant_args, name="plant_2")
    wait_for(lambda: len(imus) > n_imu and len(clocks) > n_clock, 30, "samples and /clock of the restarted plant")
    with probe.lock:
        first_clock = stamp_to_ns(clocks[n_clock].clock)
        first_sample = imus[n_imu]
    assert first_sample == 0 and first_clock == 0  # sim time went back to 0

    def answered_after_restart() -> set[int]:
        with probe.lock:
            return set(imus[n_imu:]) & set(cmds[n_cmd:])

    def resumed() -> tuple[int] | None:
        got = sorted(answered_after_restart())
        # the loop is back once 50 consecutive samples (1 s) are answered
        for i in range(len(got) - 49):
            if got[i + 49] - got[i] == 49 * PERIOD_NS:
                return (got[i],)  # a tuple: stamp 0 is a valid answer
        return None

    (t_resume,) = wait_for(resumed, 60, "50 consecutive answered samples after the restart", poll=0.05)
    print(f"\nplant restart: loop resumed at sim t = {t_resume * 1e-9:.2f} s after the backward jump "
          f"from {t_before * 1e-9:.2f} s")
    assert t_resume <= RESUME_S * 1e9, f"loop resumed only at {t_resume * 1e-9:.2f} s of sim time (> {RESUME_S} s)"
    assert cekf.alive() and pid.alive()
