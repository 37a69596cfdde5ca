"""plant_node as a real process over DDS: lockstep with a tiny command loop (the probe),
/clock steps, misses without commands, rejected commands, hold, reset, realtime, SIGINT."""

from __future__ import annotations

import itertools
import threading
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, MagneticField
from std_srvs.srv import Trigger

from harness import wait_for
from heli_msgs_py import convert, topics
from heli_msgs_py.channels import ACTUATOR_CHANNELS
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.quaternion import angle_between
from heli_msgs_py.timeutil import stamp_to_ns

pytestmark = pytest.mark.node
PERIOD_NS = 20_000_000
HOVER = [0.018315, 0.0, 0.0, 0.0]


def plant_diag(diags: list, lock: threading.Lock) -> dict[str, str]:
    with lock:
        for arr in reversed(diags):
            for st in arr.status:
                if st.hardware_id == "heli_model_sim/plant_node":
                    return values_of(st)
    return {}


def test_lockstep_clock_steps_20ms_per_answered_sample_and_bad_commands_are_counted(procs, probe) -> None:
    plant = procs.node("heli_model_sim", "plant_node", "-p", "lockstep_timeout:=0.5", "-p", "diagnostics_period:=0.5")
    clocks = probe.collect(Clock, topics.CLOCK)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    mags = probe.collect(MagneticField, topics.MAG)
    pub = probe.publisher(JointState, topics.ACTUATOR_CMD)
    imus: list[Imu] = []
    answered: list[int] = []
    echo = {"on": True}

    def on_imu(m: Imu) -> None:  # the tiny command process: answer every sample at once
        with probe.lock:
            imus.append(m)
        if echo["on"]:
            st = stamp_to_ns(m.header.stamp)
            pub.publish(convert.command_msg(st, HOVER))
            with probe.lock:
                answered.append(st)

    probe.node.create_subscription(Imu, topics.IMU_RAW, on_imu, 10)
    wait_for(lambda: len(answered) > 150, 30, "150 answered samples")
    n_ans = len(answered)

    def diag_after(n: int) -> dict[str, str] | None:  # a report made after n answered samples
        d = plant_diag(diags, probe.lock)
        return d if d and int(d["answered"]) > n else None

    d0 = wait_for(lambda: diag_after(n_ans), 10, "plant diagnostics")
    t0 = time.monotonic()
    n0 = len(imus)
    wait_for(lambda: len(imus) > n0 + 200, 20, "200 more samples")
    rate = (len(imus) - n0) / (time.monotonic() - t0)
    print(f"\nlockstep echo loop: {rate:.0f} samples/s wall = {rate * 0.02:.1f}x real time")

    d1 = wait_for(lambda: diag_after(int(d0["answered"]) + 50), 10, "newer diagnostics")
    assert int(d1["misses"]) == int(d0["misses"])  # answered samples never time out
    assert int(d1["answered"]) > int(d0["answered"])
    with probe.lock:
        stamps = [stamp_to_ns(c.clock) for c in clocks]
        imu_stamps = [stamp_to_ns(m.header.stamp) for m in imus]
        sent = list(answered)
        mag_stamps = {stamp_to_ns(m.header.stamp) for m in mags}
    assert all(b - a == PERIOD_NS for a, b in itertools.pairwise(stamps))  # exactly 20 ms per sample
    later = set(imu_stamps)
    tail = [s for s in sent[100:] if s + PERIOD_NS <= imu_stamps[-1]]
    assert tail and all(s + PERIOD_NS in later for s in tail)  # each answer released sample k+1
    assert set(imu_stamps[100:]) <= mag_stamps | {imu_stamps[-1]}  # imu/mag share stamps
    assert imus[-1].orientation_covariance[0] == -1.0

    # bad commands: NaN, unknown channel -> rejected, counted, node keeps the last good one
    pub.publish(convert.command_msg(imu_stamps[-1], [float("nan"), 0.0, 0.0, 0.0]))
    pub.publish(convert.command_msg(imu_stamps[-1], [0.02, 0.0, 0.0, 0.0], names=[*ACTUATOR_CHANNELS[:3], "throttle"]))
    wait_for(lambda: int(plant_diag(diags, probe.lock).get("rejected_commands", 0)) >= 2, 5, "2 rejected commands")
    d2 = plant_diag(diags, probe.lock)
    assert "unknown channel" in d2.get("last_rejected_commands_reason", "") or "non-finite" in d2.get("last_rejected_commands_reason", "")
    assert d2["last_command"] == str([0.018315, 0.0, 0.0, 0.0])

    # no commands: the plant reports misses and keeps running
    echo["on"] = False
    n1 = len(imus)
    wait_for(lambda: len(imus) > n1 + 5, 10, "samples without commands")
    wait_for(lambda: int(plant_diag(diags, probe.lock)["misses"]) >= int(d1["misses"]) + 3, 10, "misses in /diagnostics")
    assert plant.alive()
    assert procs.stop(plant) == 0  # clean exit on SIGINT


