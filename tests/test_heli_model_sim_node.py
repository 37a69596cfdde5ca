"""plant_node as a real process over DDS: lockstep with a tiny command loop (the probe),
/clock steps, misses without commands, rejected commands, hold, reset, realtime, SIGINT."""

from __future__ import annotations

import itertools
import signal
import threading
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, MagneticField
from std_srvs.srv import Trigger

from harness import wait_for
from heli_model_sim.model_params import load_model_params
from heli_msgs_py import convert, topics
from heli_msgs_py.channels import ACTUATOR_CHANNELS
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.qos import RELIABLE_SUB_QOS
from heli_msgs_py.quaternion import angle_between
from heli_msgs_py.timeutil import stamp_to_ns

pytestmark = pytest.mark.node
PERIOD_NS = 20_000_000
HOVER = [load_model_params().hover_collective, 0.0, 0.0, 0.0]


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
    assert d2["last_command"] == str(HOVER)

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
    clocks = probe.collect(Clock, topics.CLOCK)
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
    # ~/reset = a plant restart without losing the connections: sim time back to 0, /clock too
    n_gt, n_clock = len(gts), len(clocks)
    res = probe.call(Trigger, f"{topics.NAMESPACE}/{topics.PLANT_NODE}/reset", Trigger.Request())
    assert res.success and "back to 0" in res.message
    wait_for(lambda: int(plant_diag(diags, probe.lock).get("resets", 0)) == 1, 5, "reset counted")
    wait_for(lambda: len(gts) > n_gt + 20 and len(clocks) > n_clock, 10, "samples after the reset")
    with probe.lock:
        tail = [(stamp_to_ns(m.header.stamp), convert.quaternion_stamped_to_numpy(m)[1]) for m in gts[n_gt:]]
        clock_tail = [stamp_to_ns(c.clock) for c in clocks[n_clock:]]
    # samples published while the reset request travelled are of the old run; then time goes back to 0
    i0 = next(i for i, (t, _) in enumerate(tail) if t == 0)
    assert all(t > pts[-1][0] - PERIOD_NS for t, _ in tail[:i0]) and pts[-1][0] > 1_000_000_000
    after = tail[i0:]
    assert 0 in clock_tail and all(t > 1_000_000_000 for t in clock_tail[: clock_tail.index(0)])
    assert all(b[0] - a[0] == PERIOD_NS for a, b in itertools.pairwise(after))  # and runs on from 0
    assert angle_between(after[0][1], held[0]) < 1e-9  # at the initial attitude, held again
    assert float(plant_diag(diags, probe.lock)["sim_time"]) < pts[-1][0] * 1e-9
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
    # pacing is in the start-up set (docs/INTERFACES.md): refused at run time, a valid value too
    for value in ("sideways", "lockstep"):
        res = probe.set_parameters(f"{topics.NAMESPACE}/{topics.PLANT_NODE}", {"pacing": value})
        assert not res[0].successful and "read-only" in res[0].reason, res[0].reason


