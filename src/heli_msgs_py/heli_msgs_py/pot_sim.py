"""Simulated gimbal potentiometers read by a 10-bit ADC (Arduino analogRead, AVcc 5 V), pure numpy.

Beside :mod:`heli_msgs_py.sen10724_sim` so that the plant and the firmware emulator share them.
Per pot (:class:`PotTruth`, drawn from a seed by :func:`draw_truths`, kept for the tests):

    x_lin = 0.5 + gain * (angle - offset) / travel        wiper fraction, linear part
    x     = x_lin + linearity * (w2 P2(v) + w3 P3(v))     v = 2 x_lin - 1, |w2| + |w3| = 1
    volts = ADC_VREF * clip(x, 0, 1) + noise
    counts = clip(floor(volts / ADC_VREF * 1024), 0, 1023)

``travel`` is the electrical travel (rad, nominal 300 deg), ``gain`` its tolerance (a pot's travel
and the divider are off by a few %), ``offset`` the joint angle at mid travel (mounting), the
Legendre terms a smooth independent-linearity error of at most ``linearity`` x travel. Faults
(:class:`PotFaults`): wiper dropouts (a single sample at a rail), an open pot (a rail from a time
on), a stuck wiper (the reading frozen from a time on), noise bursts (``burst_std_v`` volts within
windows). Every fault sample is recorded in :attr:`SimulatedPots.fault_log` (the truth).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from heli_msgs_py.joints import ADC_JOINTS, ADC_MAX, ADC_VREF

NOMINAL_TRAVEL_RAD = math.radians(300.0)


@dataclass(frozen=True)
class PotTruth:
    """One simulated pot's true characteristics (module docstring)."""

    travel_rad: float = NOMINAL_TRAVEL_RAD
    gain: float = 1.0  # actual / nominal slope
    offset_rad: float = 0.0  # joint angle at mid travel
    linearity: float = 0.0  # max nonlinearity, fraction of the travel
    w2: float = 0.5  # Legendre weights of the nonlinearity shape, |w2| + |w3| = 1
    w3: float = 0.5
    noise_v: float = 0.001  # V rms at the ADC input

    def fraction(self, angle: np.ndarray | float) -> np.ndarray:
        """Noise-free wiper fraction (unclipped) at joint angle(s) ``angle`` rad."""
        x = 0.5 + self.gain * (np.asarray(angle, dtype=float) - self.offset_rad) / self.travel_rad
        v = 2.0 * x - 1.0
        return x + self.linearity * (self.w2 * 0.5 * (3.0 * v * v - 1.0) + self.w3 * 0.5 * (5.0 * v**3 - 3.0 * v))

    def ideal_counts(self, angle: np.ndarray | float) -> np.ndarray:
        """Noise-free, unquantised ADC reading (counts, float) at ``angle`` rad."""
        return np.clip(self.fraction(angle), 0.0, 1.0) * (ADC_MAX + 1)


@dataclass(frozen=True)
class PotFaults:
    """Seeded faults of one pot (times in s of the sample clock)."""

    dropout_prob: float = 0.0  # per sample: a single reading at a rail
    open_from_s: float = math.inf  # from then on the pot reads a rail (an open track / connector)
    open_until_s: float = math.inf  # ... until then (mended)
    stuck_from_s: float = math.inf  # from then on the wiper's reading stays where it was
    bursts: tuple[tuple[float, float], ...] = ()  # (start, end) s windows of extra noise
    burst_std_v: float = 0.05  # V rms within a burst


def draw_truths(seed: int, gain_tol: float = 0.05, offset_max_rad: float = math.radians(10.0), linearity: float = 0.015,
                noise_v: float = 0.001) -> dict[str, PotTruth]:
    """Pot truths per joint (ADC_JOINTS) with gain in 1 +- ``gain_tol``, offset in +- ``offset_max_rad``,
    nonlinearity exactly ``linearity`` x travel (random shape and sign), from ``seed``."""
    rng = np.random.default_rng([seed, 23])
    out = {}
    for name in ADC_JOINTS:
        w = rng.uniform(-1.0, 1.0, 2)
        w = w / np.sum(np.abs(w))
        gain = 1.0 + float(rng.uniform(-gain_tol, gain_tol))
        offset = float(rng.uniform(-offset_max_rad, offset_max_rad))
        out[name] = PotTruth(gain=gain, offset_rad=offset, linearity=linearity, w2=float(w[0]), w3=float(w[1]), noise_v=noise_v)
    return out


