"""What every estimator shares: config blocks, the common config, input checks, alignment means.

Pure Python/numpy (no rclpy). :class:`EstimatorBase` implements the :class:`~heli_estimator.interface.Estimator`
role up to two hooks: ``_finish_alignment()`` (the window is complete) and ``_update(g, a, m, dt)``
(one aligned sample). Inputs are checked here once: non-finite or zero-norm vectors are counted
(``gyro_invalid``: sample skipped; ``accel_invalid`` / ``mag_invalid`` / ``mag_missing``: that
vector is None), a stamp step outside (0, dt_max] is replaced by dt_nominal (``dt_invalid``).
"""

from __future__ import annotations

import contextlib
import math
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

import numpy as np

from heli_estimator.interface import StepInfo
from heli_estimator.triad import VARIANTS, Triad, TriadError
from heli_msgs_py.spec import Check, Spec, finite, in_range, length, one_of

FRAMES = ("rig", "enu")
Vec3 = tuple[float, float, float]


class ConfigBlock:
    """Mixin of the config dataclasses: field names are the parameter names inside the block.

    ``RANGES``: finite physical range of every numeric field (per element for lists), published in
    the node's parameter descriptors; ``CHOICES``: allowed values of string fields; ``LIVE``: fields
    that may change while running without a new alignment.
    """

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {}
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {}
    LIVE: ClassVar[frozenset[str]] = frozenset()
    DESCR: ClassVar[dict[str, str]] = {}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Any:
        """From a mapping of field names (unknown keys rejected), values checked (ValueError)."""
        names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
        bad = set(d) - names
        if bad:
            raise ValueError(f"unknown parameter(s) {sorted(bad)} (known: {sorted(names)})")
        cfg = cls(**{k: (tuple(float(x) for x in v) if isinstance(v, (list, tuple)) else v) for k, v in d.items()})
        reason = cfg.check()
        if reason:
            raise ValueError(reason)
        return cfg

    @classmethod
    def specs(cls, prefix: str = "") -> list[Spec]:
        """The block's fields as parameter specs named ``prefix + field`` (heli_msgs_py.spec, the one
        format the node declares): defaults, DESCR, CHOICES as one_of, RANGES as finite ranges (per
        element for lists), other floats finite. The block's own check() stays the cross-field rule."""
        out = []
        owner = f"{prefix[:-1]}: " if prefix else ""
        for f in fields(cls):  # type: ignore[arg-type]
            d = cls().to_dict()[f.name]  # type: ignore[call-arg]
            default = [float(x) for x in d] if isinstance(d, list) else d
            check: Check | None
            if f.name in cls.CHOICES:
                check = one_of(*cls.CHOICES[f.name])
            elif f.name in cls.RANGES:
                rng = in_range(*cls.RANGES[f.name])
                check = length(len(default), rng) if isinstance(default, list) else rng
            else:
                check = finite if isinstance(default, (float, list)) else None
            out.append(Spec(prefix + f.name, default, owner + cls.DESCR.get(f.name, f.name.replace("_", " ")), check))
        return out

    def to_dict(self) -> dict[str, Any]:
        """Field -> value (lists for tuples), the ROS parameter form."""
        out = {}
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def replace(self, changes: Mapping[str, Any]) -> Any:
        kw = {k: (tuple(float(x) for x in v) if isinstance(v, (list, tuple)) else v) for k, v in changes.items()}
        return replace(self, **kw)  # type: ignore[type-var]

    def changed(self, other: Any) -> set[str]:
        """Names of the fields whose values differ from ``other``'s."""
        return {f.name for f in fields(self) if getattr(self, f.name) != getattr(other, f.name)}  # type: ignore[arg-type]

    def check(self) -> str | None:
        """A reason if the block is unusable, else None: choices, finiteness, ranges' signs (see _check)."""
        for name, choices in self.CHOICES.items():
            if getattr(self, name) not in choices:
                return f"{name} must be one of {choices}, got {getattr(self, name)!r}"
        return self._check()

    def _check(self) -> str | None:
        return None


