"""Issue 21 items 5-7: the review survives its own I/O errors, counts node ERRORs to the planned
end of the run, and fails the profile's steps that were not flown (main a205a20: an ENOSPC
traceback writing the PNGs; PASS "no node ERROR" over a run whose link loss ended the samples
before its FAIL-SAFE ERRORs; PASS "every step" with 6 of fig. 4.13's 9 steps missing).

Synthetic bags written with bagio here (no ROS processes); the real graph runs are in
test_faults_review_real_runs.py."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from faults.test_faults_review_verdicts import NS, TYPES, WALL0, Ty, _diag, _hdr, _quat, _v3, write_run

from heli_bringup import bagio, review
from heli_bringup import recorder_health as H
from heli_controller.profiles import FIG_4_13
from heli_msgs_py.channels import ACTUATOR_CHANNELS, AXES

DT = 20_000_000
PID_STATE = "/heli/pid_state"


# ----------------------------------------------------------------------------- 5: I/O errors


def full_disk_report(tmp_path) -> tuple:
    """A report folder whose every output is /dev/full (each write fails with ENOSPC, as on a
    full disk), and the bag to review."""
    bag = tmp_path / "bag"
    write_run(bag, seconds=10.0, planned=10.0)
    out = tmp_path / "report"
    out.mkdir()
    names = ["metrics.json", "summary.md", "fig_4_16_commands.png", "fig_4_3_to_4_5_estimators.png", "latency.png"]
    for n in names:
        (out / n).symlink_to("/dev/full")
    return bag, out, names


def test_review_cli_on_a_full_disk_prints_verdict_and_unwritten_files_exit_1(tmp_path, capsys):
    bag, out, names = full_disk_report(tmp_path)
    rc = review.main([str(bag), "--out", str(out), "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 1
    assert "Traceback" not in cap.out + cap.err
    lines = cap.out.splitlines()
    assert "[review] PASS  no node ERROR in /diagnostics" in lines
    assert any(x.startswith("[review] PASS: ") and "checks passed" in x for x in lines), lines
    unwritten = [x for x in lines if x.startswith("[review] NOT WRITTEN  ")]
    assert sorted(x.split()[3].rstrip(":") for x in unwritten) == sorted(names), unwritten
    assert all("disk full (ENOSPC: No space left on device)" in x for x in unwritten), unwritten
    assert "report incomplete" in cap.err and "[review] report:" not in cap.out


def test_review_api_on_a_full_disk_returns_the_verdict(tmp_path):
    bag, out, names = full_disk_report(tmp_path)
    res = review.review(bag, out, progress=False)
    assert all(res["checks"].values()), res["failures"]
    assert sorted(res["unwritten"]) == sorted(names)
    assert "latency.png" not in res["figures"]


def test_review_into_an_unwritable_folder(tmp_path, capsys):
    bag = tmp_path / "bag"
    write_run(bag, seconds=5.0, planned=5.0)
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc = review.main([str(bag), "--out", str(blocker / "report"), "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 1 and "Traceback" not in cap.out + cap.err
    assert any(x.startswith("[review] NOT WRITTEN  ") and str(blocker / "report") in x for x in cap.out.splitlines()), cap.out


# ----------------------------------------------------------------------------- 6: ERRORs to the planned end


def _error_after_last_sample(run: review.Run, after_s: float, name: str, message: str) -> None:
    last = max(run.series["/heli/imu/data_raw"].log)
    run.diagnostics.append((last + round(after_s * NS), [{"name": name, "hardware_id": name.split(":")[0], "level": 2,
                                                          "message": message, "values": {}}]))


def test_hardware_link_loss_failsafe_errors_after_the_last_sample_fail(tmp_path):
    """Hardware, planned 12 s: the link dies at 5 s, samples and commands end there, the
    interface latches FAIL-SAFE 0.2 s later: the ERROR is inside the planned run."""
    write_run(tmp_path / "bag", seconds=5.0, planned=12.0, stamp0=WALL0)
    run = review.load(tmp_path / "bag", progress=False)
    _error_after_last_sample(run, 0.2, "interface: fail-safe", "FAIL-SAFE latched: serial port vanished")
    res = review.analyse(run)
    ok, why = review.checks(res, 1.0, 2.0)
    assert ok["no node ERROR in /diagnostics"] is False
    assert why["no node ERROR in /diagnostics"].startswith("interface: fail-safe: ERROR x1 from 5.2 s: FAIL-SAFE latched")
    assert res["integrity"]["error_window"]["basis"] == "planned end (the controller stopped before it)"
    assert res["integrity"]["error_window"]["end_s"] == pytest.approx(12.0)


def test_sim_run_cut_short_errors_after_the_last_sample_fail(tmp_path):
    write_run(tmp_path / "bag", seconds=6.0, planned=10.0)
    run = review.load(tmp_path / "bag", progress=False)
    _error_after_last_sample(run, 0.3, "cekf: estimator", "no samples for 0.3 s")
    res = review.analyse(run)
    ok, why = review.checks(res, 1.0, 2.0)
    assert ok["no node ERROR in /diagnostics"] is False and "cekf: estimator: ERROR x1" in why["no node ERROR in /diagnostics"]
    assert res["integrity"]["error_window"]["end_s"] is None


def test_errors_after_the_planned_end_are_listed_as_expected_with_their_time(tmp_path):
    """launch_rig --hardware's designed end: controller stopped at the planned end, FAIL-SAFE
    latched 0.2 s later; the run passes and the ERROR is listed as expected."""
    bag = tmp_path / "bag"
    write_run(bag, seconds=12.0, planned=10.0, stamp0=WALL0, cmd_until=10.0,
              errors=((10.2, "interface: fail-safe", "FAIL-SAFE latched: no valid command for 100 ms"),))
    res = review.review(bag, tmp_path / "rep", progress=False)
    assert all(res["checks"].values()), res["failures"]
    [after] = res["integrity"]["errors_after_end"]
    assert after["name"] == "interface: fail-safe" and after["after_end_s"] == pytest.approx(0.2, abs=0.03)
    lines = review.verdict_lines(res)
    [note] = [x for x in lines if x.startswith("[review] NOTE  ")]
    assert "after the planned end, expected" in note and "interface: fail-safe: ERROR x1 from 0.2" in note, note
    assert "note: after the planned end, expected" in (tmp_path / "rep" / "summary.md").read_text()


def test_no_planned_duration_falls_back_to_the_last_sample_flagged(tmp_path):
    write_run(tmp_path / "bag", seconds=6.0, planned=0.0)
    run = review.load(tmp_path / "bag", progress=False)
    _error_after_last_sample(run, 0.3, "cekf: estimator", "no samples")
    res = review.analyse(run)
    res["checks"], res["reasons"] = review.checks(res, 1.0, 2.0)
    assert res["checks"]["no node ERROR in /diagnostics"] is True
    assert res["integrity"]["error_window"]["basis"] == "last sample (no planned duration in the bag)"
    ns = review.notes(res)
    assert any(n.startswith("no planned duration in the bag") for n in ns), ns
    assert any("after the last sample, not checked: cekf: estimator: ERROR x1" in n for n in ns), ns


# ----------------------------------------------------------------------------- 7: steps not flown


def write_profile_run(bag, seconds: float, planned: float, profile: str = "fig_4_13") -> None:
    """A simulation run on fig. 4.13's references, tracked perfectly (measurement = reference):
    imu, pid_state, commands, attitude, one pid /diagnostics per s naming the profile."""
    bw = bagio.BagWriter(bag, sync=False, reserve_bytes=0)
    types = {**TYPES, PID_STATE: "sensor_msgs/msg/JointState"}
    for t, ty in types.items():
        bw.add_topic(t, ty, [bagio.QosSpec()])
    z9 = np.zeros(9)
    names = [f"{a}.{q}" for a in AXES for q in ("reference", "measurement")]
    n = round(seconds * 50) + 1
    for k in range(n):
        st, wall = k * DT, WALL0 + k * DT
        imu = Ty["sensor_msgs/msg/Imu"](header=_hdr(st), orientation=_quat(1, 0, 0, 0), orientation_covariance=z9,
                                        angular_velocity=_v3(0, 0, 0), angular_velocity_covariance=z9,
                                        linear_acceleration=_v3(0, 0, 9.81), linear_acceleration_covariance=z9)
        bw.write("/heli/imu/data_raw", wall, bagio.serialize(imu, types["/heli/imu/data_raw"]))
        att = Ty["geometry_msgs/msg/QuaternionStamped"](header=_hdr(st), quaternion=_quat(1.0, 0, 0, 0))
        bw.write("/heli/attitude", wall + 500_000, bagio.serialize(att, types["/heli/attitude"]))
        cmd = Ty["sensor_msgs/msg/JointState"](header=_hdr(st), name=list(ACTUATOR_CHANNELS), position=np.array([0.018315, 0, 0, 0.0]),
                                               velocity=np.zeros(0), effort=np.zeros(0))
        bw.write("/heli/actuator_cmd", wall + 1_000_000, bagio.serialize(cmd, types["/heli/actuator_cmd"]))
        ref = FIG_4_13.at(k * 0.02)
        pos = np.array([v for r in ref for v in (r, r)])
        ps = Ty["sensor_msgs/msg/JointState"](header=_hdr(st), name=names, position=pos, velocity=np.zeros(0), effort=np.zeros(0))
        bw.write(PID_STATE, wall + 1_100_000, bagio.serialize(ps, types[PID_STATE]))
        if k % 50 == 25:
            d = _diag(st, "pid: controller", 0, "running")
            d.status[0].values = [Ty["diagnostic_msgs/msg/KeyValue"](key="profile", value=profile)]
            bw.write("/diagnostics", wall + 2_000_000, bagio.serialize(d, types["/diagnostics"]))
    bw.close()
    h = H.Health(single_writer={"/heli/imu/data_raw"})
    h.planned_duration_s = planned
    h.closed = True
    H.Sidecar(bag, size=4096).write(h.as_dict())


ESS = "every step: abs(e_ss) < 1.0 deg"


def test_steps_of_the_profile_not_flown_fail_and_are_named(tmp_path):
    """fig. 4.13 planned for 60 s, the run ends at 35 s: 3 of its 9 steps flown (yaw at 10,
    pitch at 20, roll at 30 s), the other 6 named."""
    write_profile_run(tmp_path / "bag", seconds=35.0, planned=60.0)
    res = review.review(tmp_path / "bag", tmp_path / "rep", progress=False)
    assert res["checks"][ESS] is False
    why = res["reasons"][ESS]
    assert why.startswith("6 of fig_4_13's 9 planned steps not flown: "), why
    for axis, t in (("roll", 40), ("roll", 54), ("pitch", 40), ("pitch", 51), ("yaw", 40), ("yaw", 48)):
        assert f"{axis} at {t} s" in why, why
    for axis, t in (("yaw", 10), ("pitch", 20), ("roll", 30)):
        assert f"{axis} at {t} s" not in why, why
    assert len(res["profile_steps"]["planned"]) == 9
    assert json.loads((tmp_path / "rep" / "metrics.json").read_text())["profile_steps"]["missing"][0]["why"] == "not flown"


def test_a_step_cut_before_its_steady_state_is_named_cut_short(tmp_path):
    write_profile_run(tmp_path / "bag", seconds=30.5, planned=60.0)
    res = review.review(tmp_path / "bag", tmp_path / "rep", progress=False)
    assert "roll at 30 s (cut short)" in res["reasons"][ESS]


def test_the_whole_profile_flown_passes(tmp_path):
    write_profile_run(tmp_path / "bag", seconds=60.0, planned=60.0)
    res = review.review(tmp_path / "bag", tmp_path / "rep", progress=False)
    assert res["checks"][ESS] is True and res["profile_steps"]["missing"] == []
    assert len([s for s in res["steps"] if s["index"] >= 1]) == 9


def test_a_short_planned_run_plans_only_its_steps(tmp_path):
    """--duration 25 on fig. 4.13: only yaw at 10 and pitch at 20 s are planned."""
    write_profile_run(tmp_path / "bag", seconds=25.0, planned=25.0)
    res = review.review(tmp_path / "bag", tmp_path / "rep", progress=False)
    assert res["checks"][ESS] is True
    assert [(p["axis"], p["t"]) for p in res["profile_steps"]["planned"]] == [("pitch", 20.0), ("yaw", 10.0)]
    assert math.isclose(res["profile_steps"]["horizon_s"], 25.0)
