"""Firmware in the loop's gimbal pots (issue 23): hil's ADC inputs are heli_msgs_py.pot_sim's wiper
voltages (the plant's pots and seeded errors), converted by the firmware in simavr as an ATmega2560
does, so the firmware's ADC fields equal pot_sim's counts and the calibration `calibrate joints
--simulate SEED --pot-errors` writes reads them within 0.1 deg of the gimbal's angles (+ half a count).
The first test drives HilCore without ROS; the second runs hil_node and interface_node."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_interface import actuators as act
from heli_interface.joint_calibration import Sweep, calibrate_joints
from heli_interface.protocol import LineFramer, parse_sample_fields
from heli_model_sim.avr_board import AvrBoard, default_elf
from heli_model_sim.hil import HilCore
from heli_model_sim.model import HeliModel
from heli_model_sim.model_params import default_sensor_file, load_model_params
from heli_model_sim.plant import PlantCore
from heli_msgs_py import actuator_limits
from heli_msgs_py.joints import ADC_JOINTS, ADC_VREF
from heli_msgs_py.pot_sim import NOMINAL_TRAVEL_RAD, SimulatedPots, counts_of, draw_truths
from heli_msgs_py.pot_sweep import simulate_sweep
from heli_msgs_py.sen10724_sim import SimulatedSen10724, load_sensor_config

RPY = (0.2, -0.15, 0.3)  # FLU roll, pitch, yaw the gimbal is held at (the rotor stays off)
SEED = 4


def _adc_fields(seconds: float) -> list[tuple[int, ...]]:
    assert default_elf().is_file(), "firmware not built (bash scripts/setup.sh)"
    limits = actuator_limits.load()
    plant = PlantCore(HeliModel(load_model_params(), dt=0.002), limits, 0.002, RPY, 0.0, (0.0, 0.0, 0.0, 0.0))
    board_cal, noise = load_sensor_config(default_sensor_file())
    sensor = SimulatedSen10724(board_cal, noise, seed=0, noise_enabled=False)
    pots = SimulatedPots(draw_truths(SEED), seed=SEED, noise_enabled=False)
    out = []
    with AvrBoard() as board:
        core = HilCore(board, plant, sensor, act.from_params({}, limits), 16_000, 0.4, 2.0, pots)
        framer = LineFramer(192)
        for k in range(round(seconds / 0.001)):
            if k == 100:  # after the boot (as interface_node, on its first sample)
                core.uart_in(b"#JOINTS 3\n")
            for ln in framer.feed(core.step()):
                if not ln.startswith(b"#"):
                    _, adc = parse_sample_fields(ln, 3)
                    if len(adc) == 3:
                        out.append(adc)
    return out


def test_hil_adc_fields_are_the_plants_pots_through_the_atmega_adc():
    fields = _adc_fields(0.5)
    assert len(fields) >= 15
    truths = draw_truths(SEED)
    angle = {"gimbal_roll": RPY[0], "gimbal_pitch": RPY[1], "gimbal_yaw": RPY[2]}
    want = tuple(counts_of(ADC_VREF * float(np.clip(truths[n].fraction(angle[n]), 0, 1))) for n in ADC_JOINTS)
    assert all(f == want for f in fields[-10:]), (fields[-10:], want)  # exact: noise off, one ADC model
    # the calibration a user writes with `calibrate joints --simulate SEED --pot-errors` reads them
    sw = simulate_sweep(truths, np.eye(3), seed=SEED)
    cal = calibrate_joints(Sweep(sw.t, sw.gyro, sw.accel, sw.mag, sw.adc), field_heading_rad=sw.field_heading_rad)
    half_count = 0.5 * math.degrees(NOMINAL_TRAVEL_RAD) / 1024  # deg: a noise-free reading vs the mean one
    for n, c in zip(ADC_JOINTS, fields[-1], strict=True):
        goal = 0.1 if n != "gimbal_yaw" else 0.5  # deg: the calibration's goals (bench_joints)
        got = math.degrees(float(cal.pots[n].to_rad(c)))
        assert abs(got - math.degrees(angle[n])) < goal + half_count, (n, got, math.degrees(angle[n]))


@pytest.mark.node
def test_hil_node_seeded_pots_read_by_interface_with_the_simulated_calibration(procs, probe, tmp_path):
    """Real processes: hil_node (firmware in simavr, pot_errors:=true seed 2) and interface_node
    (serial.joint_fields:=3, the board truth's IMU calibration, the joints.* file of `calibrate joints
    --simulate 2 --pot-errors`), noise off: joint_states within 0.1 deg + half a count of hil's ground truth
    for the same stamp (the gimbal held at initial_rpy: no controller, the rotor stays off)."""
    from geometry_msgs.msg import QuaternionStamped
    from sensor_msgs.msg import JointState

    from harness import wait_for
    from heli_bringup.launcher import hil_calibration
    from heli_interface.calibrate import main as calibrate_main
    from heli_msgs_py import topics
    from heli_msgs_py.quaternion import to_euler_zyx

    assert calibrate_main(["joints", "--simulate", "2", "--pot-errors", "-o", str(tmp_path / "joints.yaml")]) == 0
    cal = hil_calibration(tmp_path / "board.yaml")
    tty = tmp_path / "tty"
    rpy = "[0.2, -0.15, 0.3]"
    hil = procs.node("heli_model_sim", "hil_node", "-p", f"link:={tty}", "-p", "pot_errors:=true", "-p", "seed:=2",
                     "-p", f"initial_rpy:={rpy}", "-p", f"calibration_file:={cal}", "-p", "rt_priority:=0",
                     "-p", "noise_enabled:=false")  # a reading is then within half a count of the calibrated mean
    wait_for(lambda: tty.exists() or not hil.alive(), 30, "hil_node's pty")
    procs.node("heli_interface", "interface_node", "--params-file", str(tmp_path / "joints.yaml"), "-p", f"serial.port:={tty}",
               "-p", "serial.joint_fields:=3", "-p", f"calibration_file:={cal}")
    js = probe.collect(JointState, topics.JOINT_STATES)
    gt = probe.collect(QuaternionStamped, topics.GROUND_TRUTH)
    wait_for(lambda: len(js) >= 60 and len(gt) >= 60, 60, "60 joint_states and ground truth")

    def stamp(m) -> int:
        return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec

    with probe.lock:
        truth = {stamp(m): m.quaternion for m in gt}
        got = [m for m in js if len(m.name) == 3][-40:]
    half_count = 0.5 * math.degrees(NOMINAL_TRAVEL_RAD) / 1024
    n = 0
    for m in got:
        q = truth.get(stamp(m))
        if q is None:
            continue
        r, p, y = np.degrees(to_euler_zyx(np.array([q.w, q.x, q.y, q.z])))
        want = {"gimbal_roll": r, "gimbal_pitch": p, "gimbal_yaw": y}
        for name, pos in zip(m.name, m.position, strict=True):
            goal = 0.5 if name == "gimbal_yaw" else 0.1  # the calibration's goals (bench_joints)
            assert abs(math.degrees(pos) - want[name]) < goal + half_count, (name, math.degrees(pos), want[name])
        n += 1
    assert n >= 20
