"""Gimbal pots on the serial wire (issue 23): interface_node as a real process on a pty fed by the
firmware emulator; '#JOINTS n' after connect, trailing ADC fields, calibrated joint_states stamped
with their Imu sample, faults counted in /diagnostics, and no joint_states without pots."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu, JointState

from harness import wait_for
from heli_interface.trajectory import Trajectory
from heli_msgs_py import topics
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.joints import ADC_MAX
from heli_msgs_py.pot_sim import NOMINAL_TRAVEL_RAD

pytestmark = pytest.mark.node
LSB_RAD = NOMINAL_TRAVEL_RAD / (ADC_MAX + 1)


def _emulator(procs, tmp: Path, *args: str):
    return procs.node("heli_interface", "firmware_emulator", name="emulator",
                      args=["--link", str(tmp / "tty"), "--stats", str(tmp / "stats.json"), "--log-truth", str(tmp / "truth.csv"), *args])


def _interface(procs, tmp: Path, *params: str):
    extra = [x for p in params for x in ("-p", p)]
    return procs.node("heli_interface", "interface_node", "-p", f"serial.port:={tmp / 'tty'}", "-p", "diagnostics_period_s:=0.25",
                      *extra)


def _stamp(m) -> int:
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


def _joints_status(diags: list) -> dict[str, str] | None:
    for arr in reversed(list(diags)):
        for st in arr.status:
            if st.name.endswith(": joints"):
                return {"level": int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level),
                        "message": st.message, **values_of(st)}
    return None


def test_three_pots_calibrated_and_stamped_with_their_imu_sample(procs, probe, tmp_path):
    _emulator(procs, tmp_path, "--no-noise")
    wait_for(lambda: (tmp_path / "tty").exists(), 20, "pty link")
    _interface(procs, tmp_path, "serial.joint_fields:=3")
    js = probe.collect(JointState, topics.JOINT_STATES)
    imus = probe.collect(Imu, topics.IMU_RAW)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    wait_for(lambda: len(js) >= 80, 30, "80 joint_states")
    with probe.lock:
        got = list(js[-60:])
        imu_stamps = {_stamp(m) for m in imus}
    assert all(_stamp(m) in imu_stamps for m in got)  # each stamped with the Imu sample read with it
    assert all(list(m.name) == ["gimbal_pitch", "gimbal_roll", "gimbal_yaw"] for m in got)
    with open(tmp_path / "truth.csv", newline="") as f:
        t = np.array([float(r["t"]) for r in csv.DictReader(f) if r["kind"] == "ok"])
    rpy = Trajectory().rpy(t)  # roll, pitch, yaw
    want = np.stack([rpy[:, 1], rpy[:, 0], rpy[:, 2]], axis=1)  # wire order pitch, roll, yaw
    pos = np.array([list(m.position) for m in got])

    def err(o: int) -> float:
        return float(np.abs(want[o:o + len(pos)] - pos).max()) if o + len(pos) <= len(want) else math.inf

    best = min(range(len(want)), key=err)
    # nominal pots, default calibration, noise off: each angle within the ADC's resolution
    assert err(best) <= 1.0 * LSB_RAD, f"max error {math.degrees(err(best)):.3f} deg"
    assert json.loads((tmp_path / "stats.json").read_text()).get("joint_fields") == 3  # the host sent '#JOINTS 3'
    wait_for(lambda: (_joints_status(diags) or {}).get("level") == 0, 10, "joints status OK")


def test_dropouts_counted_and_never_published_and_no_pots_no_topic(procs, probe, tmp_path):
    _emulator(procs, tmp_path, "--pot-dropout", "0.05", "--seed", "3")
    wait_for(lambda: (tmp_path / "tty").exists(), 20, "pty link")
    _interface(procs, tmp_path, "serial.joint_fields:=2")
    js = probe.collect(JointState, topics.JOINT_STATES)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    wait_for(lambda: len(js) >= 150, 40, "150 joint_states")
    st = wait_for(lambda: (s := _joints_status(diags)) and int(s.get("faults", 0)) > 0 and s, 10, "faults counted")
    assert st["level"] == 1 and "rail" in st["message"]  # WARN naming the fault
    amp = max(Trajectory().amp_rad[:2]) + 2 * LSB_RAD
    with probe.lock:
        got = list(js)
    assert all(set(m.name) <= {"gimbal_pitch", "gimbal_roll"} for m in got)  # yaw absent: 2 fields
    assert all(abs(p) <= amp for m in got for p in m.position)  # no rail reading published as an angle
    assert any(len(m.name) < 2 for m in got)  # a faulty joint is absent in that sample


def test_no_joint_fields_no_topic_no_config_line(procs, probe, tmp_path):
    _emulator(procs, tmp_path)
    wait_for(lambda: (tmp_path / "tty").exists(), 20, "pty link")
    _interface(procs, tmp_path)
    imus = probe.collect(Imu, topics.IMU_RAW)
    wait_for(lambda: len(imus) >= 50, 30, "50 Imu samples")
    names = dict(probe.node.get_topic_names_and_types())
    assert f"{topics.NAMESPACE}/{topics.JOINT_STATES}" not in names
    assert "joint_fields" not in json.loads((tmp_path / "stats.json").read_text())  # no '#JOINTS' line went out
