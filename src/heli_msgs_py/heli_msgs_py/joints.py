"""Gimbal joint sensors: names, the kinematic chain, the pots' calibration (pure numpy, no ROS).

Contract of ``/heli/joint_states`` (sensor_msgs/JointState, docs/INTERFACES.md "Gimbal joint
sensors"): ``name`` holds only the joints that have a sensor, of ``gimbal_yaw``, ``gimbal_pitch``,
``gimbal_roll``; ``position`` in rad; ``header.stamp`` = the stamp of the Imu sample they were read
with. A joint without a sensor is absent from the message, never zero.

Kinematic chain: base bearing (yaw, about the rig's vertical z), then the lower fork, then the
upper fork, which carries the airframe and the IMU board. With the default chain ``yaw,pitch,roll``
(lower fork = pitch about y, upper fork = roll about x) the joint angles are exactly the ZYX Euler
angles of the body (FLU, REP-103): ``R_gimbal = Rz(yaw) Ry(pitch) Rx(roll)``, the convention of
:mod:`heli_msgs_py.quaternion`. A rig built the other way round (parameter ``joints.chain``, e.g.
``yaw,roll,pitch``) gives ``Rz(yaw) Rx(roll) Ry(pitch)``: the same joint names, another Euler
sequence. Joint signs are the FLU ones (pitch > 0 nose down, yaw > 0 to the left).

The IMU board sits on the upper fork with a small mounting rotation ``R_mount`` (board in the
fork frame): ``R_board = R_gimbal @ R_mount``. The board's attitude is what the estimator
estimates. A rotation of the board about the last joint's axis cannot be told from that pot's
offset by gravity (``Rx(roll + d) = Rx(roll) Rx(d)``): the calibration puts it into that pot's
offset and the mounting rotation keeps the other two components.

Wire (serial sample line, protocol.parse_sample): the optional trailing fields are raw 10-bit
counts of A0, A1, A2 = pitch, roll, yaw pots (:data:`ADC_JOINTS`), the first ``n`` of them.

A pot's calibration maps counts to rad: ``angle = sum_i coeffs[i] * u**i`` with
``u = counts / ADC_MAX - 0.5`` (wiper fraction from mid travel), a low-order polynomial.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from heli_msgs_py.spec import Spec, in_range, length

JOINT_NAMES: tuple[str, ...] = ("gimbal_yaw", "gimbal_pitch", "gimbal_roll")  # message order
ADC_JOINTS: tuple[str, ...] = ("gimbal_pitch", "gimbal_roll", "gimbal_yaw")  # wire order: A0, A1, A2
AXES: dict[str, str] = {"yaw": "z", "pitch": "y", "roll": "x"}  # joint -> body axis it turns about
DEFAULT_CHAIN: tuple[str, str, str] = ("yaw", "pitch", "roll")
ADC_BITS = 10  # ATmega2560 analogRead
ADC_MAX = (1 << ADC_BITS) - 1  # 1023
ADC_VREF = 5.0  # V, AVcc reference
MAX_POLY_ORDER = 5


def short(name: str) -> str:
    """``gimbal_pitch`` -> ``pitch``."""
    return name.removeprefix("gimbal_")


def parse_chain(text: str | Sequence[str]) -> tuple[str, str, str]:
    """``"yaw,pitch,roll"`` (base first) -> a tuple; ValueError unless a permutation of the three."""
    parts = [p.strip().lower() for p in (text.split(",") if isinstance(text, str) else text)]
    if sorted(parts) != sorted(AXES):
        raise ValueError(f"joints.chain must name yaw, pitch and roll once each, base first (e.g. 'yaw,pitch,roll'), got {text!r}")
    return tuple(parts)  # type: ignore[return-value]


def axis_rotation(axis: str, angle: np.ndarray | float) -> np.ndarray:
    """Rotation matrix (..., 3, 3) by ``angle`` rad about body ``axis`` x|y|z."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    if axis == "x":
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == "y":
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    elif axis == "z":
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    else:
        raise ValueError(f"axis must be x, y or z, got {axis!r}")
    return np.moveaxis(np.array(rows, dtype=float), (0, 1), (-2, -1))


def gimbal_matrix(angles: Mapping[str, np.ndarray | float], chain: Sequence[str] = DEFAULT_CHAIN) -> np.ndarray:
    """Upper-fork frame in the rig frame, (..., 3, 3), from joint angles (rad) keyed yaw/pitch/roll
    or gimbal_*; a missing joint counts as 0 (callers that must not assume that use :func:`tilt`)."""
    r = None
    for j in chain:
        a = angles.get(j, angles.get(f"gimbal_{j}", 0.0))
        m = axis_rotation(AXES[j], a)
        r = m if r is None else r @ m
    assert r is not None
    return r