def test_no_commands_misses_hold_and_reset(procs, probe) -> None:
    # subscribed before the plant starts, and the plant waits for the probe's imu reader and a
    # (silent) command writer, so the held first 0.4 s are not lost to DDS discovery
    gts = probe.collect(QuaternionStamped, topics.GROUND_TRUTH)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    probe.collect(Imu, topics.IMU_RAW)
    probe.publisher(JointState, topics.ACTUATOR_CMD)  # never publishes: every sample is a miss
    plant = procs.node(
        "heli_model_sim", "plant_node",
        "-p", "lockstep_timeout:=0.02", "-p", "hold_s:=0.4", "-p", "initial_rpy:=[0.1, 0.0, 0.0]",
        "-p", "diagnostics_period:=0.3", "-p", "start_subscribers:=1",
    )
    wait_for(lambda: len(gts) > 60, 20, "ground truth samples")
    d = wait_for(lambda: plant_diag(diags, probe.lock), 5, "plant diagnostics")
    assert int(d["misses"]) > 0 and int(d["samples"]) > int(d["misses"]) - 1
    with probe.lock:
        pts = [(stamp_to_ns(m.header.stamp), convert.quaternion_stamped_to_numpy(m)[1]) for m in gts]
    held = [q for t, q in pts if t <= 400_000_000]
    free = [q for t, q in pts if t >= 1_000_000_000]
    assert held and free
    assert max(angle_between(held[0], q) for q in held) < 1e-9  # gimbal held still
    assert angle_between(held[0], free[-1]) > 1e-3  # then it moves (unstable, no controller)
    res = probe.call(Trigger, f"{topics.NAMESPACE}/{topics.PLANT_NODE}/reset", Trigger.Request())
    assert res.success
    wait_for(lambda: int(plant_diag(diags, probe.lock).get("resets", 0)) == 1, 5, "reset counted")
    assert plant.alive()


def test_realtime_pacing_advances_without_commands(procs, probe) -> None:
    procs.node("heli_model_sim", "plant_node", "-p", "pacing:=realtime", "-p", "real_time_factor:=2.0", "-p", "diagnostics_period:=0.5")
    clocks = probe.collect(Clock, topics.CLOCK)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    wait_for(lambda: len(clocks) > 20, 20, "clock")
    wait_for(lambda: len(diags) >= 3, 10, "diagnostics")
    d = plant_diag(diags, probe.lock)
    assert int(d["misses"]) == 0
    assert 1.0 < float(d["real_time_factor_measured"]) < 3.0  # loose: shared 2-core machine
    res = probe.set_parameters(f"{topics.NAMESPACE}/{topics.PLANT_NODE}", {"pacing": "sideways"})
    assert not res[0].successful and "lockstep" in res[0].reason
