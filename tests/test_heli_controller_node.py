"""pid_node as a real process: live parameters through the parameter services, rejection
with reason, stale attitude stops the output (sim time driven by the test's /clock)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from harness import INSTALL, wait_for
from heli_controller.profiles import FIG_4_13
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import topics
from heli_msgs_py.channels import AXES
from heli_msgs_py.convert import command_to_numpy, quaternion_stamped, rpy_stamped
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.quaternion import from_euler_zyx
from heli_msgs_py.timeutil import ns_to_stamp, stamp_to_ns

pytestmark = pytest.mark.node

NODE = "/heli/pid"
PARAMS = INSTALL / "heli_controller" / "share" / "heli_controller" / "config" / "pid.yaml"
TS = 20_000_000  # 50 Hz, ns


class Loop:
    """The test plays plant + estimator: /clock and attitude, collects commands."""

    def __init__(self, probe) -> None:
        self.probe = probe
        self.clock = probe.publisher(Clock, topics.CLOCK)
        self.att = probe.publisher(QuaternionStamped, topics.ATTITUDE)
        self.cmds = probe.collect(JointState, topics.ACTUATOR_CMD)
        self.state = probe.collect(JointState, topics.PID_STATE)
        self.diag = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
        self.t = 100 * 1_000_000_000

    def tick(self, ns: int | None = None) -> None:
        if ns is not None:
            self.t = ns
        self.clock.publish(Clock(clock=ns_to_stamp(self.t)))

    def attitude(self, stamp_ns: int, roll: float, q=None) -> None:
        m = quaternion_stamped(stamp_ns, from_euler_zyx(roll, 0.0, 0.0), "rig_initial")
        if q is not None:
            m.quaternion.w, m.quaternion.x, m.quaternion.y, m.quaternion.z = q
        self.att.publish(m)

    def cmd_for(self, stamp_ns: int):
        with self.probe.lock:
            return next((m for m in self.cmds if stamp_to_ns(m.header.stamp) == stamp_ns), None)

    def sample(self, roll: float) -> JointState:
        """Next sample: clock k, attitude stamped k; returns the command answering it."""
        self.t += TS
        self.tick()
        self.attitude(self.t, roll)
        t = self.t
        return wait_for(lambda: self.cmd_for(t), 10.0, f"actuator_cmd stamped {t}")

    def state_of(self, cmd: JointState) -> JointState:
        """The pid_state published with ``cmd`` (same stamp)."""

        def find():
            with self.probe.lock:
                return next((m for m in self.state if m.header.stamp == cmd.header.stamp), None)

        return wait_for(find, 10.0, "pid_state of the sample")

    def last_diag(self) -> dict[str, str]:
        with self.probe.lock:
            return values_of(self.diag[-1].status[0]) if self.diag else {}


def u_lat_expected(p: dict, kp: float, roll: float) -> float:
    u = p["driver.lateral.gain"] * kp * (0.0 - roll) + p["driver.lateral.offset"]
    return min(max(u, p["driver.lateral.min"]), p["driver.lateral.max"])


def test_live_parameters_rejection_and_stale_attitude(procs, probe):
    assert Path(PARAMS).exists()
    node = procs.node(
        "heli_controller",
        "pid_node",
        "--params-file",
        str(PARAMS),
        "-p",
        "use_sim_time:=true",
        "-p",
        "roll.i:=0.0",
        "-p",
        "roll.d:=0.0",
        "-p",
        "diagnostics_period:=0.1",
    )
    loop = Loop(probe)
    wait_for(
        lambda: loop.att.get_subscription_count() > 0 and probe.node.count_publishers(topics.absolute(topics.ACTUATOR_CMD)) > 0,
        20.0,
        "pid_node to subscribe attitude / publish actuator_cmd",
    )

    # warm-up until the node's command publisher is matched to our subscription
    def warm():
        loop.t += TS
        loop.tick()
        loop.attitude(loop.t, 0.0)
        return loop.cmd_for(loop.t - TS) or loop.cmd_for(loop.t)

    wait_for(warm, 20.0, "first actuator_cmd")
    assert node.alive()

    names = ["roll.p", "driver.lateral.gain", "driver.lateral.offset", "driver.lateral.min", "driver.lateral.max"]
    p = probe.get_parameters(NODE, names)
    assert p["roll.p"] == 50.0  # table 4.6 from config/pid.yaml
    roll = 0.002  # rad, small enough that the driver does not limit U_lat
    _, u = command_to_numpy(loop.sample(roll))
    assert u[1] == pytest.approx(u_lat_expected(p, 50.0, roll), abs=1e-9)
    assert abs(u[1]) < p["driver.lateral.max"]

    # a change through the real /set_parameters service acts on the very next sample
    res = probe.set_parameters(NODE, {"roll.p": 10.0})
    assert res[0].successful, res[0].reason
    cmd = loop.sample(roll)
    _, u = command_to_numpy(cmd)
    assert u[1] == pytest.approx(u_lat_expected(p, 10.0, roll), abs=1e-9)
    st = loop.state_of(cmd)
    assert st.position[st.name.index("roll.p")] == pytest.approx(10.0 * -roll)

    # rejected values return their reason; the old value stays and stays in use
    bad = [
        ({"roll.p": -1.0}, "roll.p out of range Min: 0.0"),  # (rclpy checks the published range first)
        ({"roll.d": math.nan}, "roll.d out of range"),
        ({"roll.i_clamp_min": 0.8}, "roll.i_clamp_min (0.8) > roll.i_clamp_max (0.5)"),
        ({"yaw.antiwindup_strategy": "legacy"}, "yaw.antiwindup_strategy: must be one of"),
        ({"driver.pedal.min": 2.0}, "driver.pedal.min out of range"),
        ({"roll.derivative_on": "gyro"}, "roll.derivative_on: must be one of"),
        ({"roll.lead_ratio": 0.0}, "roll.lead_ratio out of range"),  # the lead's a (issue 24): in [0.01, 0.99]
        ({"pitch.setpoint_weight": 1.5}, "pitch.setpoint_weight out of range"),
        # started without the body-rate subscription: D on the rate cannot be switched on live
        ({"pitch.derivative_on": "rate"}, "not subscribed to the rates"),
    ]
    assert probe.set_parameters(NODE, {"roll.i_clamp_max": 0.5})[0].successful  # (the service sets one at a time)
    for change, reason in bad:
        res = probe.set_parameters(NODE, change)
        assert not res[0].successful and reason in res[0].reason, (change, res[0].reason)
    now = probe.get_parameters(NODE, ["roll.p", "roll.d", "roll.i_clamp_min", "yaw.antiwindup_strategy", "driver.pedal.min",
                                       "pitch.derivative_on"])
    assert now == {
        "pitch.derivative_on": "measurement",
        "roll.p": 10.0,
        "roll.d": 0.0,
        "roll.i_clamp_min": -1000.0,
        "yaw.antiwindup_strategy": "back_calculation",
        "driver.pedal.min": -1.0,
    }
    _, u = command_to_numpy(loop.sample(roll))
    assert u[1] == pytest.approx(u_lat_expected(p, 10.0, roll), abs=1e-9)

    # a malformed attitude is counted and answered by nothing
    loop.t += TS
    loop.tick()
    loop.attitude(loop.t, 0.0, q=(2.0, 0.0, 0.0, 0.0))
    bad_t = loop.t
    wait_for(lambda: loop.tick(loop.t + 5 * TS) or int(loop.last_diag().get("bad_attitude", 0)) >= 1, 10.0, "bad_attitude counted")

    # stale: the clock runs on without attitude -> reported in /diagnostics, no output
    wait_for(lambda: loop.tick(loop.t + TS) or loop.last_diag().get("state") == "stale", 10.0, "stale state in /diagnostics")
    n_cmds = len(loop.cmds)
    resumed = int(loop.last_diag()["resumed"])
    old = loop.t - 10 * TS  # newer than any sample so far, but 10 samples older than the clock (> 3)
    loop.attitude(old, roll)
    wait_for(lambda: loop.tick(loop.t + TS) or int(loop.last_diag().get("stale_attitude", 0)) >= 1, 10.0, "stale_attitude counted")
    assert loop.cmd_for(old) is None and loop.cmd_for(bad_t) is None
    assert len(loop.cmds) == n_cmds
    with probe.lock:
        st = next(s for s in reversed(loop.diag) if values_of(s.status[0]).get("state") == "stale").status[0]
    assert st.level == diag.ERROR

    # fresh attitude again -> output resumes (PIDs restarted)
    _, u = command_to_numpy(loop.sample(roll))
    assert u[1] == pytest.approx(u_lat_expected(p, 10.0, roll), abs=1e-9)
    wait_for(lambda: loop.tick(loop.t + 1) or loop.last_diag().get("state") == "running", 10.0, "running state again")
    assert int(loop.last_diag()["resumed"]) == resumed + 1

    # integrator reset service
    assert probe.call(Trigger, f"{NODE}/reset", Trigger.Request()).success
    wait_for(lambda: loop.tick(loop.t + 1) or int(loop.last_diag().get("reset", 0)) == 1, 10.0, "reset counted")

    # reference from the attitude_ref topic
    assert probe.set_parameters(NODE, {"reference.profile": "topic"})[0].successful
    ref_pub = probe.publisher(Vector3Stamped, topics.ATTITUDE_REF)
    wait_for(lambda: ref_pub.get_subscription_count() > 0, 10.0, "attitude_ref subscription")
    ref_pub.publish(rpy_stamped(loop.t, [0.05, -0.02, 0.1]))

    def ref_seen():
        st = loop.state_of(loop.sample(0.0))
        return [st.position[st.name.index(f"{a}.reference")] for a in AXES] == pytest.approx([0.05, -0.02, 0.1])

    wait_for(ref_seen, 10.0, "attitude_ref used as the reference")

    # built-in profile on the ROS (sim) clock: fig. 4.13's yaw step at profile time 10 s
    start_s = (loop.t + TS) * 1e-9 - 9.99  # next sample at profile time 9.99 s, the one after at 10.01 s
    res = probe.set_parameters(NODE, {"reference.start_time": start_s, "reference.profile": "fig_4_13"})
    assert all(r.successful for r in res), [r.reason for r in res]

    def yaw_ref_of(cmd: JointState) -> float:
        st = loop.state_of(cmd)
        return st.position[st.name.index("yaw.reference")]

    assert yaw_ref_of(loop.sample(0.0)) == 0.0
    assert yaw_ref_of(loop.sample(0.0)) == pytest.approx(FIG_4_13.at(10.0)[2]) != 0.0
    assert node.alive()