def check_pairs(cfg: Any, sizes: Mapping[str, int]) -> str | None:
    """[a, b] matrices eye(n)*a + ones(n)*b must be positive definite."""
    for name, n in sizes.items():
        v = getattr(cfg, name)
        if len(v) != 2:
            return f"{name} must be [a, b] (eye*a + ones*b)"
        a, b = v
        if not (math.isfinite(a) and math.isfinite(b)) or a <= 0.0 or a + n * b <= 0.0:
            return f"{name} = eye*a + ones*b must be positive definite (a > 0, a + {n}*b > 0), got {[a, b]}"
    return None


def check_values(cfg: Any, positive: Sequence[str] = (), nonneg: Sequence[str] = (), finite: Sequence[str] = ()) -> str | None:
    for name in positive:
        v = getattr(cfg, name)
        if not (math.isfinite(v) and v > 0.0):
            return f"{name} must be finite and > 0, got {v}"
    for name in nonneg:
        v = getattr(cfg, name)
        if not (math.isfinite(v) and v >= 0.0):
            return f"{name} must be finite and >= 0, got {v}"
    for name in finite:
        v = getattr(cfg, name)
        if not math.isfinite(v):
            return f"{name} must be finite, got {v}"
    return None


@dataclass
class CommonConfig(ConfigBlock):
    """The role-independent settings (top-level parameters of cekf_node, beside ``estimator.type``)."""

    triad_variant: str = "symmetric"  # symmetric (eq. 2.9) | black: the TRIAD of the alignment, the debug output, the TRIAD comparisons
    reference_frame: str = "rig"  # rig: initial attitude = identity (thesis) | enu
    alignment_samples: int = 1000  # static window: gyro bias + TRIAD references
    magnetic_declination: float = 0.0  # rad, east of true north (enu only)
    mag_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # T, subtracted from imu/mag
    p_align: float = 1.0  # P published during alignment ("large covariance")
    dt_nominal: float = 0.02  # s, used when stamps give no usable dt
    dt_max: float = 0.2  # s, a larger stamp gap is replaced by dt_nominal (counted)

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "alignment_samples": (0, 100_000),  # samples: up to 2000 s at 50 Hz
        "magnetic_declination": (-math.pi, math.pi),  # rad
        "mag_bias": (-1e-3, 1e-3),  # T per axis (the HMC5843 reads +-4 G = 4e-4 T)
        "p_align": (1e-9, 10.0),  # quaternion units^2
        "dt_nominal": (1e-4, 1.0),  # s
        "dt_max": (1e-4, 10.0),  # s
    }
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"triad_variant": VARIANTS, "reference_frame": FRAMES}
    LIVE: ClassVar[frozenset[str]] = frozenset({"mag_bias", "p_align", "dt_nominal", "dt_max"})

    def _check(self) -> str | None:
        if self.alignment_samples < 0:
            return "alignment_samples must be >= 0"
        if len(self.mag_bias) != 3 or not all(math.isfinite(x) for x in self.mag_bias):
            return "mag_bias must be 3 finite values (T)"
        return check_values(self, positive=("p_align", "dt_nominal", "dt_max"), finite=("magnetic_declination",))


def finite3(v: Sequence[float] | None) -> Vec3 | None:
    """The 3 floats of ``v``, or None if missing, of another length or not finite."""
    if v is None or len(v) != 3:
        return None
    a, b, c = v
    s = a + b + c
    if s - s != 0.0:  # NaN or inf in any component (or a sum overflowing to inf)
        return None
    if type(a) is float and type(b) is float and type(c) is float:
        return a, b, c
    return float(a), float(b), float(c)


def enu_triad(g: np.ndarray, m: np.ndarray, c: CommonConfig) -> np.ndarray:
    """TRIAD attitude in ENU (magnetic north + declination) of the mean specific force and field."""
    gu, mu = g / np.linalg.norm(g), m / np.linalg.norm(m)
    dip = math.asin(max(-1.0, min(1.0, -float(gu @ mu))))
    cd, d = math.cos(dip), c.magnetic_declination
    tr = Triad([0.0, 0.0, 1.0], [cd * math.sin(d), cd * math.cos(d), -math.sin(dip)], c.triad_variant)
    return tr.update(g, m)


