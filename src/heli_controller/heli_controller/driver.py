"""Output driver of the controllers (thesis fig. 4.12), no ROS.

Each PID output goes through its own gain (and offset, = c[0] of eq. 2.21) to one model
input and is limited there; U_col is held constant (the graph sets the plant model's hover_collective, erratum 12)::

    U_col = collective
    U_lat = clamp(lateral.gain      * c_roll  + lateral.offset,      lateral.min,      lateral.max)
    U_lon = clamp(longitudinal.gain * c_pitch + longitudinal.offset, longitudinal.min, longitudinal.max)
    U_ped = clamp(pedal.gain        * c_yaw   + pedal.offset,        pedal.min,        pedal.max)

Signs: the controllers work on FLU angles (attitude is FLU); the model inputs keep the
thesis' conventions (z-down pitch/yaw), so a gain is negative where a positive input moves
the FLU angle down (see config/pid.yaml and README.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heli_msgs_py.channels import ACTUATOR_CHANNELS, COLLECTIVE, LATERAL, LONGITUDINAL, PEDAL

# attitude axis -> actuator channel it drives (fig. 4.12)
AXIS_CHANNEL: dict[str, int] = {"roll": LATERAL, "pitch": LONGITUDINAL, "yaw": PEDAL}
DRIVEN_CHANNELS: tuple[str, ...] = tuple(ACTUATOR_CHANNELS[i] for i in AXIS_CHANNEL.values())


@dataclass(frozen=True)
class Channel:
    """Gain, offset and limits of one driven model input (dimensionless)."""

    gain: float = 1.0
    offset: float = 0.0
    min: float = -1.0
    max: float = 1.0

    def validate(self) -> str | None:
        """A reason why this channel is invalid, or None."""
        for k in ("gain", "offset", "min", "max"):
            if not math.isfinite(getattr(self, k)):
                return f"{k} must be finite, got {getattr(self, k)}"
        if self.min > self.max:
            return f"min ({self.min}) > max ({self.max})"
        return None

    def apply(self, c: float) -> tuple[float, bool]:
        """PID output -> (model input, limited?)."""
        u = self.gain * c + self.offset
        v = min(max(u, self.min), self.max)
        return v, v != u

    def pid_range(self) -> tuple[float, float]:
        """PID outputs that map inside [min, max] (for the PID's anti-windup)."""
        if self.gain == 0:
            return -math.inf, math.inf
        a = (self.min - self.offset) / self.gain
        b = (self.max - self.offset) / self.gain
        return (a, b) if a <= b else (b, a)


@dataclass(frozen=True)
class DriverConfig:
    """U_col and the three driven channels."""

    collective: float = 0.0  # U_col held; launch_rig and closed_loop set the plant model's hover_collective
    lateral: Channel = Channel()
    longitudinal: Channel = Channel()
    pedal: Channel = Channel()

    def channel(self, axis: str) -> Channel:
        """Channel driven by ``axis`` ('roll' | 'pitch' | 'yaw')."""
        return getattr(self, ACTUATOR_CHANNELS[AXIS_CHANNEL[axis]])

    def validate(self) -> str | None:
        """A reason why this config is invalid, or None."""
        if not math.isfinite(self.collective):
            return f"collective must be finite, got {self.collective}"
        for name in DRIVEN_CHANNELS:
            r = getattr(self, name).validate()
            if r:
                return f"{name}.{r}"
        return None


def drive(cfg: DriverConfig, c_roll: float, c_pitch: float, c_yaw: float) -> tuple[np.ndarray, list[bool]]:
    """PID outputs -> (u = [U_col, U_lat, U_lon, U_ped], limited flags per axis roll/pitch/yaw)."""
    u = np.empty(4)
    u[COLLECTIVE] = cfg.collective
    limited = []
    for axis, c in (("roll", c_roll), ("pitch", c_pitch), ("yaw", c_yaw)):
        u[AXIS_CHANNEL[axis]], lim = cfg.channel(axis).apply(c)
        limited.append(lim)
    return u, limited
