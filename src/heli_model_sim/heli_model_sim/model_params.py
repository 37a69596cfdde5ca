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
from typing import Any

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


# YAML layout: section -> key -> (field name, kind). kind: "f" float, "v3" 3 floats, "v6", "deg".
_LAYOUT: dict[str, dict[str, tuple[str, str]]] = {
    "environment": {
        "g": ("g", "f"),
        "air_density": ("air_density", "f"),
        "earth_field_total_T": ("earth_field_total", "f"),
        "earth_field_inclination_deg": ("earth_field_inclination", "deg"),
        "earth_field_declination_deg": ("earth_field_declination", "deg"),
        "rig_heading_deg": ("rig_heading", "deg"),
    },
    "body": {
        "mass": ("mass", "f"),
        "cg": ("cg", "v3"),
        "inertia_cg": ("inertia_cg", "v6"),
        "rig_inertia": ("rig_inertia", "v3"),
        "imu_position": ("imu_position", "v3"),
    },
    "main_rotor": {
        "radius": ("rotor_radius", "f"),
        "chord": ("blade_chord", "f"),
        "blades": ("blades", "f"),
        "lift_slope": ("lift_slope", "f"),
        "speed": ("rotor_speed", "f"),
        "hub": ("main_hub", "v3"),
        "drag_a": ("drag_a", "f"),
        "drag_b": ("drag_b", "f"),
        "hub_stiffness": ("hub_stiffness", "f"),
        "spin_inertia": ("spin_inertia", "f"),
        "hover_collective": ("hover_collective", "f"),
        "stall_pitch_deg": ("stall_pitch", "deg"),
    },
    "tail_rotor": {"hub": ("tail_hub", "v3"), "thrust_max": ("tail_thrust_max", "f")},
    "flapping": {
        "tau_f": ("tau_f", "f"),
        "tau_s": ("tau_s", "f"),
        "A_lon": ("a_lon", "f"),
        "A_c": ("a_c", "f"),
        "B_lat": ("b_lat", "f"),
        "B_d": ("b_d", "f"),
        "C_lon": ("c_lon", "f"),
        "D_lat": ("d_lat", "f"),
        "stop_deg": ("flap_stop", "deg"),
    },
    "friction": {
        "coulomb": ("coulomb", "v3"),
        "viscous": ("viscous", "v3"),
        "coulomb_smoothing": ("coulomb_smoothing", "f"),
    },
}

_POSITIVE = {"g", "air_density", "mass", "rotor_radius", "blade_chord", "blades", "lift_slope", "tau_f", "tau_s", "coulomb_smoothing",
             "stall_pitch", "tail_thrust_max", "flap_stop"}
_NONNEG = {"earth_field_total", "rotor_speed", "drag_a", "drag_b", "hub_stiffness", "spin_inertia"}


def _num(x: Any, where: str) -> float:
    if isinstance(x, bool):
        raise ModelParamsError(f"{where}: expected a number, got {x!r}")
    try:
        v = float(x)
    except (TypeError, ValueError) as e:
        raise ModelParamsError(f"{where}: expected a number, got {x!r}") from e
    if not math.isfinite(v):
        raise ModelParamsError(f"{where}: must be finite, got {x!r}")
    return v


def params_from_dict(d: Mapping[str, Any]) -> ModelParams:
    """Build :class:`ModelParams` from the nested YAML mapping; every key is required."""
    unknown_sections = set(d) - set(_LAYOUT)
    if unknown_sections:
        raise ModelParamsError(f"unknown section(s) {sorted(unknown_sections)}; expected {list(_LAYOUT)}")
    kw: dict[str, Any] = {}
    for sec, keys in _LAYOUT.items():
        sd = d.get(sec)
        if not isinstance(sd, Mapping):
            raise ModelParamsError(f"missing section '{sec}'")
        unknown = set(sd) - set(keys)
        if unknown:
            raise ModelParamsError(f"{sec}: unknown key(s) {sorted(unknown)}")
        for key, (name, kind) in keys.items():
            where = f"{sec}.{key}"
            if key not in sd:
                raise ModelParamsError(f"missing {where}")
            v = sd[key]
            if kind in ("v3", "v6"):
                n = 3 if kind == "v3" else 6
                if not isinstance(v, (list, tuple)) or len(v) != n:
                    raise ModelParamsError(f"{where}: expected {n} numbers, got {v!r}")
                kw[name] = tuple(_num(x, where) for x in v)
            elif kind == "deg":
                kw[name] = math.radians(_num(v, where))
            else:
                kw[name] = _num(v, where)
            if name in _POSITIVE and kw[name] <= 0:
                raise ModelParamsError(f"{where}: must be > 0, got {v!r}")
            if name in _NONNEG and kw[name] < 0:
                raise ModelParamsError(f"{where}: must be >= 0, got {v!r}")
            if name in ("coulomb", "viscous", "rig_inertia") and min(kw[name]) < 0:
                raise ModelParamsError(f"{where}: must be >= 0, got {v!r}")
    assert set(kw) == {f.name for f in fields(ModelParams)}
    return ModelParams(**kw)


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
    """Load the model parameters (default: the Belt CPX file of this package)."""
    import yaml

    p = Path(path) if path else default_model_file()
    with open(p, encoding="utf-8") as f:
        data = yaml.safe_load(f) or {}
    try:
        return params_from_dict(data)
    except ModelParamsError as e:
        raise ModelParamsError(f"{p}: {e}") from None
