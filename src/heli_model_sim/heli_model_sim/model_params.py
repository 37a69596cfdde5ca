"""Physical parameters of the helicopter-on-gimbal model, loaded from YAML (no ROS).

All values SI. Geometry is given in the thesis' body frame at the pivot (O_1 axes,
origin at the joint centre): x forward, y right, z DOWN (section 3.6). The YAML file
(``config/belt_cpx.yaml``) documents where every value comes from.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

Vec3 = tuple[float, float, float]


class ModelParamsError(ValueError):
    """A model parameter file is malformed (unknown key, wrong size, non-finite, out of range)."""


@dataclass(frozen=True)
class ModelParams:
    """Flat parameter set of :class:`heli_model_sim.model.HeliModel` (SI units)."""

    # environment
    g: float
    air_density: float  # rho, kg/m^3
    earth_field_total: float  # T
    earth_field_inclination: float  # rad, positive = field points down (NED)
    earth_field_declination: float  # rad, east of true north
    rig_heading: float  # rad, azimuth of the rig x axis from true north
    # body (helicopter + moving gimbal parts)
    mass: float  # kg
    cg: Vec3  # m, pivot -> CG, body FRD
    inertia_cg: tuple[float, float, float, float, float, float]  # Ixx Iyy Izz Ixy Ixz Iyz about CG, kg m^2
    rig_inertia: Vec3  # kg m^2, moving gimbal parts about the pivot (diagonal)
    imu_position: Vec3  # m, pivot -> IMU, body FRD
    # main rotor
    rotor_radius: float  # R, m
    blade_chord: float  # c, m
    blades: float  # B
    lift_slope: float  # a, 1/rad
    rotor_speed: float  # Omega, rad/s (about body +z, i.e. clockwise seen from above)
    main_hub: Vec3  # m, pivot -> main rotor hub, body FRD
    drag_a: float  # A_Q,MR in Q = A T^1.5 + B (eq. 3.26)
    drag_b: float  # B_Q,MR, N m
    hub_stiffness: float  # K_beta, N m/rad
    spin_inertia: float  # kg m^2, parts rigidly spinning with the shaft (gyroscopic torque)
    hover_collective: float  # U_col that balances gravity torque at level (thesis 4.5.2)
    stall_pitch: float  # rad, collective blade pitch beyond which the lift stops growing (blade stall)
    # tail rotor
    tail_hub: Vec3  # m, pivot -> tail rotor hub, body FRD
    tail_thrust_max: float  # N, largest tail-rotor thrust either way (tail blades at their pitch stops)
    # flapping (Mettler form, DESIGN.md erratum 7)
    tau_f: float  # s, main rotor flapping time constant
    tau_s: float  # s, flybar time constant
    a_lon: float
    a_c: float
    b_lat: float
    b_d: float
    c_lon: float
    d_lat: float
    flap_stop: float  # rad, teetering-hub stop: bounds the flapping the cyclic inputs can command
    # friction per body axis, roll/pitch/yaw (eq. 3.33, erratum 11)
    coulomb: Vec3  # N m
    viscous: Vec3  # N m s/rad
    coulomb_smoothing: float  # rad/s, sign(w) ~ tanh(w / this)

    @property
    def cg_lever(self) -> float:
        """l_cg (m): distance pivot -> CG (eq. 3.31)."""
        return math.sqrt(sum(c * c for c in self.cg))

    @property
    def alpha_cg(self) -> float:
        """alpha_cg (rad): angle of pivot->CG above the body xy plane at level (eq. 3.31)."""
        return math.atan2(-self.cg[2], self.cg[0])


class _Key(NamedTuple):
    """One YAML key: the ModelParams field, its kind, its physical bounds (in the YAML's units) and why."""

    name: str
    kind: str  # "f" float, "v3" 3 floats, "v6" 6 floats, "deg" float in degrees (field in rad)
    lo: float  # every element >= lo (> lo if open_lo)
    hi: float  # every element <= hi
    why: str  # unit and the physics of the bounds
    open_lo: bool = False


def _pos(name: str, kind: str, hi: float, why: str) -> _Key:
    """A key whose values are > 0 and <= hi."""
    return _Key(name, kind, 0.0, hi, why, open_lo=True)


# YAML layout (section -> key) and the physical bounds of every number, in the file's units.
# The single place of the bounds (issue 21): a model outside them is refused by every loader
# (load_model_params, params_from_dict, HeliModel) and sysid never fits past them
# (heli_sysid.parameters clips its factor bounds to these). They are limits of what a small
# helicopter on this gimbal can physically be, far outside belt_cpx.yaml's values, so every
# model sysid writes or bench_sysid.py perturbs (+-30 %, fits x0.2-x5) lies within them.
_LAYOUT: dict[str, dict[str, _Key]] = {
    "environment": {
        "g": _Key("g", "f", 9.7, 9.9, "m/s^2; on Earth's surface 9.78 (equator) .. 9.83 (poles), less with altitude"),
        "air_density": _Key("air_density", "f", 0.5, 1.5, "kg/m^3; ISA at 6000 m 0.66 .. sea level at -30 C 1.45"),
        "earth_field_total_T": _Key("earth_field_total", "f", 0.0, 1.0e-4, "T; Earth's surface field 22-67 uT (0: no field)"),
        "earth_field_inclination_deg": _Key("earth_field_inclination", "deg", -90.0, 90.0, "deg; a dip angle"),
        "earth_field_declination_deg": _Key("earth_field_declination", "deg", -180.0, 180.0, "deg; an azimuth"),
        "rig_heading_deg": _Key("rig_heading", "deg", -360.0, 360.0, "deg; an azimuth"),
    },
    "body": {
        "mass": _pos("mass", "f", 10.0, "kg; the gimbal carries model helicopters (Belt CPX 0.67 kg)"),
        "cg": _Key("cg", "v3", -0.5, 0.5, "m; the CG lies within the rig's frame (~1 m)"),
        # diagonal (0, 1], products [-1, 1] (10 kg with a 0.3 m radius of gyration: 0.9 kg m^2);
        # the whole tensor [[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]] positive definite
        "inertia_cg": _Key("inertia_cg", "v6", -1.0, 1.0, "kg m^2; Ixx Iyy Izz > 0, tensor positive definite"),
        "rig_inertia": _Key("rig_inertia", "v3", 0.0, 1.0, "kg m^2; moving gimbal parts (80 g stage: 1.5e-4)"),
        "imu_position": _Key("imu_position", "v3", -0.5, 0.5, "m; the board sits on the rig"),
    },
    "main_rotor": {
        "radius": _pos("rotor_radius", "f", 1.0, "m; model-helicopter rotors on this rig (Belt CPX 0.30 m)"),
        "chord": _pos("blade_chord", "f", 0.2, "m; and less than the radius"),
        "blades": _Key("blades", "f", 1.0, 8.0, "count; a whole number of blades"),
        # thin-airfoil lift slope 2 pi; sysid fits it as the thrust coefficient (it absorbs errors
        # of rho, Omega, R, c): up to twice that
        "lift_slope": _pos("lift_slope", "f", 4.0 * math.pi, "1/rad; thin-airfoil 2 pi, x2 as a fitted thrust coefficient"),
        "speed": _Key("rotor_speed", "f", 0.0, 1000.0, "rad/s; model heads 1500-3500 rpm (<= 370 rad/s), tip below Mach 1"),
        "hub": _Key("main_hub", "v3", -1.0, 1.0, "m; on the rig"),
        "drag_a": _Key("drag_a", "f", 0.0, 0.1, "N m/N^1.5; momentum theory 5.5e-3 (belt_cpx), x18 = figure of merit 0.05"),
        "drag_b": _Key("drag_b", "f", 0.0, 1.0, "N m; profile drag (belt_cpx 0.037; 1 N m at 230 rad/s = 230 W of motor)"),
        "hub_stiffness": _Key("hub_stiffness", "f", 0.0, 10.0, "N m/rad; damper rubbers of a model head (belt_cpx 0.05)"),
        "spin_inertia": _Key("spin_inertia", "f", 0.0, 0.01, "kg m^2; gear, hub, grips, armature (belt_cpx 1e-5)"),
        "hover_collective": _Key("hover_collective", "f", -0.5, 0.5, "rad; inside the blades' stall pitch"),
        "stall_pitch_deg": _pos("stall_pitch", "deg", 30.0, "deg; thin sections stall at 10-16 deg"),
    },
    "tail_rotor": {
        "hub": _Key("tail_hub", "v3", -1.0, 1.0, "m; on the rig"),
        "thrust_max": _pos("tail_thrust_max", "f", 20.0, "N; belt_cpx 1.5 N (hover needs 0.11 N)"),
    },
    "flapping": {
        # >= 5 ms: the plant's RK4 step is 2 ms (sysid's 4 ms), stable for dt < 2.78 tau
        "tau_f": _Key("tau_f", "f", 0.005, 1.0, "s; identified small rotors 0.04-0.05 s; >= 5 ms for the 2-4 ms RK4 step"),
        "tau_s": _Key("tau_s", "f", 0.005, 5.0, "s; identified flybars ~0.3 s; >= 5 ms for the 2-4 ms RK4 step"),
        # |U| <= 1 is the full servo travel: more than 1 rad (57 deg) per unit is past any head's stop
        "A_lon": _Key("a_lon", "f", -1.0, 1.0, "rad/unit; full cyclic flaps less than 1 rad"),
        "A_c": _Key("a_c", "f", -3.0, 3.0, "rad/rad; flybar -> rotor mixing, identified 0.3-1"),
        "B_lat": _Key("b_lat", "f", -1.0, 1.0, "rad/unit; full cyclic flaps less than 1 rad"),
        "B_d": _Key("b_d", "f", -3.0, 3.0, "rad/rad; flybar -> rotor mixing, identified 0.3-1"),
        "C_lon": _Key("c_lon", "f", -1.0, 1.0, "rad/unit; full cyclic flaps the flybar less than 1 rad"),
        "D_lat": _Key("d_lat", "f", -1.0, 1.0, "rad/unit; full cyclic flaps the flybar less than 1 rad"),
        "stop_deg": _pos("flap_stop", "deg", 45.0, "deg; teetering-head stops ~15 deg"),
    },
    "friction": {
        "coulomb": _Key("coulomb", "v3", 0.0, 1.0, "N m; small bearings 1e-4..1e-3 (30x belt_cpx's gravity torque)"),
        "viscous": _Key("viscous", "v3", 0.0, 1.0, "N m s/rad; belt_cpx 2e-3..4e-3"),
        "coulomb_smoothing": _pos("coulomb_smoothing", "f", 1.0, "rad/s; width of the smoothed sign"),
    },
}
SPEED_OF_SOUND = 343.0  # m/s in air at 20 C: the blade tip Omega R stays below it
MAX_FILE_BYTES = 1 << 20  # a model file is ~7 kB; larger files are refused unread


def _short(x: Any, limit: int = 60) -> str:
    """repr(x), cut to ``limit`` characters (an error line stays one short line)."""
    r = repr(x)
    return r if len(r) <= limit else r[: limit - 3] + "..."


def _num(x: Any, where: str) -> float:
    if isinstance(x, bool):
        raise ModelParamsError(f"{where}: expected a number, got {_short(x)}")
    try:
        v = float(x)
    except (TypeError, ValueError, OverflowError) as e:
        raise ModelParamsError(f"{where}: expected a number, got {_short(x)}") from e
    if not math.isfinite(v):
        raise ModelParamsError(f"{where}: must be finite, got {_short(x)}")
    return v


def _yaml_value(p: ModelParams, k: _Key) -> tuple[float, ...]:
    """The field of ``k`` in ``p`` in the YAML's units, as a tuple."""
    v = getattr(p, k.name)
    vals = tuple(v) if isinstance(v, tuple) else (v,)
    return tuple(math.degrees(x) for x in vals) if k.kind == "deg" else tuple(float(x) for x in vals)


def check_physical(p: ModelParams) -> None:
    """ModelParamsError (one line, the YAML key) unless every number of ``p`` is finite and
    within its bound of ``_LAYOUT`` and the relations hold: inertia tensor about the CG
    positive definite, chord < radius, tip speed < sound, |hover collective| < stall pitch,
    a whole number of blades. (The tensor about the pivot, J_cg + m (|r|^2 I - r r^T) +
    rig, is then positive definite too: the other terms are positive semi-definite.)"""
    for sec, keys in _LAYOUT.items():
        for key, k in keys.items():
            where = f"{sec}.{key}"
            for x in _yaml_value(p, k):
                if not math.isfinite(x):
                    raise ModelParamsError(f"{where}: must be finite, got {x!r}")
                if (x <= k.lo if k.open_lo else x < k.lo) or x > k.hi:
                    lo = f"({k.lo:g}" if k.open_lo else f"[{k.lo:g}"
                    raise ModelParamsError(f"{where}: {x:g} outside {lo}, {k.hi:g}] ({k.why})")
    ixx, iyy, izz, ixy, ixz, iyz = p.inertia_cg
    if min(ixx, iyy, izz) <= 0.0:
        raise ModelParamsError(f"body.inertia_cg: Ixx, Iyy, Izz must be > 0, got {ixx:g}, {iyy:g}, {izz:g}")
    eig = np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    if eig[0] <= 0.0:
        raise ModelParamsError(f"body.inertia_cg: tensor not positive definite (principal moments "
                               f"{', '.join(f'{e:.3g}' for e in eig)} kg m^2)")
    if p.blades != round(p.blades):
        raise ModelParamsError(f"main_rotor.blades: a whole number, got {p.blades:g}")
    if p.blade_chord >= p.rotor_radius:
        raise ModelParamsError(f"main_rotor.chord: {p.blade_chord:g} m must be less than the radius {p.rotor_radius:g} m")
    if p.rotor_speed * p.rotor_radius >= SPEED_OF_SOUND:
        raise ModelParamsError(f"main_rotor.speed: tip speed {p.rotor_speed * p.rotor_radius:.4g} m/s "
                               f"(speed x radius) must stay below the speed of sound {SPEED_OF_SOUND:g} m/s")
    if abs(p.hover_collective) >= p.stall_pitch:
        raise ModelParamsError(f"main_rotor.hover_collective: |{p.hover_collective:g}| rad must be inside the stall pitch "
                               f"{p.stall_pitch:g} rad")


def bounds(section: str, key: str) -> tuple[float, float, bool]:
    """(lo, hi, lo is open) of the YAML key ``section.key``, in the file's units (the table above)."""
    k = _LAYOUT[section][key]
    return k.lo, k.hi, k.open_lo


def params_from_dict(d: Mapping[str, Any]) -> ModelParams:
    """Build :class:`ModelParams` from the nested YAML mapping; every key is required and
    the result passes :func:`check_physical`."""
    if not isinstance(d, Mapping):
        raise ModelParamsError(f"expected a mapping of sections {list(_LAYOUT)}, got a {type(d).__name__}")
    unknown_sections = set(d) - set(_LAYOUT)
    if unknown_sections:
        raise ModelParamsError(f"unknown section(s) {_short(sorted(map(str, unknown_sections)), 200)}; expected {list(_LAYOUT)}")
    kw: dict[str, Any] = {}
    for sec, keys in _LAYOUT.items():
        sd = d.get(sec)
        if not isinstance(sd, Mapping):
            raise ModelParamsError(f"missing section '{sec}'")
        unknown = set(sd) - set(keys)
        if unknown:
            raise ModelParamsError(f"{sec}: unknown key(s) {_short(sorted(map(str, unknown)), 200)}")
        for key, k in keys.items():
            where = f"{sec}.{key}"
            if key not in sd:
                raise ModelParamsError(f"missing {where}")
            v = sd[key]
            if k.kind in ("v3", "v6"):
                n = 3 if k.kind == "v3" else 6
                if not isinstance(v, (list, tuple)) or len(v) != n:
                    raise ModelParamsError(f"{where}: expected {n} numbers, got {_short(v)}")
                kw[k.name] = tuple(_num(x, where) for x in v)
            elif k.kind == "deg":
                kw[k.name] = math.radians(_num(v, where))
            else:
                kw[k.name] = _num(v, where)
    assert set(kw) == {f.name for f in fields(ModelParams)}
    p = ModelParams(**kw)
    check_physical(p)
    return p


def default_model_file() -> Path:
    """share/heli_model_sim/config/belt_cpx.yaml (installed), else the source tree copy."""
    try:
        from ament_index_python.packages import get_package_share_directory

        p = Path(get_package_share_directory("heli_model_sim")) / "config" / "belt_cpx.yaml"
        if p.exists():
            return p
    except Exception:  # noqa: BLE001 - not installed / no ament index: use the source tree
        pass
    return Path(__file__).resolve().parents[1] / "config" / "belt_cpx.yaml"


def default_config_file(name: str) -> Path:
    """Any file of share/heli_model_sim/config (installed), else the source tree copy."""
    return default_model_file().parent / name


def default_sensor_file() -> Path:
    """share/heli_model_sim/config/sen10724_sim.yaml: the simulated board's truth, noise and
    vibration (read with heli_msgs_py.sen10724_sim.load_sensor_config)."""
    return default_config_file("sen10724_sim.yaml")


def load_model_params(path: str | os.PathLike | None = None) -> ModelParams:
    """Load the model parameters (default: the Belt CPX file of this package); ModelParamsError
    (one line naming the file) for anything but a physical model: the file is refused unread
    above ``MAX_FILE_BYTES``, parsed by the safe loader without aliases
    (heli_msgs_py.yaml_file), then checked by :func:`params_from_dict`."""
    from heli_msgs_py.yaml_file import YamlFileError, load_mapping

    p = Path(path) if path else default_model_file()
    try:
        return params_from_dict(load_mapping(p, MAX_FILE_BYTES))
    except YamlFileError as e:
        raise ModelParamsError(str(e)) from None
    except ModelParamsError as e:
        raise ModelParamsError(f"{p}: {e}") from None
