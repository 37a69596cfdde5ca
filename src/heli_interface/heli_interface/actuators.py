"""Actuator mapping: model inputs U -> servo angles / ESC throttle -> pulse widths.

Five output channels (thesis 3.4, annex I): four servos (collective pitch, lateral and
longitudinal cyclic, tail-rotor pitch) and the ESC of the main motor.

The servo travel (which model input moves which servo, centre, gain, end stops) is NOT
configured here: it comes from :mod:`heli_msgs_py.actuator_limits`
(share/heli_msgs_py/config/actuator_limits.yaml), the one source of the actuators' physical
limits for interface_node and plant_node (DESIGN.md). This module adds the electrical side
(pulse widths, PCA9685 channels) and the ESC.

Servo channel ``c`` driven by model input ``U_src`` (one of ACTUATOR_CHANNELS)::

    angle = clamp(centre_deg + gain_deg * U_src, min_deg, max_deg)      # deg, 0..180
    pulse = pulse_min_us + angle / 180 * (pulse_max_us - pulse_min_us)  # us
    percent = 100 * angle / 180                                          # wire field

ESC: throttle in [0, 1] from the arming sequence (not from U: the Belt CPX keeps the
rotor speed constant and U_col is blade pitch), ``pulse = pulse_min + throttle *
(pulse_max - pulse_min)``, wire percent = 100 * throttle.

Arming (:class:`EscArming`): disarmed -> (outputs enabled) hold idle for ``arm_s``
(ESCs arm on a steady minimum pulse) -> ramp to ``run_throttle`` at ``ramp_per_s``
-> running. Disabling the outputs (fail-safe) drops straight to idle and disarms, so
every restart goes through the hold and the ramp again.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from heli_msgs_py.actuator_limits import ActuatorLimits
from heli_msgs_py.channels import ACTUATOR_CHANNELS

SERVO_CHANNELS: tuple[str, ...] = ("collective_servo", "lateral_servo", "longitudinal_servo", "tail_servo")
ESC_CHANNEL = "esc"
OUTPUT_CHANNELS: tuple[str, ...] = (ESC_CHANNEL, *SERVO_CHANNELS)
# Annex I order (sinalmotor[0] = DC motor ... [4] = tail servo); table 3.2 read byte 0 first.
DEFAULT_WIRE_ORDER: tuple[str, ...] = ("esc", "collective_servo", "lateral_servo", "longitudinal_servo", "tail_servo")
SERVO_RANGE_DEG = 180.0
PULSE_RANGE_US = (400.0, 2600.0)  # widest RC servo / ESC pulse, us (standard 1000..2000, extended 500..2500)


class ConfigError(ValueError):
    """Bad actuator configuration."""


@dataclass(frozen=True)
class ServoConfig:
    """One servo channel (degrees of horn angle, Arduino Servo.write convention 0..180)."""

    source: str
    centre_deg: float = 90.0
    gain_deg: float = 40.0  # deg per unit of U_source (sign = direction)
    min_deg: float = 50.0
    max_deg: float = 130.0
    pulse_min_us: float = 1000.0  # pulse at 0 deg
    pulse_max_us: float = 2000.0  # pulse at 180 deg
    pca9685_channel: int = 0

    def check(self, name: str) -> None:
        """Raise ConfigError with a reason."""
        if self.source not in ACTUATOR_CHANNELS:
            raise ConfigError(f"{name}.source must be one of {list(ACTUATOR_CHANNELS)}, got {self.source!r}")
        vals = (self.centre_deg, self.gain_deg, self.min_deg, self.max_deg, self.pulse_min_us, self.pulse_max_us)
        if not all(math.isfinite(v) for v in vals):
            raise ConfigError(f"{name}: non-finite value")
        if not 0.0 <= self.min_deg <= self.centre_deg <= self.max_deg <= SERVO_RANGE_DEG:
            raise ConfigError(
                f"{name}: need 0 <= min_deg <= centre_deg <= max_deg <= 180, got {self.min_deg}, {self.centre_deg}, {self.max_deg}"
            )
        lo, hi = PULSE_RANGE_US
        if not lo <= self.pulse_min_us < self.pulse_max_us <= hi:
            raise ConfigError(f"{name}: need {lo:g} <= pulse_min_us < pulse_max_us <= {hi:g}")
        if not 0 <= self.pca9685_channel <= 15:
            raise ConfigError(f"{name}.pca9685_channel must be 0..15")

    def pulse_us(self, angle_deg: float) -> float:
        """Horn angle (deg) -> pulse width (us)."""
        return self.pulse_min_us + angle_deg / SERVO_RANGE_DEG * (self.pulse_max_us - self.pulse_min_us)


@dataclass(frozen=True)
class EscConfig:
    """ESC channel: throttle 0..1 -> pulse; arming hold and ramp."""

    idle_throttle: float = 0.0
    run_throttle: float = 0.5
    arm_s: float = 2.0
    ramp_per_s: float = 0.25
    pulse_min_us: float = 1000.0
    pulse_max_us: float = 2000.0
    pca9685_channel: int = 4

    def check(self) -> None:
        """Raise ConfigError with a reason."""
        vals = (self.idle_throttle, self.run_throttle, self.arm_s, self.ramp_per_s, self.pulse_min_us, self.pulse_max_us)
        if not all(math.isfinite(v) for v in vals):
            raise ConfigError("esc: non-finite value")
        if not 0.0 <= self.idle_throttle <= self.run_throttle <= 1.0:
            raise ConfigError(f"esc: need 0 <= idle_throttle <= run_throttle <= 1, got {self.idle_throttle}, {self.run_throttle}")
        if self.arm_s < 0 or self.ramp_per_s <= 0:
            raise ConfigError("esc: arm_s must be >= 0 and ramp_per_s > 0")
        lo, hi = PULSE_RANGE_US
        if not lo <= self.pulse_min_us < self.pulse_max_us <= hi:
            raise ConfigError(f"esc: need {lo:g} <= pulse_min_us < pulse_max_us <= {hi:g}")
        if not 0 <= self.pca9685_channel <= 15:
            raise ConfigError("esc.pca9685_channel must be 0..15")

    def pulse_us(self, throttle: float) -> float:
        """Throttle 0..1 -> pulse width (us)."""
        return self.pulse_min_us + throttle * (self.pulse_max_us - self.pulse_min_us)


class EscArming:
    """ESC arming state machine; :meth:`update` once per sample period."""

    def __init__(self, cfg: EscConfig) -> None:
        self.cfg = cfg
        self.state = "disarmed"
        self.throttle = cfg.idle_throttle
        self._held = 0.0

    def update(self, dt: float, enabled: bool) -> float:
        """Advance by ``dt`` s with outputs ``enabled``; return the throttle 0..1."""
        c = self.cfg
        if not enabled:
            self.state, self.throttle, self._held = "disarmed", c.idle_throttle, 0.0
            return self.throttle
        if self.state == "disarmed":
            self.state, self._held = "arming", 0.0
        if self.state == "arming":
            self._held += dt
            self.throttle = c.idle_throttle
            if self._held >= c.arm_s:
                self.state = "ramping"
            return self.throttle
        if self.state == "ramping":
            self.throttle = min(c.run_throttle, self.throttle + c.ramp_per_s * dt)
            if self.throttle >= c.run_throttle:
                self.state = "running"
        return self.throttle


@dataclass
class Outputs:
    """One actuator frame: per output channel the physical value, pulse and wire percent."""

    angle_deg: dict[str, float] = field(default_factory=dict)  # servo channels
    throttle: float = 0.0  # esc
    pulse_us: dict[str, float] = field(default_factory=dict)  # every channel
    percent: dict[str, float] = field(default_factory=dict)  # every channel, wire value
    clamped: tuple[str, ...] = ()  # servo channels that hit min/max


class ActuatorMapper:
    """U (4,) in ACTUATOR_CHANNELS order -> :class:`Outputs`."""

    def __init__(self, servos: Mapping[str, ServoConfig], esc: EscConfig) -> None:
        missing = [c for c in SERVO_CHANNELS if c not in servos]
        extra = [c for c in servos if c not in SERVO_CHANNELS]
        if missing or extra:
            raise ConfigError(f"servo channels must be exactly {list(SERVO_CHANNELS)} (missing {missing}, unknown {extra})")
        for name, s in servos.items():
            s.check(name)
        esc.check()
        pca = [s.pca9685_channel for s in servos.values()] + [esc.pca9685_channel]
        if len(set(pca)) != len(pca):
            raise ConfigError(f"pca9685 channels must be distinct, got {pca}")
        self.servos = dict(servos)
        self.esc = esc

    def servo_angles(self, u: Sequence[float]) -> tuple[dict[str, float], tuple[str, ...]]:
        """Clamped servo angles (deg) and the names that were clamped."""
        u = np.asarray(u, dtype=float)
        if u.shape != (len(ACTUATOR_CHANNELS),) or not np.all(np.isfinite(u)):
            raise ValueError(f"U must be {len(ACTUATOR_CHANNELS)} finite values, got {u}")
        angles: dict[str, float] = {}
        clamped: list[str] = []
        for name, s in self.servos.items():
            a = s.centre_deg + s.gain_deg * float(u[ACTUATOR_CHANNELS.index(s.source)])
            c = min(max(a, s.min_deg), s.max_deg)
            if c != a:
                clamped.append(name)
            angles[name] = c
        return angles, tuple(clamped)

    def frame(self, angles: Mapping[str, float], throttle: float, clamped: tuple[str, ...] = ()) -> Outputs:
        """Assemble pulses and wire percents for given angles and throttle."""
        out = Outputs(angle_deg=dict(angles), throttle=float(throttle), clamped=clamped)
        for name, a in angles.items():
            out.pulse_us[name] = self.servos[name].pulse_us(a)
            out.percent[name] = 100.0 * a / SERVO_RANGE_DEG
        out.pulse_us[ESC_CHANNEL] = self.esc.pulse_us(throttle)
        out.percent[ESC_CHANNEL] = 100.0 * throttle
        return out

    def map(self, u: Sequence[float], throttle: float) -> Outputs:
        """U and the current ESC throttle -> outputs (servos clamped to min/max)."""
        angles, clamped = self.servo_angles(u)
        return self.frame(angles, throttle, clamped)

    def inverse(self, pulse_us: Mapping[str, float]) -> tuple[np.ndarray, float]:
        """Pulse widths (us) per output channel -> (U (4,) in ACTUATOR_CHANNELS order, ESC
        throttle): the exact inverse of :meth:`map` for angles inside the end stops (what the
        board's pins show; firmware in the loop). A pulse beyond the travel gives the U of the
        end stop it would hit (the servo cannot go further); non-finite pulses raise ValueError."""
        u = np.zeros(len(ACTUATOR_CHANNELS))
        for name, s in self.servos.items():
            p = float(pulse_us[name])
            if not math.isfinite(p):
                raise ValueError(f"non-finite pulse on {name}: {p}")
            angle = (p - s.pulse_min_us) / (s.pulse_max_us - s.pulse_min_us) * SERVO_RANGE_DEG
            angle = min(max(angle, s.min_deg), s.max_deg)
            u[ACTUATOR_CHANNELS.index(s.source)] = (angle - s.centre_deg) / s.gain_deg
        e = self.esc
        p = float(pulse_us[ESC_CHANNEL])
        if not math.isfinite(p):
            raise ValueError(f"non-finite pulse on {ESC_CHANNEL}: {p}")
        throttle = min(max((p - e.pulse_min_us) / (e.pulse_max_us - e.pulse_min_us), 0.0), 1.0)
        return u, throttle

    def neutral(self) -> Outputs:
        """Fail-safe frame: every servo at its centre (U = 0), ESC at idle."""
        return self.frame({n: s.centre_deg for n, s in self.servos.items()}, self.esc.idle_throttle)

    def pca9685_channels(self) -> dict[str, int]:
        """Output channel -> PCA9685 output."""
        return {**{n: s.pca9685_channel for n, s in self.servos.items()}, ESC_CHANNEL: self.esc.pca9685_channel}

    def pca9685_pulses(self, out: Outputs) -> dict[int, float]:
        """PCA9685 channel -> pulse width (us) for a frame."""
        return pca9685_pulses(out, self.pca9685_channels())


def pca9685_pulses(out: Outputs, channels: Mapping[str, int]) -> dict[int, float]:
    """PCA9685 output -> pulse width (us) of every output channel of a frame (``channels``:
    output channel -> PCA9685 output, the ``<channel>.pca9685_channel`` parameters)."""
    return {int(channels[n]): us for n, us in out.pulse_us.items()}


SERVO_PARAM_FIELDS = ("pulse_min_us", "pulse_max_us", "pca9685_channel")  # per servo, the rest is the travel


def servo_configs(limits: ActuatorLimits, values: Mapping[str, Any] | None = None) -> dict[str, ServoConfig]:
    """Servo channel -> ServoConfig: the travel from ``limits`` (source input, centre, gain, end
    stops), the pulses and PCA9685 channel from flat parameter ``values`` (``<servo>.<field>``)."""
    values = values or {}
    by_servo = {t.servo: (ch, t) for ch, t in limits.travel.items()}
    unknown = [s for s in by_servo if s not in SERVO_CHANNELS]
    if unknown:
        raise ConfigError(f"actuator limits name unknown servo(s) {unknown}; interface servos are {list(SERVO_CHANNELS)}")
    out = {}
    for i, ch in enumerate(SERVO_CHANNELS):
        src, t = by_servo[ch]
        kw = {f: values[f"{ch}.{f}"] for f in SERVO_PARAM_FIELDS if f"{ch}.{f}" in values}
        kw.setdefault("pca9685_channel", i)
        out[ch] = ServoConfig(source=src, centre_deg=t.centre_deg, gain_deg=t.gain_deg, min_deg=t.min_deg, max_deg=t.max_deg, **kw)
    return out


def from_params(values: Mapping[str, Any], limits: ActuatorLimits) -> ActuatorMapper:
    """Build from the actuator limits (servo travel) and flat ROS parameter values
    ``<servo>.pulse_min_us|pulse_max_us|pca9685_channel`` / ``esc.<field>``."""
    bad = [k for k in values if k.split(".", 1)[0] in SERVO_CHANNELS and k.split(".", 1)[1] not in SERVO_PARAM_FIELDS]
    if bad:
        raise ConfigError(f"{bad}: the servo travel comes from heli_msgs_py.actuator_limits (actuator_limits_file), not parameters")
    esc_kw = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith(ESC_CHANNEL + ".")}
    return ActuatorMapper(servo_configs(limits, values), EscConfig(**esc_kw))