def test_a_stalled_realtime_plant_slips_sim_time_instead_of_bursting_the_owed_samples(procs, probe) -> None:
    """The plant process stopped for 0.4 s (SIGSTOP: what a host CPU stall does to it) must not publish
    the ~20 owed samples at once when it runs again (the old catch-up: the model stepped them all with
    one held command, /clock jumped that far ahead of the estimator's answers and the controller stopped
    on 'attitude stale', session 9): at most realtime_max_catch_up (2) at once, consecutive stamps, sim
    time slipped and counted. Publish times are the plant's own (DDS source timestamps)."""
    plant = procs.node("heli_model_sim", "plant_node", "-p", "pacing:=realtime", "-p", "diagnostics_period:=0.5")
    pubs: list[tuple[int, int]] = []  # (stamp ns, source timestamp ns) of imu/data_raw

    def on_imu(m: Imu, info: object) -> None:
        with probe.lock:
            pubs.append((stamp_to_ns(m.header.stamp), int(info["source_timestamp"])))

    probe.node.create_subscription(Imu, topics.IMU_RAW, on_imu, RELIABLE_SUB_QOS)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    wait_for(lambda: len(pubs) >= 25, 20, "25 real-time samples")
    plant.signal(signal.SIGSTOP)
    try:
        with probe.lock:
            n0 = len(pubs)
        time.sleep(0.4)  # the injected stall itself (not a wait for a condition)
    finally:
        plant.signal(signal.SIGCONT)
    wait_for(lambda: len(pubs) >= n0 + 25, 20, "25 samples after the stall")
    with probe.lock:
        got = sorted(pubs)
    steps = [b[0] - a[0] for a, b in itertools.pairwise(got)]
    assert all(x == PERIOD_NS for x in steps), f"stamps not consecutive: {[(i, x) for i, x in enumerate(steps) if x != PERIOD_NS]}"
    gaps = [b[1] - a[1] for a, b in itertools.pairwise(got)]
    i = max(range(len(gaps)), key=gaps.__getitem__)  # the stall: the largest publish-time gap
    assert gaps[i] > 300_000_000, f"no stall seen in the publish times (largest gap {gaps[i] * 1e-6:.1f} ms)"
    t1 = got[i + 1][1]
    burst = sum(1 for _, t in got[i + 1:] if t - t1 < 10_000_000)  # samples published within 10 ms after the stall
    assert burst <= 3, f"{burst} samples published within 10 ms after the stall (a catch-up burst)"
    # and the pace after it is the sample period again: the pacing timer re-phased to the new anchor (off by half a
    # period the ticks' rounding alternates 0 and 2 samples, and every second command is late for its sample)
    pairs = sum(1 for g in gaps[i + 1:i + 26] if g < 5_000_000)
    assert pairs <= 6, f"{pairs} of the 25 samples after the stall published < 5 ms after the one before"
    wait_for(lambda: int(plant_diag(diags, probe.lock).get("realtime_slips", 0)) >= 1, 10, "the slip in /diagnostics")
    d = plant_diag(diags, probe.lock)
    assert float(d["realtime_slipped_s"]) >= 0.3 and "samples due at once" in d["last_realtime_slips_reason"], d
    # a new pace (the schedule re-anchored) keeps the plant's slip counts: one schedule, its counters
    assert probe.set_parameters(f"{topics.NAMESPACE}/{topics.PLANT_NODE}", {"realtime_max_catch_up": 3})[0].successful
    n_d = len(diags)
    wait_for(lambda: len(diags) >= n_d + 2, 10, "2 reports after the new pace")
    after = plant_diag(diags, probe.lock)
    assert (after["realtime_slips"], after["realtime_slipped_s"]) == (d["realtime_slips"], d["realtime_slipped_s"]), after


def test_parameters_have_finite_published_ranges_and_live_ones_act(procs, probe) -> None:
    from rcl_interfaces.srv import DescribeParameters

    from heli_model_sim.plant_node import SPECS
    from heli_msgs_py.params import missing_ranges

    assert missing_ranges(SPECS) == []
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    plant = procs.node("heli_model_sim", "plant_node", "-p", "pacing:=realtime", "-p", "diagnostics_period:=2.0")
    fqn = f"{topics.NAMESPACE}/{topics.PLANT_NODE}"
    d = probe.call(DescribeParameters, f"{fqn}/describe_parameters", DescribeParameters.Request(names=["lockstep_timeout", "stall_misses"]))
    fr, ir = d.descriptors[0].floating_point_range[0], d.descriptors[1].integer_range[0]
    assert (fr.from_value, fr.to_value) == (1e-3, 60.0) and (ir.from_value, ir.to_value) == (1, 100000)
    for name, bad in (("lockstep_timeout", 1e308), ("diagnostics_period", 1e308), ("end_time", -1.0), ("stall_misses", 0),
                      ("initial_command", [1e300, 0.0, 0.0, 0.0]), ("initial_rpy", [0.0, 1e9, 0.0])):
        r = probe.set_parameters(fqn, {name: bad})[0]
        assert not r.successful and ("must" in r.reason or "out of range" in r.reason), (name, r.reason)
    # diagnostics_period acts live: 2 s -> 0.1 s gives 10 reports well before 2 s reports could
    wait_for(lambda: len(diags) >= 1, 10, "first report")
    assert probe.set_parameters(fqn, {"diagnostics_period": 0.1})[0].successful
    n, t0 = len(diags), time.monotonic()
    wait_for(lambda: len(diags) >= n + 10, 8, "10 reports at the new period")
    assert time.monotonic() - t0 < 10 * 2.0
    assert probe.set_parameters(fqn, {"lockstep_timeout": 1})[0].successful  # an integer for a double is taken
    # end_time acts live both ways: an end in the past stops sim time, no end lets it run on
    clocks = probe.collect(Clock, topics.CLOCK)
    wait_for(lambda: clocks, 10, "/clock")
    assert probe.set_parameters(fqn, {"end_time": 0.02})[0].successful
    ended = wait_for(lambda: (d := plant_diag(diags, probe.lock)) and "last_ended_reason" in d and d, 10, "end_time reached")
    n_d = len(diags)
    wait_for(lambda: len(diags) >= n_d + 3, 10, "3 more reports")
    assert plant_diag(diags, probe.lock)["samples"] == ended["samples"]  # sim time stopped
    n = len(clocks)
    assert probe.set_parameters(fqn, {"end_time": 0.0})[0].successful
    wait_for(lambda: len(clocks) > n + 10, 10, "/clock running on after end_time 0")
    assert plant.alive()
