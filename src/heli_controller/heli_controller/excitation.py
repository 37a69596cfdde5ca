"""Identification excitation added at the actuator on top of the closed loop; no ROS.

u = u_controller + u_excitation (saturated at heli_msgs_py.actuator_limits by the caller),
the safe way to excite a rig that is unstable open loop: the PIDs keep it near the hover
attitude while the excitation adds independent, known input content (heli_sysid fits the
model to it, issue 16).

Profiles (``PROFILE_NAMES``), each on any subset of the actuator channels:

- ``doublet``: +A for ``pulse`` s, -A for ``pulse`` s, then rest; the channels take turns.
- ``3211``: pulses of 3, 2, 1, 1 x ``pulse`` s with alternating sign; the channels take turns.
- ``multisine``: harmonics of 1 / ``period`` Hz from ``F_MIN`` to ``F_MAX`` (0.1-5 Hz), the
  harmonics dealt out to the channels in turn (the channels are orthogonal over a period),
  Schroeder phases, scaled so each channel peaks at its amplitude.
- ``chirp``: logarithmic sweep F_MIN -> F_MAX over ``period`` s; channel i starts i/n of a
  period later, so a combined chirp excites the channels at different frequencies.

Amplitudes are model-input units (U_col, U_lat, U_lon dimensionless; U_ped in N, thesis 3.19)
per channel, ``DEFAULT_AMPLITUDE`` x ``scale``: sized so the closed loop on belt_cpx.yaml
stays within a few degrees of hover (heli_sysid README).

    exc = Excitation("multisine", channels=("lateral", "longitudinal", "pedal"), scale=1.0)
    du = exc.at(t)          # (4,) ACTUATOR_CHANNELS order, t s after the start; 0 outside [0, duration)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from heli_msgs_py.channels import ACTUATOR_CHANNELS

PROFILE_NAMES: tuple[str, ...] = ("none", "doublet", "3211", "multisine", "chirp")
F_MIN = 0.1  # Hz, lowest excited frequency
F_MAX = 5.0  # Hz, highest excited frequency (below the 25 Hz Nyquist of the 50 Hz loop)
# per-channel amplitude at scale 1 (U_col, U_lat, U_lon in model units, U_ped in N)
DEFAULT_AMPLITUDE: dict[str, float] = {"collective": 0.006, "lateral": 0.25, "longitudinal": 0.25, "pedal": 0.05}
CHANNEL_SETS: dict[str, tuple[str, ...]] = {
    "all": ACTUATOR_CHANNELS,
    "attitude": ("lateral", "longitudinal", "pedal"),
    "cyclic": ("lateral", "longitudinal"),
    **{c: (c,) for c in ACTUATOR_CHANNELS},
}
SCALE_RANGE = (0.0, 5.0)  # excitation.amplitude: multiplier of DEFAULT_AMPLITUDE
PULSE_RANGE = (0.05, 5.0)  # s
PERIOD_RANGE = (2.0, 600.0)  # s
DURATION_RANGE = (0.0, 1.0e6)  # s


def parse_channels(text: str) -> tuple[str, ...]:
    """'all' / 'attitude' / 'cyclic' / a comma list of ACTUATOR_CHANNELS -> channel tuple (ValueError if bad)."""
    t = text.strip()
    if t in CHANNEL_SETS:
        return CHANNEL_SETS[t]
    out = tuple(c.strip() for c in t.split(",") if c.strip())
    bad = [c for c in out if c not in ACTUATOR_CHANNELS]
    if not out or bad or len(set(out)) != len(out):
        raise ValueError(f"channels must be one of {list(CHANNEL_SETS)} or a comma list of {list(ACTUATOR_CHANNELS)}, got {text!r}")
    return tuple(c for c in ACTUATOR_CHANNELS if c in out)  # channel order


def check_channels(v: object) -> str | None:
    """Parameter check for ``excitation.channels`` (reason or None)."""
    if not isinstance(v, str):
        return f"must be a string, got {type(v).__name__}"
    try:
        parse_channels(v)
    except ValueError as e:
        return str(e)
    return None


def _pulse_train(t: float, widths: Sequence[float], signs: Sequence[float]) -> float:
    edge = 0.0
    for w, s in zip(widths, signs, strict=True):
        if t < edge + w:
            return s
        edge += w
    return 0.0


@dataclass(frozen=True)
class Excitation:
    """One excitation profile (see the module docstring); ``at(t)`` is pure and cheap."""

    profile: str = "none"
    channels: tuple[str, ...] = ("lateral", "longitudinal", "pedal")
    scale: float = 1.0
    pulse: float = 0.5  # s, doublet / 3211 unit pulse width
    period: float = 20.0  # s, multisine period / chirp sweep length
    duration: float = 3600.0  # s, nothing after this
    _sines: list[tuple[int, np.ndarray, np.ndarray, float]] = field(default_factory=list, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.profile not in PROFILE_NAMES:
            raise ValueError(f"profile must be one of {list(PROFILE_NAMES)}, got {self.profile!r}")
        for c in self.channels:
            if c not in ACTUATOR_CHANNELS:
                raise ValueError(f"unknown channel {c!r}")
        for name, v, (lo, hi) in (("scale", self.scale, SCALE_RANGE), ("pulse", self.pulse, PULSE_RANGE),
                                  ("period", self.period, PERIOD_RANGE), ("duration", self.duration, DURATION_RANGE)):
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} must be in [{lo}, {hi}], got {v}")
        if self.profile == "multisine":
            self._sines.extend(self._multisine_table())

    @property
    def amplitudes(self) -> np.ndarray:
        """(4,) peak amplitude per channel (0 for channels not excited)."""
        return np.array([DEFAULT_AMPLITUDE[c] * self.scale if c in self.channels else 0.0 for c in ACTUATOR_CHANNELS])

    def _multisine_table(self) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
        f0 = 1.0 / self.period
        ks = np.arange(max(1, math.ceil(F_MIN / f0 - 1e-9)), math.floor(F_MAX / f0 + 1e-9) + 1)
        n = len(self.channels)
        out = []
        for i, c in enumerate(self.channels):
            k = ks[i::n]
            m = len(k)
            phase = -np.pi * np.arange(m) * (np.arange(m) + 1) / m  # Schroeder: low crest factor
            tt = np.linspace(0.0, self.period, 4000, endpoint=False)
            peak = float(np.max(np.abs(np.sin(2 * np.pi * f0 * np.outer(tt, k) + phase).sum(axis=1))))
            out.append((ACTUATOR_CHANNELS.index(c), 2 * np.pi * f0 * k, phase, DEFAULT_AMPLITUDE[c] * self.scale / peak))
        return out

    def at(self, t: float) -> np.ndarray:
        """Excitation (4,) in ACTUATOR_CHANNELS order at ``t`` s after the start."""
        du = np.zeros(4)
        if self.profile == "none" or not 0.0 <= t < self.duration or not self.channels:
            return du
        amp = self.amplitudes
        n = len(self.channels)
        if self.profile == "multisine":
            for idx, w, ph, a in self._sines:
                du[idx] = a * float(np.sum(np.sin(w * t + ph)))
            return du
        if self.profile == "chirp":
            T = self.period
            r = math.log(F_MAX / F_MIN)
            for i, c in enumerate(self.channels):
                tc = (t + i * T / n) % T
                phase = 2 * math.pi * F_MIN * T / r * (math.exp(r * tc / T) - 1.0)
                du[ACTUATOR_CHANNELS.index(c)] = amp[ACTUATOR_CHANNELS.index(c)] * math.sin(phase)
            return du
        if self.profile == "doublet":
            widths, signs = (self.pulse, self.pulse), (1.0, -1.0)
        else:  # 3211
            widths, signs = tuple(w * self.pulse for w in (3, 2, 1, 1)), (1.0, -1.0, 1.0, -1.0)
        slot = 2.0 * sum(widths)  # the manoeuvre, then as long at rest
        k = int(t // slot)
        c = self.channels[k % n]
        sign = 1.0 if (k // n) % 2 == 0 else -1.0  # every other round mirrored
        du[ACTUATOR_CHANNELS.index(c)] = sign * amp[ACTUATOR_CHANNELS.index(c)] * _pulse_train(t - k * slot, widths, signs)
        return du

    def series(self, t: np.ndarray) -> np.ndarray:
        """(N, 4) excitation at the times ``t`` (s)."""
        return np.array([self.at(float(x)) for x in np.asarray(t, dtype=float)])


def add_and_saturate(u: Sequence[float], du: Sequence[float], lo: Sequence[float], hi: Sequence[float]
                     ) -> tuple[list[float], tuple[str, ...]]:
    """u + du clamped into [lo, hi] per channel; (values, channels that hit a limit)."""
    out, hit = [], []
    for c, a, b, l_, h_ in zip(ACTUATOR_CHANNELS, u, du, lo, hi, strict=True):
        x = float(a) + float(b)
        if x < l_ or x > h_:
            hit.append(c)
            x = min(max(x, l_), h_)
        out.append(x)
    return out, tuple(hit)
