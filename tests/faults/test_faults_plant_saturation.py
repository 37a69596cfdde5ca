"""Issue 11 item 5: plant_node commanded U_col = 1e3 and 1e300 (and the other channels far out)
by an independent rclpy publisher (the test's probe, not the project's controller) saturates at
the actuators' limits, stays finite, stays alive and reports the saturation in /diagnostics."""

from __future__ import annotations

import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import QuaternionStamped
from sensor_msgs.msg import Imu, JointState

from harness import wait_for
from heli_msgs_py import actuator_limits, convert, topics
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.timeutil import stamp_to_ns

pytestmark = pytest.mark.node
LIM = actuator_limits.load()


def plant_status(diags: list, lock) -> DiagnosticStatus | None:
    with lock:
        for arr in reversed(diags):
            for st in arr.status:
                if st.hardware_id == "heli_model_sim/plant_node":
                    return st
    return None


def test_faults_plant_saturation_huge_collective_commands(procs, probe) -> None:
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    gts = probe.collect(QuaternionStamped, topics.GROUND_TRUTH)
    rotor = probe.collect(JointState, topics.ROTOR_STATE)
    pub = probe.publisher(JointState, topics.ACTUATOR_CMD)
    imus: list[Imu] = []
    phases = [[1e3, 0.0, 0.0, 0.0]] * 60 + [[1e300, -1e300, 1e300, -1e300]] * 60 + [[-1e300, 1e3, -1e3, 1e300]] * 60
    sent: list[int] = []

    def answer(m: Imu) -> None:  # answer each sample with the next fault command
        with probe.lock:
            imus.append(m)
            i = len(sent)
        if i < len(phases):
            st = stamp_to_ns(m.header.stamp)
            pub.publish(convert.command_msg(st, phases[i]))
            with probe.lock:
                sent.append(st)

    probe.node.create_subscription(Imu, topics.IMU_RAW, answer, 10)
    plant = procs.node("heli_model_sim", "plant_node", "-p", "lockstep_timeout:=0.5", "-p", "diagnostics_period:=0.3",
                       "-p", "start_subscribers:=1")
    wait_for(lambda: len(sent) >= len(phases), 60, f"{len(phases)} fault commands answered")

    def reported() -> DiagnosticStatus | None:
        st = plant_status(diags, probe.lock)
        return st if st is not None and int(values_of(st).get("saturated_commands", 0)) >= len(phases) else None

    st = wait_for(reported, 15, "every fault command counted as saturated")
    v = values_of(st)
    assert plant.alive()
    assert int(v["saturated_collective"]) >= len(phases)  # every one of them had |U_col| >= 1e3
    assert int(v["saturated_lateral"]) >= 120 and int(v["saturated_pedal"]) >= 120
    assert int(v["nonfinite_resets"]) == 0  # the saturated model never went non-finite
    assert int(v["answered"]) >= len(phases)  # the loop kept stepping on every command
    assert "1e+300" in v["last_saturated_commands_reason"] and "clipped" in v["last_saturated_commands_reason"]
    assert eval(v["last_command"]) == [LIM.lo[0], LIM.hi[1], LIM.lo[2], LIM.hi[3]]  # held at the limits
    with probe.lock:
        reports = [st for arr in diags for st in arr.status if st.hardware_id == "heli_model_sim/plant_node"]
    prev = 0
    for r in reports:  # a report whose period clipped commands is never OK, and says so
        n = int(values_of(r)["saturated_commands"])
        if n > prev:
            assert r.level != DiagnosticStatus.OK and "saturated_commands" in r.message, (r.level, r.message)
        prev = n
    assert any(r.level == DiagnosticStatus.WARN and "saturated_commands" in r.message for r in reports)
    with probe.lock:
        imu_vals = [(m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z,
                     m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z) for m in imus]
        q = [convert.quaternion_stamped_to_numpy(m)[1] for m in gts]
        thrust = [m.position[0] for m in rotor]
    assert len(imu_vals) > len(phases)
    assert all(math.isfinite(x) for vals in imu_vals for x in vals)
    assert q and all(math.isfinite(x) for qq in q for x in qq)
    stall = max(abs(t) for t in thrust)
    assert all(math.isfinite(t) for t in thrust) and 1.0 < stall < 1e3  # N: the stalled rotor, not 1e300
    assert procs.stop(plant) == 0