def board_matrix(angles: Mapping[str, np.ndarray | float], chain: Sequence[str] = DEFAULT_CHAIN,
                 mount: np.ndarray | None = None) -> np.ndarray:
    """Board (IMU body) in the rig frame: ``R_gimbal @ R_mount`` (mount None: identity)."""
    r = gimbal_matrix(angles, chain)
    return r if mount is None else r @ np.asarray(mount, dtype=float)


def joint_angles(r: np.ndarray, chain: Sequence[str] = DEFAULT_CHAIN) -> dict[str, np.ndarray]:
    """Inverse of :func:`gimbal_matrix`: joint angles (rad, keyed yaw/pitch/roll) of the upper-fork
    rotation(s) ``r`` (..., 3, 3), the middle joint in [-pi/2, pi/2] (a gimbal's forks never reach it)."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(r, dtype=float)
    seq = "".join(AXES[j].upper() for j in chain)  # intrinsic, base first
    e = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_euler(seq)
    return {j: e[:, i].reshape(r.shape[:-2]) for i, j in enumerate(chain)}


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """ZYX [roll, pitch, yaw] (rad) -> rotation matrix (the mounting rotation's parameter form)."""
    return gimbal_matrix({"roll": rpy[0], "pitch": rpy[1], "yaw": rpy[2]}, DEFAULT_CHAIN)


def tilt(r: np.ndarray) -> np.ndarray:
    """Gravity-visible part of attitude(s) ``r`` (..., 3, 3): the rig's up axis in body axes (..., 3)."""
    return np.asarray(r, dtype=float)[..., 2, :]


def tilt_error(r_a: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """Angle (rad) between the up axes of two attitudes: the tilt error, blind to yaw."""
    a, b = tilt(r_a), tilt(r_b)
    return np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0))


@dataclass(frozen=True)
class PotCalibration:
    """Counts -> rad of one pot: ``angle = sum coeffs[i] u^i``, ``u = counts/ADC_MAX - 0.5``."""

    coeffs: tuple[float, ...] = (0.0, math.radians(300.0) * ADC_MAX / (ADC_MAX + 1))  # rad; default: the nominal 300 deg pot
    # centred at 0 read by analogRead (counts = floor(1024 x): mean count 1024 x - 0.5)
    rail_margin: int = 2  # counts: a reading within this of 0 or ADC_MAX is a rail (open pot, wiper dropout)
    accuracy_rad: float = float("nan")  # 1-sigma accuracy the calibration found (residual), NaN: unknown

    def __post_init__(self) -> None:
        if not 1 <= len(self.coeffs) - 1 <= MAX_POLY_ORDER:
            raise ValueError(f"pot calibration needs 2..{MAX_POLY_ORDER + 1} coefficients, got {len(self.coeffs)}")
        if not all(math.isfinite(c) for c in self.coeffs):
            raise ValueError(f"pot calibration coefficients must be finite, got {self.coeffs}")
        if not 0 <= self.rail_margin < ADC_MAX // 4:
            raise ValueError(f"rail_margin must be 0..{ADC_MAX // 4 - 1} counts, got {self.rail_margin}")

    def to_rad(self, counts: np.ndarray | float) -> np.ndarray | float:
        """Calibrated angle (rad) of raw count(s)."""
        u = np.asarray(counts, dtype=float) / ADC_MAX - 0.5
        out = self.coeffs[-1] + u * 0.0  # Horner, as numpy.polynomial.polynomial.polyval (whose lazy import cost
        for c in self.coeffs[-2::-1]:  # 35 ms on the first sample of interface_node's reader thread at load 15)
            out = c + out * u
        return float(out) if np.ndim(out) == 0 else out

    def at_rail(self, counts: np.ndarray | int) -> np.ndarray | bool:
        """True where a reading sits at a rail (never a valid joint angle: the travel keeps off them)."""
        c = np.asarray(counts)
        out = (c <= self.rail_margin) | (c >= ADC_MAX - self.rail_margin)
        return bool(out) if np.ndim(out) == 0 else out

    @property
    def offset_rad(self) -> float:
        """Angle (rad) read at mid travel (u = 0)."""
        return float(self.coeffs[0])

    @property
    def gain_rad_per_count(self) -> float:
        """Slope at mid travel, rad per count."""
        return float(self.coeffs[1]) / ADC_MAX


