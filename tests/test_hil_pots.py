"""Firmware in the loop's gimbal pots (issue 23): hil's ADC inputs are heli_msgs_py.pot_sim's wiper
voltages (the plant's pots and seeded errors), converted by the firmware in simavr as an ATmega2560
does, so the firmware's ADC fields equal pot_sim's counts and the calibration `calibrate joints
--simulate SEED --pot-errors` writes reads them within 0.1 deg of the gimbal's angles. No ROS."""

from __future__ import annotations

import math

import numpy as np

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
