"""The review's score vs the gimbal joint sensors (issue 23) on a synthetic run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_bringup import joint_reference as JR
from heli_bringup.review import Run, Series, notes
from heli_msgs_py import topics as T
from heli_msgs_py.quaternion import from_euler_zyx


def _run(names: list[str], est_pitch_err_deg: float, aiding: bool = False, truth: bool = True) -> Run:
    run = Run(bag=None)  # type: ignore[arg-type]
    n = 200
    t = np.arange(n) * 20_000_000
    roll, pitch, yaw = 0.2 * np.sin(0.05 * np.arange(n)), 0.1 * np.cos(0.03 * np.arange(n)), 0.3 * np.sin(0.01 * np.arange(n))
    ang = {"gimbal_roll": roll, "gimbal_pitch": pitch, "gimbal_yaw": yaw}
    js = Series(names=names)
    for k in range(n):
        js.stamp.append(int(t[k]))
        js.log.append(int(t[k]))
        js.values.append([float(ang[m][k]) for m in names])
    run.series[T.absolute(T.JOINT_STATES)] = js
    q_est = from_euler_zyx(roll, pitch + math.radians(est_pitch_err_deg), yaw)
    att = Series(stamp=[int(x) for x in t], log=[int(x) for x in t], values=q_est.tolist())
    run.series[T.absolute(T.ATTITUDE)] = att
    if truth:
        q_gt = from_euler_zyx(roll + math.radians(0.1), pitch, yaw)  # the sensors are 0.1 deg off in roll
        run.series[T.absolute(T.GROUND_TRUTH)] = Series(stamp=[int(x) for x in t], log=[int(x) for x in t], values=q_gt.tolist())
    vals = {"joints.chain": "yaw,pitch,roll", "joints.mount_rpy": "0,0,0", "joints.pitch.accuracy_deg": "0.07"}
    if aiding:
        vals["estimator.joint_aiding"] = "True"
    run.diagnostics.append((0, [{"name": "interface: joints", "hardware_id": "x", "level": 0, "message": "", "values": vals}]))
    return run


def test_full_attitude_score_and_sensors_vs_truth() -> None:
    vs = JR.score(_run(["gimbal_pitch", "gimbal_roll", "gimbal_yaw"], 0.5))
    assert vs is not None and vs["mode"] == "attitude" and vs["independent"]
    e = vs["estimator"]
    assert e["pitch"]["rms"] == pytest.approx(0.5, abs=1e-3) and e["roll"]["rms"] < 0.05 and e["angle"]["n"] == 200
    assert vs["sensors_vs_truth"]["roll"]["rms"] == pytest.approx(0.1, abs=1e-3)
    assert vs["sensor_accuracy_deg"] == {"pitch": 0.07}
    assert JR.note(vs) is None
    md = "\n".join(JR.summary_lines(vs))
    assert "estimator vs gimbal sensors" in md and "gimbal sensors vs ground truth" in md and "pitch 0.070 deg" in md


def test_tilt_only_without_yaw_and_not_independent_with_aiding() -> None:
    vs = JR.score(_run(["gimbal_pitch", "gimbal_roll"], 1.0, aiding=True, truth=False))
    assert vs is not None and vs["mode"].startswith("tilt only")
    assert "yaw" not in vs["estimator"] and "angle" not in vs["estimator"]
    assert vs["estimator"]["tilt"]["rms"] == pytest.approx(1.0, abs=0.02)
    assert not vs["independent"] and "sensors_vs_truth" not in vs
    note = JR.note(vs)
    assert note and "not independent" in note and "tilt" in note


def test_no_joint_states_no_section() -> None:
    run = Run(bag=None)  # type: ignore[arg-type]
    assert JR.score(run) is None and JR.summary_lines(None) == []
    res = {"vs_joints": None, "integrity": {}, "samples": 0}
    assert notes(res) == []
