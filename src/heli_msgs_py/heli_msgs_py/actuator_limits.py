"""Physical input limits of the actuators: one source of truth for interface_node and plant_node.

The limits of each model input U (ACTUATOR_CHANNELS order: U_col, U_lat, U_lon, U_ped)
follow from the travel of the servo that moves it (``config/actuator_limits.yaml``,
installed to share/heli_msgs_py/config)::

    angle_deg = centre_deg + gain_deg * U                     # servo horn, 0..180 deg
    U_lo, U_hi = sorted((min_deg - centre_deg) / gain_deg, (max_deg - centre_deg) / gain_deg)

    lim = load()                        # default file; or load(path) / from_mapping(dict)
    u_sat, hit = lim.saturate(u)        # clamped floats, names of the channels that hit a limit
    lim.lo, lim.hi                      # (4,) tuples in model units

No ROS imports (ament_index only to find the installed file).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from heli_msgs_py.channels import ACTUATOR_CHANNELS

SERVO_RANGE_DEG = 180.0  # Arduino Servo.write range
FILE_NAME = "actuator_limits.yaml"
_KEYS = ("servo", "centre_deg", "gain_deg", "min_deg", "max_deg")


class LimitsError(ValueError):
    """Malformed or inconsistent actuator limits."""


@dataclass(frozen=True)
class ServoTravel:
    """Travel of the servo moving one model input (deg, Arduino Servo.write convention)."""

    servo: str
    centre_deg: float
    gain_deg: float  # deg per unit of U (sign = direction)
    min_deg: float
    max_deg: float

    def check(self, channel: str) -> None:
        """Raise LimitsError with a reason."""
        vals = (self.centre_deg, self.gain_deg, self.min_deg, self.max_deg)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in vals):
            raise LimitsError(f"{channel}: centre/gain/min/max must be finite numbers, got {vals}")
        if not 0.0 <= self.min_deg <= self.centre_deg <= self.max_deg <= SERVO_RANGE_DEG:
            raise LimitsError(
                f"{channel}: need 0 <= min_deg <= centre_deg <= max_deg <= {SERVO_RANGE_DEG}, "
                f"got {self.min_deg}, {self.centre_deg}, {self.max_deg}"
            )
        if not abs(self.gain_deg) >= 1e-3:
            raise LimitsError(f"{channel}: |gain_deg| must be >= 1e-3 deg per unit, got {self.gain_deg}")

    def u_range(self) -> tuple[float, float]:
        """[U_lo, U_hi] reachable inside the travel (model units)."""
        a = (self.min_deg - self.centre_deg) / self.gain_deg
        b = (self.max_deg - self.centre_deg) / self.gain_deg
        return (min(a, b), max(a, b))

    def angle_deg(self, u: float) -> float:
        """Servo angle (deg) for input ``u``, clamped to the travel."""
        return min(max(self.centre_deg + self.gain_deg * u, self.min_deg), self.max_deg)


@dataclass(frozen=True)
class ActuatorLimits:
    """Limits of U_col, U_lat, U_lon, U_ped from the servo travel (ACTUATOR_CHANNELS order)."""

    travel: Mapping[str, ServoTravel]
    lo: tuple[float, float, float, float]
    hi: tuple[float, float, float, float]

    def saturate(self, u: Sequence[float]) -> tuple[tuple[float, float, float, float], tuple[str, ...]]:
        """Clamp ``u`` (4 finite values) into [lo, hi]; return it and the channels that hit a limit.

        Raises ValueError on a wrong length or a non-finite value (never clamp NaN silently).
        """
        if len(u) != 4:
            raise ValueError(f"U must have {len(ACTUATOR_CHANNELS)} values, got {len(u)}")
        out = []
        hit: list[str] = []
        for name, x, lo, hi in zip(ACTUATOR_CHANNELS, u, self.lo, self.hi, strict=True):
            x = float(x)
            if not math.isfinite(x):
                raise ValueError(f"U_{name} must be finite, got {x}")
            if x < lo:
                x = lo
                hit.append(name)
            elif x > hi:
                x = hi
                hit.append(name)
            out.append(x)
        return (out[0], out[1], out[2], out[3]), tuple(hit)

    def as_dict(self) -> dict[str, tuple[float, float]]:
        """{channel: (lo, hi)} for docs and /diagnostics."""
        return {c: (lo, hi) for c, lo, hi in zip(ACTUATOR_CHANNELS, self.lo, self.hi, strict=True)}


def from_mapping(d: Mapping[str, Any]) -> ActuatorLimits:
    """Build from ``{channel: {servo, centre_deg, gain_deg, min_deg, max_deg}}`` (the YAML's section)."""
    if not isinstance(d, Mapping):
        raise LimitsError(f"actuator_limits must be a mapping, got {type(d).__name__}")
    missing = [c for c in ACTUATOR_CHANNELS if c not in d]
    unknown = [c for c in d if c not in ACTUATOR_CHANNELS]
    if missing or unknown:
        raise LimitsError(f"channels must be exactly {list(ACTUATOR_CHANNELS)} (missing {missing}, unknown {unknown})")
    travel: dict[str, ServoTravel] = {}
    for c in ACTUATOR_CHANNELS:
        e = d[c]
        if not isinstance(e, Mapping) or set(e) != set(_KEYS):
            raise LimitsError(f"{c}: need exactly the keys {list(_KEYS)}, got {e!r}")
        if not isinstance(e["servo"], str) or not e["servo"]:
            raise LimitsError(f"{c}.servo must be a servo name, got {e['servo']!r}")
        num = {k: e[k] for k in _KEYS[1:]}
        for k, v in num.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise LimitsError(f"{c}.{k} must be a number, got {v!r}")
        t = ServoTravel(e["servo"], *(float(num[k]) for k in _KEYS[1:]))
        t.check(c)
        travel[c] = t
    servos = [t.servo for t in travel.values()]
    if len(set(servos)) != len(servos):
        raise LimitsError(f"each input needs its own servo, got {servos}")
    rng = [travel[c].u_range() for c in ACTUATOR_CHANNELS]
    lo = tuple(r[0] for r in rng)
    hi = tuple(r[1] for r in rng)
    return ActuatorLimits(travel, lo, hi)  # type: ignore[arg-type]


def default_file() -> Path:
    """share/heli_msgs_py/config/actuator_limits.yaml (installed), else the source tree copy."""
    try:
        from ament_index_python.packages import get_package_share_directory

        p = Path(get_package_share_directory("heli_msgs_py")) / "config" / FILE_NAME
        if p.exists():
            return p
    except Exception:  # noqa: BLE001 - no ament index (plain checkout): use the source tree
        pass
    return Path(__file__).resolve().parents[1] / "config" / FILE_NAME


def load(path: str | os.PathLike | None = None) -> ActuatorLimits:
    """Load the limits (default: :func:`default_file`); LimitsError names the file and the reason."""
    from heli_msgs_py.yaml_file import YamlFileError, load_mapping

    p = Path(path) if path else default_file()
    try:
        data = load_mapping(p)
    except YamlFileError as e:
        raise LimitsError(str(e)) from None
    try:
        if not isinstance(data, Mapping) or "actuator_limits" not in data:
            raise LimitsError("missing section 'actuator_limits'")
        return from_mapping(data["actuator_limits"])
    except LimitsError as e:
        raise LimitsError(f"{p}: {e}") from None
