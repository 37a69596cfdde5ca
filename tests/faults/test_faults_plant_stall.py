"""Issue 11 item 3 (plant side): commands that stop answering in lockstep. The plant counts the
misses, reports ERROR after ``stall_misses`` in a row (never OK while nothing answers), stops
crawling at one sample per ``lockstep_timeout`` and resumes lockstep when a command answers."""

from __future__ import annotations

import itertools
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import Imu, JointState

from harness import wait_for
from heli_model_sim.model_params import load_model_params
from heli_msgs_py import convert, topics
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.timeutil import stamp_to_ns

pytestmark = pytest.mark.node
HOVER = [load_model_params().hover_collective, 0.0, 0.0, 0.0]


def plant_reports(diags: list, lock) -> list[DiagnosticStatus]:
    with lock:
        return [st for arr in diags for st in arr.status if st.hardware_id == "heli_model_sim/plant_node"]


def test_faults_plant_stall_commands_stop_answering(procs, probe) -> None:
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    pub = probe.publisher(JointState, topics.ACTUATOR_CMD)
    imus: list[int] = []
    echo = {"on": True}

    def answer(m: Imu) -> None:
        st = stamp_to_ns(m.header.stamp)
        with probe.lock:
            imus.append(st)
        if echo["on"]:
            pub.publish(convert.command_msg(st, HOVER))

    probe.node.create_subscription(Imu, topics.IMU_RAW, answer, 10)
    # a 1 s timeout: crawling would give 1 sample/s once the commands stop
    plant = procs.node("heli_model_sim", "plant_node", "-p", "lockstep_timeout:=1.0", "-p", "stall_misses:=3",
                       "-p", "diagnostics_period:=0.2", "-p", "start_subscribers:=1")
    wait_for(lambda: len(imus) > 100, 30, "100 answered samples")
    wait_for(lambda: any(r.level == DiagnosticStatus.OK for r in plant_reports(diags, probe.lock)), 10, "an OK report while answered")

    echo["on"] = False
    n_stop = len(plant_reports(diags, probe.lock))
    err = wait_for(lambda: next((r for r in plant_reports(diags, probe.lock)[n_stop:] if r.level == DiagnosticStatus.ERROR), None),
                   20, "ERROR once the commands stopped")
    n_err = plant_reports(diags, probe.lock).index(err)
    assert "commands stopped answering" in err.message
    assert values_of(err)["stalled"] == "True" and int(values_of(err)["consecutive_misses"]) >= 3
    # no crawl: 100 more samples in far less than the 100 s that 1 s per sample would take
    n0, t0 = len(imus), time.monotonic()
    wait_for(lambda: len(imus) >= n0 + 100, 30, "100 samples while stalled")
    print(f"\nstalled lockstep: 100 samples in {time.monotonic() - t0:.1f} s wall (crawl at the timeout: 100 s)")
    after = plant_reports(diags, probe.lock)
    # from the last answered sample on: nothing OK (the period that still had answers may be)
    assert all(r.level != DiagnosticStatus.OK for r in after[n_stop + 1 :]), [(r.level, r.message) for r in after[n_stop:]]
    assert all(r.level == DiagnosticStatus.ERROR for r in after[n_err:])

    echo["on"] = True
    n_on = len(plant_reports(diags, probe.lock))

    def recovered() -> DiagnosticStatus | None:
        for r in plant_reports(diags, probe.lock)[n_on:]:
            v = values_of(r)
            if r.level == DiagnosticStatus.OK and v["stalled"] == "False" and int(v["recoveries"]) == 1:
                return r
        return None

    ok = wait_for(recovered, 20, "OK again once commands answer")
    v = values_of(ok)
    assert int(v["stalls"]) == 1 and int(v["consecutive_misses"]) == 0
    with probe.lock:
        stamps = list(imus)
    assert all(b - a == 20_000_000 for a, b in itertools.pairwise(stamps))  # one sample per period, no gap
    assert plant.alive()
