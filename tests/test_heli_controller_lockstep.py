"""pid_node in the loop over DDS: plant_node (lockstep, noise off) -> ground_truth -> pid_node
(remapped as its `attitude`) -> actuator_cmd -> plant_node, fig. 4.13 on sim time, gains
pid.yaml + pid_tuned.yaml. The node must reproduce the offline closed loop (heli_bringup/closed_loop.py)."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from harness import INSTALL, wait_for
from heli_bringup.closed_loop import Run, coupling, simulate, step_metrics, table
from heli_controller.config import tuned_params
from heli_controller.profiles import FIG_4_13
from heli_msgs_py import topics
from heli_msgs_py.channels import AXES
from heli_msgs_py.timeutil import stamp_to_ns

pytestmark = pytest.mark.node

CONFIG = INSTALL / "heli_controller" / "share" / "heli_controller" / "config"
DEEP = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=5000)


def test_node_in_lockstep_loop_matches_offline_closed_loop(procs, probe):
    states = probe.collect(JointState, topics.PID_STATE, DEEP)
    n = round(FIG_4_13.duration / 0.02) + 1
    pid = procs.node(
        "heli_controller", "pid_node",
        "--params-file", str(CONFIG / "pid.yaml"), "--params-file", str(CONFIG / "pid_tuned.yaml"),
        "-p", "use_sim_time:=true", "-p", "reference.profile:=fig_4_13", "-r", f"{topics.ATTITUDE}:={topics.GROUND_TRUTH}",
    )  # fmt: skip
    wait_for(lambda: probe.node.count_subscribers(topics.absolute(topics.GROUND_TRUTH)) > 0, 20.0, "pid_node subscribed")
    wait_for(lambda: probe.node.count_publishers(topics.absolute(topics.PID_STATE)) > 0, 20.0, "pid_state publisher")
    procs.node("heli_model_sim", "plant_node", "-p", "pacing:=lockstep", "-p", "noise_enabled:=false")
    wait_for(lambda: len(states) >= n, 240.0, f"{n} pid_state samples", poll=0.2)
    assert pid.alive()
    with probe.lock:
        msgs = list(states)[:n]
    names = list(msgs[0].name)
    t_ns = np.array([stamp_to_ns(m.header.stamp) for m in msgs])
    assert np.all(np.diff(t_ns) > 0)
    t = (t_ns - t_ns[0]) * 1e-9
    ref = np.array([[m.position[names.index(f"{a}.reference")] for a in AXES] for m in msgs])
    y = np.array([[m.position[names.index(f"{a}.measurement")] for a in AXES] for m in msgs])
    run = Run(t, ref, y, np.zeros((n, 4)), np.zeros((n, 3), bool), np.zeros((n, 3, 3)), 0.0)
    node_ms = step_metrics(run)
    print("\npid_node + plant_node (lockstep, DDS), fig. 4.13:\n" + table(node_ms))
    offline = step_metrics(simulate(tuned_params()))
    for a, b in zip(node_ms, offline, strict=True):
        assert (a.axis, a.t_step) == (b.axis, b.t_step)
        assert a.settled and a.ss_error < 0.5, a
        assert a.ss_error == pytest.approx(b.ss_error, abs=0.05), (a, b)
        assert a.overshoot_pct == pytest.approx(b.overshoot_pct, abs=2.0), (a, b)
    _, peak, final = coupling(run)
    assert final < 0.5 * peak