class EstimatorBase(ABC):
    """Input checks, dt, alignment sums and reference vectors; subclasses add the filter."""

    type_name: ClassVar[str] = ""

    def __init__(self, common: CommonConfig | None = None, config: Any = None) -> None:
        self.common = common or CommonConfig()
        self.config = config if config is not None else self.default_config()
        for cfg in (self.common, self.config):
            reason = cfg.check()
            if reason:
                raise ValueError(reason)
        self.counters: Counter[str] = Counter()
        self.last_reason: dict[str, str] = {}
        self.reset()

    @classmethod
    @abstractmethod
    def default_config(cls) -> Any:
        """The implementation's config block with its defaults."""

    @classmethod
    def specs(cls) -> list[Spec]:
        """Its parameters ``<type_name>.<field>`` (the config block's fields, with defaults and ranges)."""
        return type(cls.default_config()).specs(cls.type_name + ".")

    # ---------------------------------------------------------------- setup
    def reset(self) -> None:
        """Forget everything and start a new alignment."""
        self.aligned = False
        self._sum = [np.zeros(3), np.zeros(3), np.zeros(3)]  # gyro, accel, mag sums of the window
        self._n = 0
        self._nm = 0
        self.t_prev: float | None = None
        self.bias = [0.0, 0.0, 0.0]
        self.triad: Triad | None = None
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self._P: np.ndarray | None = np.eye(4) * self.common.p_align
        self.info = StepInfo(correction="aligning")
        self.samples = 0
        self._reset_filter()

    def _reset_filter(self) -> None:  # noqa: B027 - optional hook
        """Subclass state to forget on reset."""

    def reconfigure(self, common: CommonConfig, config: Any) -> bool:
        """Take new configs; returns True if a re-alignment was needed (and started)."""
        for cfg in (common, config):
            reason = cfg.check()
            if reason:
                raise ValueError(reason)
        need_reset = bool((common.changed(self.common) - CommonConfig.LIVE) | (config.changed(self.config) - type(config).LIVE))
        self.common, self.config = common, config
        if need_reset:
            self.reset()
            return True
        self._load()
        return False

    def _load(self) -> None:  # noqa: B027 - optional hook
        """Live config change: reload the filter's noise / gate values."""

    @property
    def P(self) -> np.ndarray:
        """4x4 covariance of the published quaternion (quaternion units^2)."""
        if self._P is None:
            self._P = self._covariance()
        return self._P

    @P.setter
    def P(self, value: np.ndarray) -> None:
        self._P = value

    def _covariance(self) -> np.ndarray:
        raise NotImplementedError

    def _count(self, event: str, reason: str = "") -> None:
        self.counters[event] += 1
        if reason:
            self.last_reason[event] = reason
        self.info.event = event

    def _references(self, g: np.ndarray, m: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference vectors (reference frame) from the window's mean specific force ``g`` and field ``m``.

        Sets g_norm, m_norm, dip_ref, mag_ref_ok and the TRIAD; returns (g_ref, m_ref) (unit) and
        the body field used (``m``, or a made-up one perpendicular to ``g`` without magnetometer).
        """
        c = self.common
        if m is None:  # no magnetometer during alignment: heading stays the gyro's (gravity-only forever)
            self._count("mag_reference_missing", "no valid imu/mag sample during alignment")
            m = np.cross(g, [0.0, 1.0, 0.0]) if abs(g[0]) > 0.9 * np.linalg.norm(g) else np.cross(g, [1.0, 0.0, 0.0])
            m = np.cross(m, g)
            self.mag_ref_ok = False
        else:
            self.mag_ref_ok = True
        self.g_norm = float(np.linalg.norm(g))
        self.m_norm = float(np.linalg.norm(m))
        gu, mu = g / self.g_norm, m / self.m_norm
        self.dip_ref = math.asin(max(-1.0, min(1.0, -float(gu @ mu))))  # down positive
        if c.reference_frame == "rig":
            g_ref, m_ref = gu, mu
        else:
            cd, d = math.cos(self.dip_ref), c.magnetic_declination
            g_ref = np.array([0.0, 0.0, 1.0])
            m_ref = np.array([cd * math.sin(d), cd * math.cos(d), -math.sin(self.dip_ref)])
        self.triad = Triad(g_ref, m_ref, c.triad_variant)
        return g_ref, m_ref, m

    # ---------------------------------------------------------------- one sample
    def step(self, t: float, gyro: Sequence[float], accel: Sequence[float] | None,
             mag: Sequence[float] | None) -> tuple[np.ndarray, np.ndarray, StepInfo]:
        """Process one sample at time ``t`` (s); returns (q wxyz, P 4x4, info)."""
        c = self.common
        info = self.info
        info.correction, info.weight, info.event, info._triad_q, info._lazy = "none", 1.0, "", None, None
        self.samples += 1
        g = finite3(gyro)
        a = finite3(accel)
        if a is not None and a[0] * a[0] + a[1] * a[1] + a[2] * a[2] < 1e-12:
            a = None
            self._count("accel_invalid", "zero-norm accelerometer vector")
        elif a is None:
            self._count("accel_invalid", "missing or non-finite accelerometer vector")
        m = None
        if mag is None:
            self._count("mag_missing", "no imu/mag sample with this stamp")
        else:
            m = finite3(mag)
            if m is None:
                self._count("mag_invalid", "non-finite magnetometer vector")
            else:
                b = c.mag_bias
                if b[0] or b[1] or b[2]:
                    m = (m[0] - b[0], m[1] - b[1], m[2] - b[2])
                if m[0] * m[0] + m[1] * m[1] + m[2] * m[2] < 1e-24:
                    m = None
                    self._count("mag_invalid", "zero-norm magnetometer vector")
        if g is None:
            self._count("gyro_invalid", "missing or non-finite gyro vector: sample skipped")
            return self.q, self.P, info
        dt = c.dt_nominal if self.t_prev is None else t - self.t_prev
        if not (0.0 < dt <= c.dt_max):
            if self.t_prev is not None:
                self._count("dt_invalid", f"stamp step {dt:.6g} s outside (0, {c.dt_max}]: used dt_nominal")
            dt = c.dt_nominal
        self.t_prev = t
        if self.aligned:
            self._update(g, a, m, dt)
            return self.q, self.P, info
        if a is not None:
            self._align_sample(g, a, m, dt)
        info.correction = "aligning"
        if self._n >= max(c.alignment_samples, 1):
            self._finish_alignment()
        elif c.reference_frame == "enu" and self._nm > 0 and self._n > 0:
            with contextlib.suppress(TriadError):  # current best in ENU: TRIAD of the running means
                self.q = enu_triad(self._sum[1] / self._n, self._sum[2] / self._nm, c)
        return self.q, self.P, info

    def _align_sample(self, g: Vec3, a: Vec3, m: Vec3 | None, dt: float) -> None:
        """One alignment sample with a valid accelerometer vector: the window's sums."""
        self._n += 1
        self._sum[0] += g
        self._sum[1] += a
        if m is not None:
            self._nm += 1
            self._sum[2] += m

    @abstractmethod
    def _finish_alignment(self) -> None:
        """The window is complete: start the filter (sets aligned, q, P)."""

    @abstractmethod
    def _update(self, g: Vec3, a: Vec3 | None, m: Vec3 | None, dt: float) -> None:
        """One aligned sample (g finite; a, m None when missing / invalid): updates q and P."""


def orientation_covariance(q: np.ndarray, P: np.ndarray) -> np.ndarray:
    """3x3 small-angle covariance (rad^2, body axes) of P: theta = 2 vec(q^-1 dq)."""
    w, x, y, z = q
    # d theta / d q = 2 * rows 1..3 of the left-product matrix of conj(q)
    J = 2.0 * np.array([[-x, w, z, -y], [-y, -z, w, x], [-z, y, -x, w]])
    C = J @ P @ J.T
    return 0.5 * (C + C.T)