@dataclass(frozen=True)
class JointConfig:
    """Which joints have sensors, the chain, the calibrations and the board mounting."""

    n_fields: int = 0  # trailing ADC fields on the wire (0..3): the first n of ADC_JOINTS
    chain: tuple[str, str, str] = DEFAULT_CHAIN
    pots: tuple[PotCalibration, ...] = ()  # one per present joint, ADC_JOINTS order
    mount_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad, board in the upper-fork frame (ZYX)

    @property
    def present(self) -> tuple[str, ...]:
        """Joint names with a sensor, wire order."""
        return ADC_JOINTS[: self.n_fields]

    def to_rad(self, counts: Sequence[int]) -> dict[str, float]:
        """Calibrated angles of the present joints (rad) from their raw counts (wire order)."""
        return {n: float(p.to_rad(c)) for n, p, c in zip(self.present, self.pots, counts, strict=True)}


def _chain_check(v: object) -> str | None:
    try:
        parse_chain(str(v))
    except ValueError as e:
        return str(e)
    return None


COEFF_RANGE = in_range(-100.0, 100.0)  # rad per u^i: published in the descriptor (a 300 deg pot: c1 = 5.2)


def _coeffs_check(v: object) -> str | None:
    bad = COEFF_RANGE(v)
    if bad:
        return bad
    try:
        PotCalibration(tuple(float(c) for c in v))  # type: ignore[union-attr]
    except (TypeError, ValueError) as e:
        return str(e)
    return None


_coeffs_check.each = COEFF_RANGE  # type: ignore[attr-defined]  # spec.range_of: the elements' range


def specs(prefix: str = "joints") -> list[Spec]:
    """The ``joints.*`` parameters (interface_node, plant_node), the start-up set."""
    default = PotCalibration()
    out = [
        Spec(f"{prefix}.chain", ",".join(DEFAULT_CHAIN), "gimbal joints base first (yaw,pitch,roll: the ZYX Euler angles)",
             _chain_check, read_only=True),
        Spec(f"{prefix}.mount_rpy", [0.0, 0.0, 0.0], "rad, ZYX rotation of the IMU board in the upper-fork frame",
             length(3, in_range(-0.5, 0.5)), read_only=True),
    ]
    for n in ADC_JOINTS:
        out += [
            Spec(f"{prefix}.{n}.coeffs", list(default.coeffs), f"{short(n)} pot counts -> rad: sum c_i u^i, u = counts/1023 - 0.5",
                 _coeffs_check, read_only=True),
            Spec(f"{prefix}.{n}.rail_margin", default.rail_margin, f"{short(n)} pot: counts within this of a rail are faults",
                 in_range(0, 200), read_only=True),
            Spec(f"{prefix}.{n}.accuracy_deg", 0.0, f"{short(n)} pot: calibrated 1-sigma accuracy, deg (0 = unknown)",
                 in_range(0.0, 90.0), read_only=True),
        ]
    return out


def config_from_values(values: Mapping[str, object], n_fields: int, prefix: str = "joints") -> JointConfig:
    """A :class:`JointConfig` from a parameter dict (keys of :func:`specs_values`); ValueError if bad."""
    if not 0 <= int(n_fields) <= len(ADC_JOINTS):  # type: ignore[call-overload]
        raise ValueError(f"joint_fields must be 0..{len(ADC_JOINTS)}, got {n_fields}")
    n = int(n_fields)  # type: ignore[call-overload]
    chain = parse_chain(str(values.get(f"{prefix}.chain", ",".join(DEFAULT_CHAIN))))
    mount = tuple(float(x) for x in values.get(f"{prefix}.mount_rpy", (0.0, 0.0, 0.0)))  # type: ignore[union-attr]
    if len(mount) != 3:
        raise ValueError(f"{prefix}.mount_rpy must be 3 angles (rad), got {mount}")
    pots = []
    for name in ADC_JOINTS[:n]:
        d = PotCalibration()
        acc = float(values.get(f"{prefix}.{name}.accuracy_deg", 0.0))  # type: ignore[arg-type]
        pots.append(PotCalibration(tuple(float(c) for c in values.get(f"{prefix}.{name}.coeffs", d.coeffs)),  # type: ignore[union-attr]
                                   int(values.get(f"{prefix}.{name}.rail_margin", d.rail_margin)),  # type: ignore[call-overload]
                                   math.radians(acc) if acc > 0 else float("nan")))
    return JointConfig(n, chain, tuple(pots), mount)  # type: ignore[arg-type]
