"""The controller node in the loop over DDS: plant_node (lockstep, noise off) -> ground_truth (+
ground_truth/rates) -> pid_node (remapped as its `attitude`; rates.source vector3) -> actuator_cmd
-> plant_node, fig. 4.13 on sim time. For every controller.type the node must reproduce the
offline closed loop (heli_bringup/closed_loop.py) on the same parameters: the thesis 2.7
criteria of heli_bringup.metrics per step, and the control effort from actuator_cmd."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from harness import INSTALL, wait_for
from heli_bringup.closed_loop import SS_LIMIT_DEG, Run, coupling, simulate, step_metrics, table
from heli_controller import controller as ctl
from heli_controller.config import tuned_params
from heli_controller.profiles import FIG_4_13
from heli_model_sim.model_params import load_model_params
from heli_msgs_py import topics
from heli_msgs_py.channels import AXES
from heli_msgs_py.timeutil import stamp_to_ns

pytestmark = pytest.mark.node

CONFIG = INSTALL / "heli_controller" / "share" / "heli_controller" / "config"
DEEP = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=5000)
HOVER = load_model_params().hover_collective  # U_col: launch_rig passes the model's hover collective too
CONTROLLERS = ctl.types()  # every registered controller.type (entry-point group heli_rig.controllers)
TUNED = {"pid", "lqr"}  # the rig's own controllers, tuned for fig. 4.13: they must also meet its e_ss limit and decouple
# extra cases (name -> controller.type, parameters): the PID with its D on the body rates (derivative_on 'rate')
VARIANTS: dict[str, tuple[str, dict[str, str]]] = {"pid-rate": ("pid", {f"{a}.derivative_on": "rate" for a in AXES})}


def lockstep_run(procs, probe, controller: str, extra: dict[str, str] | None = None) -> Run:
    """fig. 4.13 through plant_node + pid_node (controller.type ``controller``, ``extra`` parameters) over DDS."""
    states = probe.collect(JointState, topics.PID_STATE, DEEP)
    cmds = probe.collect(JointState, topics.ACTUATOR_CMD, DEEP)
    n = round(FIG_4_13.duration / 0.02) + 1
    pid = procs.node(
        "heli_controller", "pid_node",
        "--params-file", str(CONFIG / "pid.yaml"), "--params-file", str(CONFIG / "pid_tuned.yaml"),
        "-p", "use_sim_time:=true", "-p", "reference.profile:=fig_4_13", "-p", f"controller.type:={controller}",
        "-p", "rates.source:=vector3", "-p", f"driver.collective:={HOVER!r}", "-r", f"{topics.ATTITUDE}:={topics.GROUND_TRUTH}",
        *[x for k, v in (extra or {}).items() for x in ("-p", f"{k}:={v}")],
    )  # fmt: skip
    wait_for(lambda: probe.node.count_subscribers(topics.absolute(topics.GROUND_TRUTH)) > 0, 20.0, "pid_node subscribed")
    wait_for(lambda: probe.node.count_publishers(topics.absolute(topics.PID_STATE)) > 0, 20.0, "pid_state publisher")
    procs.node("heli_model_sim", "plant_node", "-p", "pacing:=lockstep", "-p", "noise_enabled:=false")
    n += 250  # 5 s more: the profile may start some samples after the plant (see below)
    wait_for(lambda: len(states) >= n and len(cmds) >= n, 240.0, f"{n} pid_state and actuator_cmd samples", poll=0.2)
    assert pid.alive()
    with probe.lock:
        msgs = list(states)
        cmd = {stamp_to_ns(m.header.stamp): list(m.position) for m in list(cmds)}
    names = list(msgs[0].name)
    t_ns = np.array([stamp_to_ns(m.header.stamp) for m in msgs])
    assert np.all(np.diff(t_ns) > 0)
    # profile time: the profile starts at the first attitude pid_node answers, which under load may
    # come after the plant's first samples (lockstep timeouts while discovery finishes) and before
    # the probe's first pid_state: align on the first reference step (yaw at t = 10 s, FIG_4_13)
    ref = np.array([[m.position[names.index(f"{a}.reference")] for a in AXES] for m in msgs])
    t_yaw = FIG_4_13.step_times(AXES.index("yaw"))[0]
    k0 = int(np.flatnonzero(ref[:, 2] != 0.0)[0])
    t = (t_ns - t_ns[k0]) * 1e-9 + t_yaw
    keep = (t > -1e-9) & (t < FIG_4_13.duration + 1e-6)
    assert t[keep][0] < 5.0  # at most the start of the hover hold is missing
    msgs, t_ns, t, ref = [m for m, k in zip(msgs, keep, strict=True) if k], t_ns[keep], t[keep], ref[keep]
    n = len(msgs)
    y = np.array([[m.position[names.index(f"{a}.measurement")] for a in AXES] for m in msgs])
    u = np.array([cmd[s] for s in t_ns])  # the command answering each sample, same stamp
    return Run(t, ref, y, u, np.zeros((n, 3), bool), np.zeros((n, 3, 3)), 0.0)


@pytest.mark.parametrize("controller", [*CONTROLLERS, *VARIANTS])
def test_node_in_lockstep_loop_matches_offline_closed_loop(procs, probe, controller):
    ctype, extra = VARIANTS.get(controller, (controller, {}))
    run = lockstep_run(procs, probe, ctype, extra)
    node_ms = step_metrics(run)
    print(f"\npid_node (controller.type {ctype}, {extra}) + plant_node (lockstep, DDS), fig. 4.13:\n" + table(node_ms))
    values = {**tuned_params(), **extra}
    values["controller.type"] = ctype
    off = simulate(values)
    offline = step_metrics(off)
    assert len(node_ms) == len(offline) == 9
    for a, b in zip(node_ms, offline, strict=True):
        assert (a.axis, a.t_start) == (b.axis, pytest.approx(b.t_start, abs=1e-6))
        assert a.meets(SS_LIMIT_DEG) or controller not in TUNED, a
        assert a.ess == pytest.approx(b.ess, abs=0.05), (a, b)
        assert a.overshoot_pct == pytest.approx(b.overshoot_pct, abs=2.0), (a, b)
        assert a.effort_rms == pytest.approx(b.effort_rms, rel=0.02, abs=1e-4), (a, b)
    _, peak, final = coupling(run)
    assert final < 0.5 * peak or controller not in TUNED
