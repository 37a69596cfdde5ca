"""Gimbal joint contract, kinematic chain, pot calibration, simulated pots and fault checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_msgs_py import joints, quaternion
from heli_msgs_py.joint_faults import PotMonitor
from heli_msgs_py.pot_sim import PotFaults, PotTruth, SimulatedPots, draw_truths, joint_truth


def test_default_chain_is_zyx_euler() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        r, p, y = rng.uniform(-1.0, 1.0, 3)
        want = quaternion.to_matrix(quaternion.from_euler_zyx(r, p, y))
        got = joints.gimbal_matrix({"gimbal_yaw": y, "gimbal_pitch": p, "gimbal_roll": r})
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_other_chain_round_trips_and_differs() -> None:
    chain = joints.parse_chain("yaw, roll, pitch")
    a = {"yaw": 0.3, "pitch": 0.4, "roll": -0.5}
    r = joints.gimbal_matrix(a, chain)
    back = joints.joint_angles(r, chain)
    for k, v in a.items():
        assert float(back[k]) == pytest.approx(v, abs=1e-12)
    assert not np.allclose(r, joints.gimbal_matrix(a))  # another Euler sequence
    t = joint_truth(quaternion.to_euler_zyx(quaternion.from_matrix(r)), chain)
    assert t["gimbal_roll"] == pytest.approx(-0.5, abs=1e-9)


@pytest.mark.parametrize("bad", ["yaw,pitch", "yaw,pitch,pitch", "a,b,c", "yaw,pitch,roll,yaw"])
def test_bad_chain_refused(bad: str) -> None:
    with pytest.raises(ValueError, match=r"joints\.chain"):
        joints.parse_chain(bad)


def test_mount_applies_after_the_chain_and_roll_offset_is_a_mount_about_x() -> None:
    m = joints.rpy_matrix((0.0, 0.0, 0.05))
    r = joints.board_matrix({"pitch": 0.2, "roll": 0.1}, mount=m)
    np.testing.assert_allclose(r, joints.gimbal_matrix({"pitch": 0.2, "roll": 0.1}) @ m)
    mx = joints.rpy_matrix((0.03, 0.0, 0.0))
    np.testing.assert_allclose(joints.board_matrix({"pitch": 0.2, "roll": 0.1}, mount=mx),
                               joints.gimbal_matrix({"pitch": 0.2, "roll": 0.13}), atol=1e-12)


def test_tilt_error_is_blind_to_yaw() -> None:
    a = joints.gimbal_matrix({"yaw": 0.0, "pitch": 0.1, "roll": 0.0})
    b = joints.gimbal_matrix({"yaw": 1.0, "pitch": 0.1, "roll": 0.0})
    assert float(joints.tilt_error(a, b)) == pytest.approx(0.0, abs=1e-12)
    c = joints.gimbal_matrix({"yaw": 0.0, "pitch": 0.12, "roll": 0.0})
    assert float(joints.tilt_error(a, c)) == pytest.approx(0.02, abs=1e-9)


def test_pot_calibration_maps_counts_and_rails() -> None:
    cal = joints.PotCalibration((0.1, 5.0))
    assert cal.to_rad(511.5) == pytest.approx(0.1)
    assert cal.to_rad(1023) == pytest.approx(0.1 + 2.5)
    assert cal.at_rail(0) and cal.at_rail(1022) and not cal.at_rail(500)
    with pytest.raises(ValueError):
        joints.PotCalibration((1.0,))
    with pytest.raises(ValueError):
        joints.PotCalibration((0.0, math.nan))


def test_config_from_values_only_present_joints() -> None:
    vals = {sp.name: sp.default for sp in joints.specs()}
    cfg = joints.config_from_values(vals, 2)
    assert cfg.present == ("gimbal_pitch", "gimbal_roll")
    got = cfg.to_rad([512, 300])
    assert set(got) == {"gimbal_pitch", "gimbal_roll"}
    with pytest.raises(ValueError):
        joints.config_from_values(vals, 4)


def test_pot_truth_within_its_tolerances_and_seeded() -> None:
    t1, t2 = draw_truths(3), draw_truths(3)
    assert t1 == t2 and t1 != draw_truths(4)
    for tr in t1.values():
        assert abs(tr.gain - 1.0) <= 0.05 and abs(tr.offset_rad) <= math.radians(10.0)
        x = np.linspace(-math.radians(150), math.radians(150), 2001) + tr.offset_rad
        lin = 0.5 + tr.gain * (x - tr.offset_rad) / tr.travel_rad
        inside = (lin >= 0) & (lin <= 1)
        err = np.max(np.abs(tr.fraction(x) - lin)[inside])
        assert 0.5 * tr.linearity < err <= tr.linearity + 1e-12


def test_adc_quantises_like_analogread() -> None:
    p = SimulatedPots({"gimbal_pitch": PotTruth(noise_v=0.0)}, seed=0)
    assert p.read(0.0, {"gimbal_pitch": 0.0}) == [512]  # mid travel: floor(0.5 * 1024)
    assert p.read(0.0, {"gimbal_pitch": math.radians(200)}) == [1023]  # past the travel: the rail
    assert p.read(0.0, {"gimbal_pitch": -math.radians(200)}) == [0]


def test_noise_seeded_and_faults_logged() -> None:
    f = {"gimbal_roll": PotFaults(dropout_prob=0.05, open_from_s=8.0, stuck_from_s=6.0, bursts=((2.0, 3.0),))}
    tr = draw_truths(1)

    def run() -> tuple[list[list[int]], list]:
        p = SimulatedPots(tr, seed=5, faults=f)
        out = [p.read(k * 0.02, {n: 0.1 * math.sin(k * 0.02) for n in tr}) for k in range(500)]
        return out, list(p.fault_log)

    a, la = run()
    b, lb = run()
    assert a == b and la == lb
    kinds = {k for _, n, k in la}
    assert kinds == {"dropout", "open", "stuck", "burst"}
    assert all(row[1] == 0 for row, k in zip(a, range(500), strict=True) if k * 0.02 >= 8.0)


def test_monitor_flags_each_fault_and_passes_clean_motion() -> None:
    cal = joints.PotCalibration((0.0, joints.ADC_MAX * math.radians(300.0) / 1024))
    tr = PotTruth()
    mon = PotMonitor(cal)
    rng = np.random.default_rng(0)
    flagged = []
    for k in range(400):
        ang = 0.3 * math.sin(0.5 * k * 0.02)
        c = int(tr.ideal_counts(ang) + rng.normal(0, 0.2))
        kind = mon.check(c, float(cal.to_rad(c)), joint_rate=0.15 * math.cos(0.5 * k * 0.02))
        flagged.append(kind)
    assert flagged.count(None) == 400
    assert mon.check(0, float(cal.to_rad(0))) == "rail"
    c = int(tr.ideal_counts(0.3 * math.sin(0.5 * 400 * 0.02)))
    assert mon.check(c + 40, float(cal.to_rad(c + 40))) == "jump"
    mon2 = PotMonitor(cal)
    kinds = {mon2.check(c + int(rng.normal(0, 15)), float(cal.to_rad(c + int(rng.normal(0, 15))))) for _ in range(40)}
    assert "noisy" in kinds or "jump" in kinds
    mon3 = PotMonitor(cal)
    kinds = {mon3.check(600, float(cal.to_rad(600)), joint_rate=0.5) for _ in range(30)}
    assert "stuck" in kinds


def test_simulated_joints_report_the_injected_faults_beside_the_detected() -> None:
    """plant_node's pots (SimulatedJoints): pot_sim's fault log counted as injected.<joint>.<kind> in the
    health values (the truth of a simulation, beside the reader's faults.<joint>.<kind>), not kept as a list."""
    from heli_msgs_py.joint_reader import SimulatedJoints, simulated_specs

    values = {s.name: s.default for s in simulated_specs()}
    values.update(joint_fields=3, pot_dropout=0.05)
    sj = SimulatedJoints(values, seed=4, noise_enabled=True, dt=0.02)
    for k in range(1000):
        t = 0.02 * k
        sj.sample(t, (0.2 * math.sin(t), 0.1 * math.cos(0.7 * t), 0.5 * math.sin(0.3 * t)), None)
    _, _, v = sj.health()
    assert not sj.pots.fault_log
    for n in ("gimbal_pitch", "gimbal_roll", "gimbal_yaw"):
        assert 20 < int(v[f"injected.{n}.dropout"]) < 90
        assert v[f"faults.{n}.rail"] == v[f"injected.{n}.dropout"]


def test_simulated_joints_open_pot_for_a_while() -> None:
    """plant_node's pot_open JOINT:FROM:TO: that pot reads a rail for the window, flagged every sample, then mended."""
    from heli_msgs_py.joint_reader import SimulatedJoints, parse_pot_open, simulated_specs

    values = {s.name: s.default for s in simulated_specs()}
    values.update(joint_fields=3, pot_open="gimbal_roll:1:2")
    sj = SimulatedJoints(values, seed=4, noise_enabled=True, dt=0.02)
    present = []
    for k in range(150):
        names, _ = sj.sample(0.02 * k, (0.1, 0.05, 0.2), None)
        present.append("gimbal_roll" in names)
    _, _, v = sj.health()
    assert int(v["injected.gimbal_roll.open"]) == 50 and int(v["faults.gimbal_roll.rail"]) == 50
    assert all(present[:50]) and not any(present[50:100]) and all(present[100:])
    assert parse_pot_open("") is None
    for bad in ("gimbal_roll:2:1", "roll:1:2", "gimbal_roll:1"):
        with pytest.raises(ValueError):
            parse_pot_open(bad)
