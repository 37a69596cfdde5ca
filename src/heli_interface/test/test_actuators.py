"""U -> servo angle / pulse, ESC arming, clamping (no ROS); the servo travel from heli_msgs_py.actuator_limits."""

import itertools
import math

import numpy as np
import pytest

from heli_interface import actuators as act
from heli_msgs_py import actuator_limits
from heli_msgs_py.channels import ACTUATOR_CHANNELS

LIM = actuator_limits.load()
SOURCES = {"collective_servo": "collective", "lateral_servo": "lateral", "longitudinal_servo": "longitudinal", "tail_servo": "pedal"}


def mapper(**over):
    servos = {c: act.ServoConfig(source=SOURCES[c], pca9685_channel=i) for i, c in enumerate(act.SERVO_CHANNELS)}
    servos.update(over)
    return act.ActuatorMapper(servos, act.EscConfig(arm_s=0.1, ramp_per_s=1.0, run_throttle=0.6, pca9685_channel=7))


def test_mapping_centre_gain_and_clamp():
    m = mapper(tail_servo=act.ServoConfig(source="pedal", centre_deg=80.0, gain_deg=-20.0, min_deg=60.0, max_deg=120.0, pca9685_channel=3))
    out = m.map([0.1, -0.5, 2.0, 0.5], throttle=0.25)
    assert out.angle_deg["collective_servo"] == pytest.approx(94.0)
    assert out.angle_deg["lateral_servo"] == pytest.approx(70.0)
    assert out.angle_deg["longitudinal_servo"] == 130.0  # 90 + 80 clamped to max
    assert out.angle_deg["tail_servo"] == pytest.approx(70.0)  # reversed gain
    assert out.clamped == ("longitudinal_servo",)
    assert out.pulse_us["collective_servo"] == pytest.approx(1000 + 94 / 180 * 1000)
    assert out.percent["lateral_servo"] == pytest.approx(100 * 70 / 180)
    assert out.pulse_us["esc"] == pytest.approx(1250.0)
    assert out.percent["esc"] == pytest.approx(25.0)
    assert m.pca9685_pulses(out)[7] == pytest.approx(1250.0)


def test_neutral_is_centre_and_idle():
    m = mapper()
    n = m.neutral()
    assert all(a == 90.0 for a in n.angle_deg.values())
    assert n.throttle == 0.0 and n.pulse_us["esc"] == 1000.0


def test_non_finite_or_wrong_size_rejected():
    m = mapper()
    with pytest.raises(ValueError):
        m.map([0, math.nan, 0, 0], 0.0)
    with pytest.raises(ValueError):
        m.map([0, 0, 0], 0.0)


def test_config_errors_have_reasons():
    with pytest.raises(act.ConfigError, match="source"):
        mapper(tail_servo=act.ServoConfig(source="throttle", pca9685_channel=3))
    with pytest.raises(act.ConfigError, match="min_deg"):
        mapper(tail_servo=act.ServoConfig(source="pedal", min_deg=100.0, pca9685_channel=3))
    with pytest.raises(act.ConfigError, match="distinct"):
        mapper(tail_servo=act.ServoConfig(source="pedal", pca9685_channel=0))
    m = act.from_params({"esc.run_throttle": 0.3, "tail_servo.pulse_max_us": 2100.0}, LIM)
    assert m.esc.run_throttle == 0.3 and m.servos["tail_servo"].pulse_max_us == 2100.0
    with pytest.raises(act.ConfigError, match="actuator_limits"):
        act.from_params({"tail_servo.gain_deg": 10.0}, LIM)  # the travel is not a parameter
    renamed = {c: {**vars(t), "servo": "rudder_servo" if c == "pedal" else t.servo} for c, t in LIM.travel.items()}
    bad = actuator_limits.from_mapping(renamed)
    with pytest.raises(act.ConfigError, match="rudder_servo"):
        act.from_params({}, bad)


def test_servo_travel_is_the_actuator_limits_of_the_plant():
    """One source: the interface clamps exactly where heli_msgs_py.actuator_limits saturates U."""
    m = act.from_params({}, LIM)
    by_input = {s.source: name for name, s in m.servos.items()}
    assert sorted(by_input) == sorted(ACTUATOR_CHANNELS)
    rng = np.random.default_rng(1)
    for u in rng.uniform(-3.0, 3.0, size=(200, 4)):
        out = m.map(u, 0.0)
        u_sat, hit = LIM.saturate(u)
        for i, ch in enumerate(ACTUATOR_CHANNELS):
            servo = by_input[ch]
            t = LIM.travel[ch]
            assert t.servo == servo
            assert out.angle_deg[servo] == pytest.approx(t.angle_deg(u[i]))
            assert out.angle_deg[servo] == pytest.approx(t.centre_deg + t.gain_deg * u_sat[i])  # saturated U, same angle
            assert (servo in out.clamped) == (ch in hit)


def test_esc_arming_holds_idle_then_ramps_and_disarms_on_failsafe():
    esc = act.EscArming(act.EscConfig(arm_s=0.1, ramp_per_s=1.0, run_throttle=0.6))
    dt = 0.02
    seq = [esc.update(dt, True) for _ in range(50)]
    n_idle = sum(1 for x in seq if x == 0.0)
    assert n_idle == 5  # 0.1 s of idle pulse (5 samples) before the ramp
    steps = [b - a for a, b in itertools.pairwise(seq) if b > a]
    assert max(steps) <= 1.0 * dt + 1e-12  # ramp rate respected
    assert seq[-1] == 0.6 and esc.state == "running"
    assert esc.update(dt, False) == 0.0 and esc.state == "disarmed"
    assert esc.update(dt, True) == 0.0 and esc.state == "arming"  # re-arms from scratch
