"""controller.type 'pid': three discrete PIDs (eq. 2.21) + the output driver (fig. 4.12); no ROS.

Config block: ``<axis>.*`` gains and options (roll, pitch, yaw) and ``driver.*`` (config/pid.yaml,
README "Parameters"). The PIDs use attitude only (uses_rates = False), unless an axis has
``derivative_on: rate``: its D term is then -Kd times the FLU body rate of that axis (p for roll,
q for pitch, r for yaw, rad/s: the small-angle map of the Euler rates, the same body rates the
LQR takes as its rate states), and the node waits for the rates of each sample (uses_rates = True).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from heli_controller.config import (
    CLAMP_LIMIT,
    DRIVER_GAIN_MAX,
    GAIN_MAX,
    PLANT_FILE,
    TABLE_4_6,
    TIME_CONSTANT_MAX,
    cross_check,
    driver_of,
    gains_of,
    hover_collective,
)
from heli_controller.control import control_step
from heli_controller.controller import Outputs
from heli_controller.driver import DRIVEN_CHANNELS, Channel
from heli_controller.pid import ANTIWINDUP_STRATEGIES, DERIVATIVE_MODES, RATE_MODE, Pid, PidGains
from heli_msgs_py import actuator_limits
from heli_msgs_py.channels import AXES, PID_STATE_FIELDS
from heli_msgs_py.spec import Spec, in_range, one_of

# driver defaults (config/pid.yaml): signs FLU -> thesis input conventions, see README.md
DRIVER_DEFAULTS: dict[str, Channel] = {
    "lateral": Channel(gain=0.3, offset=0.0, min=-1.0, max=1.0),
    "longitudinal": Channel(gain=-0.2, offset=0.0, min=-1.0, max=1.0),
    "pedal": Channel(gain=0.02, offset=0.0, min=-1.0, max=1.0),
}


LEAD_RATIO_DEFAULT = PidGains.lead_ratio
LEAD_RATIO_RANGE = (0.01, 0.99)  # the lead's a: high-frequency gain 1/a <= 100; a < 1 (a = 1 is no lead: T = 0 says it)


class PidController:
    """Pid x3 (roll <- U_lat, pitch <- U_lon, yaw <- U_ped) + driver; U_col constant."""

    def __init__(self, values: dict[str, Any]) -> None:
        self.driver = driver_of(values)
        self.pids = {a: Pid(gains_of(values, a, self.driver)) for a in AXES}
        self._state = [0.0] * (len(AXES) * len(PID_STATE_FIELDS))

    @property
    def uses_rates(self) -> bool:
        """True when an axis has derivative_on 'rate' (the current gains)."""
        return any(p.gains.derivative_on == RATE_MODE for p in self.pids.values())

    @staticmethod
    def uses_rates_of(values: dict[str, Any]) -> bool:
        """Whether a controller configured from ``values`` uses the body rates (the node subscribes to
        them only at start: it refuses a live change that needs them when it did not)."""
        return any(values.get(f"{a}.derivative_on") == RATE_MODE for a in AXES)

    @staticmethod
    def specs() -> list[Spec]:
        """The PID and driver parameters with their defaults and finite ranges."""
        g, tc, c = in_range(0.0, GAIN_MAX), in_range(0.0, TIME_CONSTANT_MAX), in_range(-CLAMP_LIMIT, CLAMP_LIMIT)
        out: list[Spec] = []
        for a in AXES:
            kp, ki, kd = TABLE_4_6[a]
            out += [
                Spec(f"{a}.p", kp, f"{a} Kp (PID units / rad)", g),
                Spec(f"{a}.i", ki, f"{a} Ki (PID units / (rad s))", g),
                Spec(f"{a}.d", kd, f"{a} Kd (PID units s / rad)", g),
                Spec(f"{a}.i_clamp_max", CLAMP_LIMIT, f"{a} upper bound of the integral term (PID units; {CLAMP_LIMIT:g} = none)", c),
                Spec(f"{a}.i_clamp_min", -CLAMP_LIMIT, f"{a} lower bound of the integral term ({-CLAMP_LIMIT:g} = none)", c),
                Spec(f"{a}.u_clamp_max", CLAMP_LIMIT, f"{a} upper bound of the PID output (also limited by the driver)", c),
                Spec(f"{a}.u_clamp_min", -CLAMP_LIMIT, f"{a} lower bound of the PID output", c),
                Spec(f"{a}.antiwindup_strategy", "back_calculation", f"{a}: one of {list(ANTIWINDUP_STRATEGIES)}",
                     one_of(*ANTIWINDUP_STRATEGIES)),
                Spec(f"{a}.tracking_time_constant", 0.0, f"{a} back-calculation Tt, s (0 = sqrt(Kd/Ki))", tc),
                Spec(f"{a}.error_deadband", 0.0, f"{a}: |error| <= this (rad) does not integrate", in_range(0.0, math.pi)),
                Spec(f"{a}.derivative_filter_time_constant", 0.0, f"{a} first-order D filter tau, s (0 = eq. 2.21 difference)", tc),
                Spec(f"{a}.derivative_on", "measurement", f"{a}: D on one of {list(DERIVATIVE_MODES)} ('rate': -Kd x the body "
                     "rate of the axis, rad/s; set at start, the node then subscribes to the rates)", one_of(*DERIVATIVE_MODES)),
                Spec(f"{a}.lead_time_constant", 0.0, f"{a} lead (T s + 1) / (a T s + 1) on the PID output: T, s (0 = no lead)", tc),
                Spec(f"{a}.lead_ratio", LEAD_RATIO_DEFAULT, f"{a} lead's a = pole / zero time constant ratio, in "
                     f"[{LEAD_RATIO_RANGE[0]:g}, {LEAD_RATIO_RANGE[1]:g}] (high-frequency gain 1 / a)", in_range(*LEAD_RATIO_RANGE)),
            ]  # fmt: skip
            if a != "yaw":  # yaw's error is wrapped: b r of an angle is not defined
                out.append(Spec(f"{a}.setpoint_weight", 1.0, f"{a} setpoint weight b: P on b r - y (1 = on the error)",
                                in_range(0.0, 1.0)))
        # model-input ranges: the servo travel (heli_msgs_py.actuator_limits, share/heli_msgs_py/config/actuator_limits.yaml)
        lim = actuator_limits.load().as_dict()
        out.append(Spec("driver.collective", hover_collective(),
                        f"U_col held constant (default: the model's hover_collective, from config/{PLANT_FILE}; launch_rig "
                        f"sets the --model-file's; servo travel {lim['collective']})", in_range(*lim["collective"])))
        for ch in DRIVEN_CHANNELS:
            d = DRIVER_DEFAULTS[ch]
            out += [
                Spec(f"driver.{ch}.gain", d.gain, f"{ch}: model input per PID output unit (sign = frame convention)",
                     in_range(-DRIVER_GAIN_MAX, DRIVER_GAIN_MAX)),
                Spec(f"driver.{ch}.offset", d.offset, f"{ch}: offset added after the gain (c[0] of eq. 2.21)", in_range(*lim[ch])),
                Spec(f"driver.{ch}.min", d.min, f"{ch}: lower limit of the model input", in_range(*lim[ch])),
                Spec(f"driver.{ch}.max", d.max, f"{ch}: upper limit of the model input", in_range(*lim[ch])),
            ]  # fmt: skip
        return out

    @staticmethod
    def check(values: dict[str, Any]) -> str | None:
        """Driver limits, clamp ordering, modes (config.cross_check)."""
        return cross_check(values)

    def configure(self, values: dict[str, Any]) -> None:
        """New gains/driver before the next sample, bumpless (Pid.set_gains keeps the integral term)."""
        self.driver = driver_of(values)
        for a in AXES:
            self.pids[a].set_gains(gains_of(values, a, self.driver))

    def reset(self) -> None:
        """Integrators and derivative histories to zero."""
        for p in self.pids.values():
            p.reset()

    def update(self, ref_rpy: Sequence[float], rpy: Sequence[float], rates: Sequence[float], dt: float) -> Outputs:
        """control_step: PIDs on the FLU angles (and the body rates, rate mode) -> driver -> (U_col, U_lat, U_lon, U_ped)."""
        u, self._state = control_step(self.pids, self.driver, ref_rpy, rpy, dt, rates if self.uses_rates else None)
        return (u[0], u[1], u[2], u[3])

    def state_values(self) -> list[float]:
        """pid_state values of the last sample."""
        return self._state
