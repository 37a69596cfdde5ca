"""SparkFun SEN-10724 raw counts <-> SI: the one conversion used by the real
interface node and by the simulated sensor (DESIGN.md errata 13-14).

Wire order of one raw sample (tables 3.1/3.2): ax, ay, az, gx, gy, gz, mx, my, mz,
decimal int16 counts in board axes.

Calibration model, per sensor s in {accel, gyro, mag} (thesis 3.3, 4.3):

    v_body = A_s @ M_s @ (raw_board - b_s)

- ``b_s``  bias in counts (accel: (max+min)/2, gyro: static mean, mag: hard iron),
- ``M_s``  3x3 matrix, SI units per count: nominal sensitivity times the per-axis
  scale correction (accel: 1/(max-bias) g/count, table 4.3) or the soft-iron
  matrix (mag, eq. 4.3),
- ``A_s``  signed permutation board axes -> body FLU axes (a parameter: FKEC.m used
  gyro [x,-y,-z], accel [-x,y,z] into its z-down gravity frame; in FLU with
  specific force the SEN-10724's own axes map with identity).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from heli_msgs_py.units import G0, RAD_PER_DEG, TESLA_PER_GAUSS

RAW_FIELDS: tuple[str, ...] = ("ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz")
SENSORS: tuple[str, ...] = ("accel", "gyro", "mag")

# Datasheet sensitivities (DESIGN.md erratum 14)
ADXL345_LSB_PER_G = 256.0  # +-2 g, full resolution off
ITG3200_LSB_PER_DPS = 14.375  # FS_SEL = 3
HMC5843_LSB_PER_GAUSS = 1300.0  # gain setting 1 (+-1.0 Ga), default

ACCEL_SI_PER_COUNT = G0 / ADXL345_LSB_PER_G  # m/s^2 per count
GYRO_SI_PER_COUNT = RAD_PER_DEG / ITG3200_LSB_PER_DPS  # rad/s per count
MAG_SI_PER_COUNT = TESLA_PER_GAUSS / HMC5843_LSB_PER_GAUSS  # T per count

NOMINAL_SI_PER_COUNT = {"accel": ACCEL_SI_PER_COUNT, "gyro": GYRO_SI_PER_COUNT, "mag": MAG_SI_PER_COUNT}

INT16_MIN, INT16_MAX = -32768, 32767


class CalibrationError(ValueError):
    """A calibration file or value is malformed."""


def to_signed16(raw: np.ndarray | int) -> np.ndarray:
    """Counts as sent (signed -32768..32767 or unsigned 0..65535) -> signed int16 values.

    Raises ValueError for values outside -32768..65535.
    """
    r = np.asarray(raw, dtype=np.int64)
    if np.any(r < INT16_MIN) or np.any(r > 65535):
        raise ValueError(f"raw count out of int16/uint16 range: {r}")
    return np.where(r > INT16_MAX, r - 65536, r)


def _vec(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise CalibrationError(f"{name} must be 3 finite numbers, got {x!r}")
    return a


def _mat(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.size == 3:
        a = np.diag(a.reshape(3))
    a = a.reshape(-1)
    if a.shape != (9,) or not np.all(np.isfinite(a)):
        raise CalibrationError(f"{name} must be a 3x3 matrix (9 numbers, row-major) or 3 diagonal numbers, got {x!r}")
    return a.reshape(3, 3)


def _axis_map(x: Any, name: str) -> np.ndarray:
    """Accept a signed permutation as 3x3 or as a list like ["x", "-y", "-z"]."""
    if isinstance(x, (list, tuple)) and len(x) == 3 and all(isinstance(s, str) for s in x):
        m = np.zeros((3, 3))
        for row, s in enumerate(x):
            s = s.strip().lower()
            sign = -1.0 if s.startswith("-") else 1.0
            axis = s.lstrip("+-")
            if axis not in ("x", "y", "z"):
                raise CalibrationError(f"{name}: bad axis {s!r}, use x, y, z with an optional sign")
            m[row, "xyz".index(axis)] = sign
    else:
        m = _mat(x, name)
    if not (np.allclose(np.abs(m).sum(axis=0), 1) and np.allclose(np.abs(m).sum(axis=1), 1) and set(np.abs(m).ravel()) <= {0.0, 1.0}):
        raise CalibrationError(f"{name} must be a signed permutation matrix, got {m.tolist()}")
    return m


def axis_map_to_list(m: np.ndarray) -> list[str]:
    """Signed permutation -> ["x", "-y", ...] (the YAML form)."""
    out = []
    for row in np.asarray(m):
        j = int(np.argmax(np.abs(row)))
        out.append(("-" if row[j] < 0 else "") + "xyz"[j])
    return out


@dataclass
class SensorCalibration:
    """Calibration of one triaxial sensor: ``v_body = axis_map @ matrix @ (raw - bias)``."""

    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))  # counts, board axes
    matrix: np.ndarray = field(default_factory=lambda: np.eye(3))  # SI per count
    axis_map: np.ndarray = field(default_factory=lambda: np.eye(3))  # board -> body

    # (matrix, axis_map, full) of the last ``full``: the product is made again only when a field
    # is given another array (held here, so its id cannot be reused; nothing edits them in place)
    _full: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def full(self) -> np.ndarray:
        """axis_map @ matrix: SI body vector per count (board axes)."""
        c = self._full
        if c is None or c[0] is not self.matrix or c[1] is not self.axis_map:
            full = self.axis_map @ self.matrix
            full.setflags(write=False)  # shared by every caller: read-only
            c = self._full = (self.matrix, self.axis_map, full)
        return c[2]

    def to_si(self, raw: np.ndarray) -> np.ndarray:
        """Counts (..., 3) board axes -> SI (..., 3) body axes."""
        return (np.asarray(raw, dtype=float) - self.bias) @ self.full.T

    def to_raw(self, si: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_si` (float counts, not rounded)."""
        return np.asarray(si, dtype=float) @ np.linalg.inv(self.full).T + self.bias


