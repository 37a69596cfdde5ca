"""Issue 11 item 9, a stalled recorder: stopped for 1 s (SIGSTOP, SIGCONT) it loses nothing,
because the writers keep 2000 samples (heli_msgs_py.qos) and resend what it missed; with a
writer history too short to cover the stall, every sample lost is counted by the recorder
(DDS sequence numbers), reported as ERROR and fails the review.

The whole graph in lockstep (launch_rig) is the last test; bench/bench_recorder_stall.py
repeats it for the figure."""

from __future__ import annotations

import json
import os
import re
import signal
import time

import pytest
from recorder_probe import IMU, RecorderDiag, child_pid, health, level, stamps, start_recorder, stream

from harness import executable, wait_for
from heli_bringup import review

pytestmark = pytest.mark.node

TOPICS = ["/heli/imu/data_raw", "/heli/attitude", "/heli/actuator_cmd"]
ERROR = 2


def sim_s(log: str) -> float:
    """The latest sim time (s) launch_rig reported ("t = <x> s sim"), -1.0 before the first."""
    found = re.findall(r"t = ([0-9.]+) s sim", log)
    return float(found[-1]) if found else -1.0


def stall(proc, seconds: float) -> float:
    """SIGSTOP the process, keep it stopped ``seconds`` wall s (the fault's length), SIGCONT."""
    t0 = time.monotonic()
    os.kill(proc.popen.pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        os.kill(proc.popen.pid, signal.SIGCONT)
    return time.monotonic() - t0


def _run_stall(procs, probe, bag, n: int, rate: float, stall_s: float, *pub_args: str):
    diag = RecorderDiag(probe)
    rec = start_recorder(procs, bag)
    wait_for(diag.latest, 30.0, "the recorder's first /diagnostics")
    pub = stream(procs, "source", "--n", str(n), "--rate", str(rate), "--topics", "imu_raw,attitude,actuator_cmd", *pub_args)
    wait_for(lambda: diag.counts().get(IMU, 0) >= rate // 2, 60.0, "half a second of samples recorded")
    stopped = stall(rec, stall_s)
    wait_for(lambda: not pub.alive(), 120.0, "the source to finish and see its samples acknowledged", poll=0.1)
    assert "published" in pub.log(), pub.log()
    return diag, rec, stopped


def test_recorder_stalled_one_second_loses_nothing(procs, probe, tmp_path):
    bag = tmp_path / "bag"
    n, rate = 2250, 750.0  # 3 s at 750 samples/s: a lockstep run at 15x real time
    diag, rec, stopped = _run_stall(procs, probe, bag, n, rate, 1.0)
    assert stopped >= 1.0
    assert procs.stop(rec, grace=15.0) == 0, rec.log()
    for t in TOPICS:
        assert stamps(bag, t) == [k * 20_000_000 for k in range(n)], t  # every sample, once, in order
    h = health(bag)
    assert h["lost_total"] == 0 and h["closed"] is True and h["level"] != "ERROR", h
    assert all(level(st) < ERROR for st in diag.statuses())


def test_lost_samples_are_counted_reported_and_fail_the_review(procs, probe, tmp_path):
    """The same stall with a writer history of 10 (the contract before issue 11): samples are
    lost, and the recorder says exactly how many (main 5c779a6: nothing reported, review PASS)."""
    bag = tmp_path / "bag"
    n, rate = 2000, 1000.0
    diag, rec, _ = _run_stall(procs, probe, bag, n, rate, 1.5, "--depth", "10")
    wait_for(lambda: (st := diag.latest()) is not None and level(st) == ERROR, 30.0, "recorder ERROR in /diagnostics")
    st = diag.latest()
    assert "samples lost" in st.message
    assert procs.stop(rec, grace=15.0) == 0, rec.log()
    h = health(bag)
    missing = {t: n - len(stamps(bag, t)) for t in TOPICS}
    assert sum(missing.values()) > 0, "a 1.5 s stall should outrun a 10-sample writer history"
    for t in TOPICS:  # lost = max(sequence gaps, DDS sample-lost events): a lost sample with no later one shows no gap
        assert h["topics"][t]["lost"] == missing[t], (t, h["topics"][t], missing)
        assert missing[t] - 1 <= h["topics"][t]["seq_lost"] <= missing[t], (t, h["topics"][t], missing)
    assert h["lost_total"] == sum(missing.values()) and h["level"] == "ERROR"
    assert "LOST" in rec.log()
    res = review.review(bag, tmp_path / "report", progress=False)
    assert res["checks"]["no samples lost before the bag"] is False
    assert f"{sum(missing.values())} samples lost" in res["reasons"]["no samples lost before the bag"]


@pytest.mark.slow
def test_lockstep_graph_with_stalled_recorder_loses_nothing(procs, tmp_path):
    """The whole graph in lockstep (launch_rig, 60 s scenario): the recorder stopped for 1 s
    once the run is 10 s in; the bag is complete and the review passes every check. At ~29x real
    time (a quiet machine) the stall is 29 s of sim, 1450 samples per topic: the writers resend them
    from their 2000-sample history once a heartbeat tells the recorder what it missed, and one
    comes every 100 ms (heli_msgs_py config/fastdds_profiles.xml heartbeatPeriod; with Fast DDS's 3 s
    about half the runs lost 1-46 samples or the bag's tail: session 8, a293e5f).
    bench/bench_recorder_stall.py repeats it (--stall-sim: the same stall in samples at any speed).
    The stall is timed by launch_rig's progress lines; a run whose watcher matched /clock too late to
    print one at 10-30 s of sim (a whole run is ~2 s) had no fault and is run again (at most 3 runs)."""
    for attempt in range(3):  # the fault needs launch_rig's progress line at 10-30 s of sim (see below)
        out = tmp_path / f"run{attempt}"
        lr = procs.start("launch_rig", [executable("heli_bringup", "launch_rig"), "--duration", "60", "--out", out, "--no-review"])
        pid = wait_for(lambda lr=lr: (sim_s(lr.log()) >= 10.0 and child_pid(lr.popen.pid, "recorder")) or not lr.alive(), 300.0,
                       "launch_rig 10 s into the run", poll=0.02)
        if pid is not True and sim_s(lr.log()) <= 30.0:
            break
        # launch_rig's watcher matched /clock late (its first progress line after 30 s of sim, or none in a
        # run of ~2 s: 2 of ~40 runs here): no fault injected in time, the run says nothing; another run
        wait_for(lambda lr=lr: not lr.alive(), 300.0, "launch_rig to finish", poll=0.2)
    else:
        pytest.fail("3 runs of launch_rig without a progress line at 10-30 s of sim:\n" + lr.log()[-3000:])
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(1.0)  # the fault: the recorder stopped for 1 s
    finally:
        os.kill(pid, signal.SIGCONT)
    wait_for(lambda: not lr.alive(), 300.0, "launch_rig to finish", poll=0.2)
    assert lr.popen.returncode == 0, lr.log()[-4000:]
    bag = out / "bag"
    h = health(bag)
    assert h["lost_total"] == 0 and h["closed"] is True, json.dumps(h)[:2000]
    assert stamps(bag) == [k * 20_000_000 for k in range(3001)]
    res = review.review(bag, out / "report", progress=False)
    assert all(res["checks"].values()), res["failures"]
