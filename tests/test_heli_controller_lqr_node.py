"""pid_node with controller.type lqr as a real process (sim time and inputs from the test):
body rates paired with the attitude by stamp (either arrival order), the command equals the
pure LqrController's, a live weight change recomputes the gain (post-set callback) and acts on
the next sample, weights without a stabilising gain are rejected with the reason, and an
unknown controller.type stops the node at start with one line."""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from harness import INSTALL, wait_for
from heli_controller.config import load_params
from heli_controller.controller import make_controller
from heli_controller.lqr import load_plant
from heli_model_sim.model import load_model_params
from heli_msgs_py import topics
from heli_msgs_py.convert import command_to_numpy, quaternion_stamped, rpy_stamped
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.quaternion import from_euler_zyx
from heli_msgs_py.timeutil import ns_to_stamp, stamp_to_ns

pytestmark = pytest.mark.node

NODE = "/heli/pid"
PARAMS = INSTALL / "heli_controller" / "share" / "heli_controller" / "config" / "pid.yaml"
TS = 20_000_000  # ns
RPY = np.array([0.03, -0.02, 0.05])
RATES = np.array([0.1, -0.2, 0.05])
HOVER = load_model_params().hover_collective  # launch_rig sets driver.collective to it


class Loop:
    """The test plays plant + estimator: /clock, attitude and rates (ground_truth/rates)."""

    def __init__(self, probe) -> None:
        self.probe = probe
        self.clock = probe.publisher(Clock, topics.CLOCK)
        self.att = probe.publisher(QuaternionStamped, topics.ATTITUDE)
        self.rates = probe.publisher(Vector3Stamped, topics.GROUND_TRUTH_RATES)
        self.cmds = probe.collect(JointState, topics.ACTUATOR_CMD)
        self.t = 100 * 1_000_000_000

    def cmd_for(self, stamp_ns: int):
        with self.probe.lock:
            return next((m for m in self.cmds if stamp_to_ns(m.header.stamp) == stamp_ns), None)

    def send(self, rates_first: bool = True) -> int:
        self.t += TS
        self.clock.publish(Clock(clock=ns_to_stamp(self.t)))
        att = quaternion_stamped(self.t, from_euler_zyx(*RPY), "rig_initial")
        rt = rpy_stamped(self.t, RATES.tolist())
        for pub, msg in ((self.rates, rt), (self.att, att)) if rates_first else ((self.att, att), (self.rates, rt)):
            pub.publish(msg)
        return self.t

    def sample(self, rates_first: bool = True) -> np.ndarray:
        t = self.send(rates_first)
        return command_to_numpy(wait_for(lambda: self.cmd_for(t), 10.0, f"actuator_cmd stamped {t}"))[1]


def values_of_last(diags: list) -> dict[str, str]:
    """The key/values of the controller's last /diagnostics status."""
    st = [m.status[0] for m in list(diags) if m.status and "controller" in m.status[0].name]
    return values_of(st[-1]) if st else {}


def offline(values: dict, n: int) -> list[np.ndarray]:
    """The pure controller's first n commands for the same inputs (reference zero, dt = Ts)."""
    c = make_controller(values)
    return [np.array(c.update([0.0, 0.0, 0.0], RPY, RATES, TS * 1e-9)) for _ in range(n)]


def test_lqr_node_rates_pairing_and_live_gain(procs, probe):
    node = procs.node("heli_controller", "pid_node", "--params-file", str(PARAMS), "-p", "use_sim_time:=true",
                      "-p", "diagnostics_period:=0.1",
                      "-p", "controller.type:=lqr", "-p", "rates.source:=vector3", "-p", f"driver.collective:={HOVER!r}")
    loop = Loop(probe)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    wait_for(lambda: loop.att.get_subscription_count() > 0 and loop.rates.get_subscription_count() > 0
             and probe.node.count_publishers(topics.absolute(topics.ACTUATOR_CMD)) > 0, 20.0, "pid_node (lqr) up")

    def warm():
        t = loop.send()
        return loop.cmd_for(t - TS) or loop.cmd_for(t)

    wait_for(warm, 20.0, "first actuator_cmd")
    values = load_params(PARAMS)
    values.update({"controller.type": "lqr", "driver.collective": HOVER})

    def fresh_pair() -> list[np.ndarray]:
        assert probe.call(Trigger, f"{NODE}/reset", Trigger.Request()).success  # integral, observer and stamp state
        return [loop.sample(rates_first=True), loop.sample(rates_first=False)]

    got = fresh_pair()
    want = offline(values, 2)
    for g, w in zip(got, want, strict=True):
        assert g == pytest.approx(w, abs=1e-12)  # both arrival orders answered with the rates of the same stamp
    assert got[0][0] == HOVER == load_plant().collective  # U_col held = the linearisation's (the model's hover)

    # live weight change: the gain is recomputed after the change is accepted
    new = {"lqr.q_attitude": [4000.0, 4000.0, 2000.0]}
    res = probe.set_parameters(NODE, new)
    assert res[0].successful, res[0].reason
    got2 = fresh_pair()
    want2 = offline({**values, **new}, 2)
    for g, w in zip(got2, want2, strict=True):
        assert g == pytest.approx(w, abs=1e-12)
    assert not np.allclose(got2[0], got[0])

    # weights without a stabilising gain, a wrong length, R out of range: rejected, old gain stays
    for change, reason in [
        ({"lqr.q_integral": [0.0, 0.0, 0.0]}, "lqr:"),
        ({"lqr.r": [1.0, 1.0]}, "lqr.r must have 3 values"),
        ({"lqr.r": [0.0, 1.0, 1.0]}, "lqr.r: must be in [0.001, 1e+06]"),
        ({"controller.type": "pid"}, "read-only"),
    ]:
        res = probe.set_parameters(NODE, change)
        assert not res[0].successful and reason in res[0].reason, (change, res[0].reason)
    got3 = fresh_pair()
    for g, w in zip(got3, want2, strict=True):
        assert g == pytest.approx(w, abs=1e-12)

    # an attitude whose rates never come: answered (with the latest earlier rates) when the next
    # attitude arrives, counted as rates_missing in /diagnostics; the loop goes on
    loop.t += TS
    lone = loop.t
    loop.clock.publish(Clock(clock=ns_to_stamp(lone)))
    loop.att.publish(quaternion_stamped(lone, from_euler_zyx(*RPY), "rig_initial"))
    loop.sample()
    assert loop.cmd_for(lone) is not None
    wait_for(lambda: loop.clock.publish(Clock(clock=ns_to_stamp(loop.t))) or int(values_of_last(diags).get("rates_missing", 0)) == 1,
             10.0, "rates_missing counted")
    assert node.alive()


def test_unknown_controller_type_stops_at_start(procs):
    p = procs.node("heli_controller", "pid_node", "-p", "controller.type:=mpc")
    rc = p.wait(30.0)
    lines = [ln for ln in p.log().splitlines() if ln.strip()]
    assert rc == 2, p.log()
    from heli_controller.controller import types

    assert len(lines) == 1 and f"controller.type: must be one of {list(types())}" in lines[0], lines  # every registered type