@dataclass
class Sen10724Calibration:
    """Calibration of the whole board (accel, gyro, mag)."""

    accel: SensorCalibration = field(default_factory=lambda: SensorCalibration(matrix=np.eye(3) * ACCEL_SI_PER_COUNT))
    gyro: SensorCalibration = field(default_factory=lambda: SensorCalibration(matrix=np.eye(3) * GYRO_SI_PER_COUNT))
    mag: SensorCalibration = field(default_factory=lambda: SensorCalibration(matrix=np.eye(3) * MAG_SI_PER_COUNT))

    def raw_to_si(self, raw9: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw sample(s) (..., 9) in RAW_FIELDS order -> (gyro rad/s, accel m/s^2, mag T), body FLU."""
        r = np.asarray(raw9, dtype=float)
        if r.shape[-1] != 9:
            raise ValueError(f"raw sample must have 9 values, got shape {r.shape}")
        return self.gyro.to_si(r[..., 3:6]), self.accel.to_si(r[..., 0:3]), self.mag.to_si(r[..., 6:9])

    def si_to_raw(self, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`raw_to_si`, float counts (the simulated sensor rounds and clips)."""
        return np.concatenate([self.accel.to_raw(accel), self.gyro.to_raw(gyro), self.mag.to_raw(mag)], axis=-1)

    def si_to_raw_affine(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (9, 9), b (9,)) with ``raw = A @ [accel, gyro, mag] + b`` = :meth:`si_to_raw`
        as one affine map (RAW_FIELDS order in and out), for per-sample use."""
        a = np.zeros((9, 9))
        for i, sc in enumerate((self.accel, self.gyro, self.mag)):
            a[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = np.linalg.inv(sc.full)
        return a, np.concatenate([self.accel.bias, self.gyro.bias, self.mag.bias]).astype(float)

    # --- YAML form -------------------------------------------------------------
    # sensor:
    #   bias: [bx, by, bz]            # counts
    #   scale: [sx, sy, sz]           # optional per-axis correction (accel: g/count), or
    #   matrix: [9 numbers]           # optional correction matrix (mag soft iron, eq. 4.3)
    #   units_per_count: float        # optional: SI per unit of the corrected value;
    #                                 # default: g for accel scale, datasheet otherwise
    #   axis_map: ["x", "y", "z"]     # board -> body FLU
    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Sen10724Calibration:
        """Build from the YAML mapping documented above (unknown keys rejected)."""
        out = cls()
        unknown = set(d) - set(SENSORS)
        if unknown:
            raise CalibrationError(f"unknown calibration section(s) {sorted(unknown)}; expected {list(SENSORS)}")
        for s in SENSORS:
            if s not in d:
                continue
            sec = dict(d[s] or {})
            bad = set(sec) - {"bias", "scale", "matrix", "units_per_count", "axis_map"}
            if bad:
                raise CalibrationError(f"{s}: unknown key(s) {sorted(bad)}")
            if "scale" in sec and "matrix" in sec:
                raise CalibrationError(f"{s}: give either scale or matrix, not both")
            if "scale" in sec:
                corr = np.diag(_vec(sec["scale"], f"{s}.scale"))
                default_upc = G0 if s == "accel" else NOMINAL_SI_PER_COUNT[s]
            elif "matrix" in sec:
                corr = _mat(sec["matrix"], f"{s}.matrix")
                default_upc = NOMINAL_SI_PER_COUNT[s]
            else:
                corr = np.eye(3)
                default_upc = NOMINAL_SI_PER_COUNT[s]
            upc = float(sec.get("units_per_count", default_upc))
            if not math.isfinite(upc) or upc <= 0:
                raise CalibrationError(f"{s}.units_per_count must be > 0, got {upc}")
            cal = SensorCalibration(
                bias=_vec(sec.get("bias", [0, 0, 0]), f"{s}.bias"),
                matrix=corr * upc,
                axis_map=_axis_map(sec.get("axis_map", ["x", "y", "z"]), f"{s}.axis_map"),
            )
            if abs(np.linalg.det(cal.matrix)) < 1e-30:
                raise CalibrationError(f"{s}: calibration matrix is singular")
            setattr(out, s, cal)
        return out

    def to_dict(self) -> dict[str, Any]:
        """YAML mapping (matrix form, SI per count), loadable by :meth:`from_dict`."""
        return {
            s: {
                "bias": [float(x) for x in getattr(self, s).bias],
                "matrix": [float(x) for x in getattr(self, s).matrix.reshape(9)],
                "units_per_count": 1.0,
                "axis_map": axis_map_to_list(getattr(self, s).axis_map),
            }
            for s in SENSORS
        }

    @classmethod
    def load_yaml(cls, path: str | Path, key: str | None = "calibration") -> Sen10724Calibration:
        """Load from a YAML file; ``key`` selects a sub-mapping (None: the whole file). CalibrationError
        (one line naming the file) for an unusable file (heli_msgs_py.yaml_file: size cap, safe
        loader) or content."""
        from heli_msgs_py.yaml_file import YamlFileError, load_mapping, one_line

        try:
            data = load_mapping(path)
        except YamlFileError as e:
            raise CalibrationError(str(e)) from None
        if key is not None:
            if not isinstance(data.get(key), Mapping):
                raise CalibrationError(f"{path}: no '{key}' mapping")
            data = data[key]
        try:
            return cls.from_dict(data)
        except (TypeError, ValueError) as e:
            raise CalibrationError(f"{path}: {one_line(e)}") from None

    def save_yaml(self, path: str | Path, key: str | None = "calibration", header: str = "") -> None:
        """Write the YAML form (``key`` wraps it in a mapping)."""
        import yaml

        data: dict[str, Any] = self.to_dict()
        if key is not None:
            data = {key: data}
        with open(path, "w", encoding="utf-8") as f:
            if header:
                for line in header.splitlines():
                    f.write(f"# {line}\n")
            yaml.safe_dump(data, f, sort_keys=False)
