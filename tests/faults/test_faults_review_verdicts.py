"""Issue 11 item 10 and the review's part of item 9: the review fails, with the reason, a run
cut short of its planned duration (main 5c779a6: PASS on every check for a run cut at 100 of
600 s), any loss the recorder recorded, any non-finite value, any node ERROR in /diagnostics
while samples flowed, an unreadable bag -- and passes the same run without the fault.
Synthetic bags written with bagio (no ROS processes)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from heli_bringup import bagio, review
from heli_bringup import recorder_health as H
from heli_msgs_py.channels import ACTUATOR_CHANNELS

NS = 1_000_000_000
DT = 20_000_000
WALL0 = 1_700_000_000 * NS
Ty = bagio.typestore().types
TYPES = {"/heli/imu/data_raw": "sensor_msgs/msg/Imu", "/heli/actuator_cmd": "sensor_msgs/msg/JointState",
         "/heli/attitude": "geometry_msgs/msg/QuaternionStamped", "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}


def _hdr(st: int):
    return Ty["std_msgs/msg/Header"](stamp=Ty["builtin_interfaces/msg/Time"](sec=st // NS, nanosec=st % NS), frame_id="imu_link")


def _v3(x, y, z):
    return Ty["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _quat(w, x, y, z):
    return Ty["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w))


def _diag(st: int, name: str, level: int, message: str):
    s = Ty["diagnostic_msgs/msg/DiagnosticStatus"](level=level, name=name, message=message, hardware_id=name.split(":")[0], values=[])
    return Ty["diagnostic_msgs/msg/DiagnosticArray"](header=_hdr(st), status=[s])


def write_run(bag, seconds: float, nan_at: float | None = None, errors: tuple = (), planned: float = 0.0,
              lost: int = 0, closed: bool = True, stamp0: int = 0, cmd_until: float | None = None):
    """A run of ``seconds`` s (imu, commands answering each sample 1 ms later, attitude, one
    OK /diagnostics per s), with the recorder's health record. ``errors``: (t, name, message)
    ERROR statuses; ``nan_at``: attitude and command non-finite from that time on; ``stamp0``:
    first stamp (WALL0: a hardware run on the wall clock); ``cmd_until``: commands stop then."""
    bw = bagio.BagWriter(bag, sync=False, reserve_bytes=0)
    for t, ty in TYPES.items():
        bw.add_topic(t, ty, [bagio.QosSpec()])
    z9 = np.zeros(9)
    n = round(seconds * 50) + 1
    for k in range(n):
        st, wall = stamp0 + k * DT, WALL0 + k * DT
        bad = nan_at is not None and k * DT >= nan_at * NS
        imu = Ty["sensor_msgs/msg/Imu"](header=_hdr(st), orientation=_quat(1, 0, 0, 0), orientation_covariance=z9,
                                        angular_velocity=_v3(0, 0, 0), angular_velocity_covariance=z9,
                                        linear_acceleration=_v3(0, 0, 9.81), linear_acceleration_covariance=z9)
        bw.write("/heli/imu/data_raw", wall, bagio.serialize(imu, TYPES["/heli/imu/data_raw"]))
        att = Ty["geometry_msgs/msg/QuaternionStamped"](header=_hdr(st), quaternion=_quat(math.nan if bad else 1.0, 0, 0, 0))
        bw.write("/heli/attitude", wall + 500_000, bagio.serialize(att, TYPES["/heli/attitude"]))
        u = [math.inf if bad else 0.018315, 0.0, 0.0, 0.0]
        cmd = Ty["sensor_msgs/msg/JointState"](header=_hdr(st), name=list(ACTUATOR_CHANNELS), position=np.array(u),
                                               velocity=np.zeros(0), effort=np.zeros(0))
        if cmd_until is None or k * DT < cmd_until * NS:
            bw.write("/heli/actuator_cmd", wall + 1_000_000, bagio.serialize(cmd, TYPES["/heli/actuator_cmd"]))
        if k % 50 == 25:
            bw.write("/diagnostics", wall + 2_000_000, bagio.serialize(_diag(st, "pid: controller", 0, "running"), TYPES["/diagnostics"]))
        for t_err, name, msg in errors:
            if k == round(t_err * 50):
                bw.write("/diagnostics", wall + 3_000_000, bagio.serialize(_diag(st, name, 2, msg), TYPES["/diagnostics"]))
    bw.close()
    h = H.Health(single_writer={"/heli/imu/data_raw"})
    h.planned_duration_s = planned
    h.closed = closed
    th = h.topic("/heli/imu/data_raw", TYPES["/heli/imu/data_raw"])
    th.received = n
    th.seq_lost = lost
    H.Sidecar(bag, size=4096).write(h.as_dict())


def run_review(tmp_path, name="bag", **kw):
    write_run(tmp_path / name, **kw)
    return review.review(tmp_path / name, tmp_path / f"{name}_report", progress=False)


def test_a_clean_run_passes_every_check(tmp_path):
    res = run_review(tmp_path, seconds=20.0, planned=20.0)
    assert all(res["checks"].values()), res["failures"]
    assert res["checks"]["run covers its planned duration"] is True and res["integrity"]["covered_s"] == pytest.approx(20.0)


def test_run_cut_short_fails(tmp_path):
    """Cut at 1/6 of the plan (the issue's 100 of 600 s, scaled down)."""
    res = run_review(tmp_path, seconds=20.0, planned=120.0)
    assert res["checks"]["run covers its planned duration"] is False
    assert res["reasons"]["run covers its planned duration"] == "run cut short: sensor stamps span 20.00 s of the 120 s planned"
    assert not all(res["checks"].values())
    summary = (tmp_path / "bag_report" / "summary.md").read_text()
    assert "verdict: **FAIL**" in summary and "run cut short" in summary
    # the plan can also come from the command line; --check then exits 1
    rc = review.main([str(tmp_path / "bag"), "--out", str(tmp_path / "cli"), "--duration", "600", "--check", "--no-progress"])
    assert rc == 1
    res = json.loads((tmp_path / "cli" / "metrics.json").read_text())
    assert res["reasons"]["run covers its planned duration"].endswith("of the 600 s planned")


def test_recorded_loss_fails(tmp_path):
    res = run_review(tmp_path, seconds=10.0, planned=10.0, lost=416)
    assert res["checks"]["no samples lost before the bag"] is False
    assert res["reasons"]["no samples lost before the bag"] == "recorder: 416 samples lost before the bag: /heli/imu/data_raw 416"


def test_bag_the_recorder_did_not_close_fails(tmp_path):
    res = run_review(tmp_path, seconds=10.0, planned=10.0, closed=False)
    assert res["checks"]["bag closed by the recorder"] is False
    assert "after its last flush are missing" in res["reasons"]["bag closed by the recorder"]


def test_non_finite_values_fail_and_the_review_still_reports(tmp_path):
    res = run_review(tmp_path, seconds=10.0, planned=10.0, nan_at=6.0)
    assert res["checks"]["all values finite"] is False
    assert res["reasons"]["all values finite"] == "non-finite values: /heli/actuator_cmd 201 samples, /heli/attitude 201 samples"
    assert res["loop"]["commands"] == 300  # the finite ones still analysed
    assert (tmp_path / "bag_report" / "summary.md").stat().st_size > 0


def test_node_error_while_samples_flow_fails(tmp_path):
    res = run_review(tmp_path, seconds=10.0, planned=10.0, errors=((4.0, "pid: controller", "attitude stale: output stopped"),))
    assert res["checks"]["no node ERROR in /diagnostics"] is False
    assert res["reasons"]["no node ERROR in /diagnostics"] == "pid: controller: ERROR x1 from 4.0 s: attitude stale: output stopped"


def test_node_error_after_the_last_sample_is_not_a_failure(tmp_path):
    """The plant stops first at the end of a run: the other nodes then truthfully report their
    inputs gone; that is not a fault of the run."""
    write_run(tmp_path / "bag", seconds=10.0, planned=10.0)
    run = review.load(tmp_path / "bag", progress=False)
    run.diagnostics.append((WALL0 + 10 * NS + 300_000_000, [{"name": "cekf: estimator", "hardware_id": "cekf", "level": 2,
                                                             "message": "no samples", "values": {}}]))
    res = review.analyse(run)
    assert res["integrity"]["diagnostics_errors"] == []


def test_hardware_run_end_controller_stopped_first_then_failsafe_passes(tmp_path):
    """launch_rig --hardware stops the controller first at the planned end; the interface samples
    on and latches its fail-safe by design: neither the unanswered tail nor that ERROR fail the run."""
    res = run_review(tmp_path, seconds=12.0, planned=10.0, stamp0=WALL0, cmd_until=10.0,
                     errors=((10.2, "interface: fail-safe", "FAIL-SAFE latched: no valid command for 100 ms"),))
    assert res["integrity"]["clock"] == "wall"
    assert res["loop"]["unanswered_samples"] == 0 and res["loop"]["command_tail_s"] == pytest.approx(2.0, abs=0.03)
    assert all(res["checks"].values()), res["failures"]


def test_hardware_controller_stopping_early_fails(tmp_path):
    res = run_review(tmp_path, seconds=12.0, planned=10.0, stamp0=WALL0, cmd_until=6.0,
                     errors=((6.2, "interface: fail-safe", "FAIL-SAFE latched: no valid command for 100 ms"),))
    assert res["checks"]["controller answered to the end"] is False
    assert res["reasons"]["controller answered to the end"].startswith("last command 6.0 s after the first sample")


def test_sim_controller_stopping_early_fails(tmp_path):
    res = run_review(tmp_path, seconds=10.0, planned=10.0, cmd_until=7.0)
    assert res["checks"]["controller answered to the end"] is False
    assert res["reasons"]["controller answered to the end"].startswith("last command 3.0")


def test_unreadable_bag_refused_in_one_line(tmp_path, capsys):
    """A bag the review cannot read at all is input it cannot use: exit 2, one line, no report
    (the in-process review of launch_rig still reports such a bag as 'bag readable' FAIL)."""
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "bag.mcap").write_bytes(b"\x00" * 100)
    rc = review.main([str(tmp_path / "bag"), "--out", str(tmp_path / "rep"), "--check", "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == "" and not (tmp_path / "rep").exists()
    assert cap.err.splitlines() == [f"review: error: {tmp_path / 'bag' / 'bag.mcap'}: not an MCAP file"]
    res = review.review(tmp_path / "bag", tmp_path / "rep2", progress=False)
    assert res["checks"]["bag readable"] is False and "is not an MCAP file" in res["reasons"]["bag readable"]