@dataclass
class SimulatedPots:
    """The rig's pots and their ADC: :meth:`read` per sample (raw counts, ADC_JOINTS order)."""

    truths: Mapping[str, PotTruth]
    seed: int = 0
    faults: Mapping[str, PotFaults] = field(default_factory=dict)
    noise_enabled: bool = True
    fault_log: list[tuple[float, str, str]] = field(default_factory=list)  # (t, joint, kind) of every fault sample

    def __post_init__(self) -> None:
        bad = set(self.truths) - set(ADC_JOINTS)
        if bad:
            raise ValueError(f"unknown joint(s) {sorted(bad)}; expected some of {list(ADC_JOINTS)}")
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Restart the noise stream and the fault state."""
        self.rng = np.random.default_rng([self.seed if seed is None else seed, 230])
        self._stuck: dict[str, float] = {}  # V
        self._last: dict[str, float] = {}  # V
        self.fault_log.clear()

    @property
    def joints(self) -> tuple[str, ...]:
        """Joints with a pot, wire order."""
        return tuple(n for n in ADC_JOINTS if n in self.truths)

    def read(self, t: float, angles: Mapping[str, float]) -> list[int]:
        """Raw counts of every simulated pot (wire order) at time ``t`` s for true joint angles (rad):
        :meth:`volts` through analogRead (:func:`counts_of`)."""
        return [counts_of(v) for v in self.volts(t, angles)]

    def volts(self, t: float, angles: Mapping[str, float]) -> list[float]:
        """Wiper voltages (V, wire order) at time ``t`` s for true joint angles (rad), noise and faults
        included (an open pot or a dropout at a rail: 0 V or AVcc; a stuck wiper holds its voltage):
        the ADC input, for a board that does its own conversion (firmware in simavr)."""
        out = []
        for name in self.joints:
            tr = self.truths[name]
            f = self.faults.get(name)
            volts = ADC_VREF * float(np.clip(tr.fraction(angles[name]), 0.0, 1.0))
            if self.noise_enabled:
                volts += tr.noise_v * float(self.rng.standard_normal())
                if f and any(a <= t < b for a, b in f.bursts):
                    volts += f.burst_std_v * float(self.rng.standard_normal())
                    self.fault_log.append((t, name, "burst"))
            if f is not None:
                if f.open_from_s <= t < f.open_until_s:
                    volts = 0.0
                    self.fault_log.append((t, name, "open"))
                elif t >= f.stuck_from_s:
                    volts = self._stuck.setdefault(name, self._last.get(name, volts))
                    self.fault_log.append((t, name, "stuck"))
                elif f.dropout_prob > 0.0 and self.rng.random() < f.dropout_prob:
                    volts = ADC_VREF if self.rng.random() < 0.5 else 0.0
                    self.fault_log.append((t, name, "dropout"))
            self._last[name] = volts
            out.append(volts)
        return out


def counts_of(volts: float) -> int:
    """analogRead of ``volts`` (AVcc reference): floor(V / VREF x 1024), clipped to 0..1023."""
    return int(min(max(math.floor(volts / ADC_VREF * (ADC_MAX + 1)), 0), ADC_MAX))


def rig_pots(joints: Sequence[str], seed: int, pot_errors: bool, dropout: float = 0.0, noise_enabled: bool = True) -> SimulatedPots:
    """The simulated rig's pots on ``joints`` (plant_node, hil_node, firmware_emulator: the same for the
    same ``seed``): nominal, or with ``pot_errors`` those of :func:`draw_truths`; ``dropout`` per sample."""
    drawn = draw_truths(seed) if pot_errors else {n: PotTruth() for n in joints}
    faults = {n: PotFaults(dropout_prob=dropout) for n in joints} if dropout > 0 else {}
    return SimulatedPots({n: drawn[n] for n in joints}, seed=seed, faults=faults, noise_enabled=noise_enabled)


def truths_from_dict(d: Mapping[str, Mapping[str, float]]) -> dict[str, PotTruth]:
    """PotTruth per joint from a mapping joint -> field values (unknown keys rejected)."""
    out = {}
    for name, fields in d.items():
        bad = set(fields) - set(PotTruth.__dataclass_fields__)
        if bad:
            raise ValueError(f"unknown pot key(s) {sorted(bad)} for {name}")
        out[str(name)] = PotTruth(**{k: float(v) for k, v in fields.items()})
    return out


def joint_truth(rpy_flu: Sequence[float], chain: Sequence[str] = ("yaw", "pitch", "roll")) -> dict[str, float]:
    """True joint angles (gimbal_* keys, rad) of a body attitude given as FLU ZYX [roll, pitch, yaw]
    (the plant's ``rpy``): the angles themselves for the default chain, else the chain's decomposition."""
    if tuple(chain) == ("yaw", "pitch", "roll"):
        return {"gimbal_roll": float(rpy_flu[0]), "gimbal_pitch": float(rpy_flu[1]), "gimbal_yaw": float(rpy_flu[2])}
    from heli_msgs_py.joints import joint_angles, rpy_matrix

    a = joint_angles(rpy_matrix(rpy_flu), chain)
    return {f"gimbal_{k}": float(v) for k, v in a.items()}
