"""Parameter dict <-> PID gains / driver config, and the params YAML loader; no ROS.

The flat parameter names (``roll.p``, ``driver.lateral.gain``, ...) are those of pid_node
(see README.md); the node and the offline closed loop build their objects the same way.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from heli_controller.driver import DRIVEN_CHANNELS, Channel, DriverConfig
from heli_controller.pid import PidGains
from heli_msgs_py.channels import AXES
from heli_msgs_py.param_tree import flatten

# Finite physical ranges of pid_node's numeric parameters (DESIGN.md: no accepted value may kill
# the node or make its output non-finite). No +-inf anywhere: the "no clamp" default of the
# i/u clamps is the finite sentinel +-CLAMP_LIMIT.
GAIN_MAX = 1.0e3  # Kp (1/rad), Ki (1/(rad s)), Kd (s/rad); table 4.6 peaks at 50
CLAMP_LIMIT = 1.0e3  # PID units: |i_clamp_*|, |u_clamp_*| <= this; +-CLAMP_LIMIT = no clamp in practice
# (the driver limits bound the PID output to |c| <= (U limit + |offset|) / |gain|, 3.3 PID
# units for roll with the default gain 0.3, far inside CLAMP_LIMIT). The model-input limits
# (driver.collective, driver.*.min/max/offset) are the servo travel of heli_msgs_py.actuator_limits.
DRIVER_GAIN_MAX = 10.0  # |driver.*.gain|, model input per PID output unit
TIME_CONSTANT_MAX = 1.0e3  # s: tracking and derivative-filter time constants
START_TIME_MAX = 1.0e10  # s of ROS time (sim time, or system time on hardware: year 2286)
SAMPLE_PERIOD_RANGE = (1.0e-3, 1.0)  # s: 1 kHz .. 1 Hz attitude
STALE_SAMPLES_RANGE = (1, 1000)

# thesis table 4.6 (Kp, Ki, Kd) -- also in config/pid.yaml
TABLE_4_6: dict[str, tuple[float, float, float]] = {"pitch": (30.0, 0.01, 10.0), "roll": (50.0, 40.0, 10.0), "yaw": (20.0, 10.0, 50.0)}


def by_prefix(values: dict[str, Any], prefix: str) -> dict[str, Any]:
    """{'roll.p': 1} with prefix 'roll.' -> {'p': 1}."""
    return {k[len(prefix) :]: v for k, v in values.items() if k.startswith(prefix)}


def gains_of(values: dict[str, Any], axis: str, driver: DriverConfig) -> PidGains:
    """PidGains of ``axis`` from the parameter dict; the output clamp also respects the driver limits."""
    v = by_prefix(values, f"{axis}.")
    lo, hi = driver.channel(axis).pid_range()
    return PidGains(
        p=float(v["p"]),
        i=float(v["i"]),
        d=float(v["d"]),
        i_clamp_min=float(v["i_clamp_min"]),
        i_clamp_max=float(v["i_clamp_max"]),
        u_clamp_min=max(float(v["u_clamp_min"]), lo),
        u_clamp_max=min(float(v["u_clamp_max"]), hi),
        antiwindup_strategy=v["antiwindup_strategy"],
        tracking_time_constant=float(v["tracking_time_constant"]),
        error_deadband=float(v["error_deadband"]),
        derivative_filter_time_constant=float(v["derivative_filter_time_constant"]),
        derivative_on=v["derivative_on"],
        wrap=(axis == "yaw"),
        lead_time_constant=float(v["lead_time_constant"]),
        lead_ratio=float(v["lead_ratio"]),
        # yaw declares no setpoint weight (its error is wrapped): PidGains' b = 1 there
        setpoint_weight=float(v.get("setpoint_weight", PidGains.setpoint_weight)),
    )


def driver_of(values: dict[str, Any]) -> DriverConfig:
    """DriverConfig from the parameter dict."""
    chans = {
        ch: Channel(
            gain=float(values[f"driver.{ch}.gain"]),
            offset=float(values[f"driver.{ch}.offset"]),
            min=float(values[f"driver.{ch}.min"]),
            max=float(values[f"driver.{ch}.max"]),
        )
        for ch in DRIVEN_CHANNELS
    }
    return DriverConfig(collective=float(values["driver.collective"]), **chans)


def cross_check(values: dict[str, Any]) -> str | None:
    """Whole-configuration check: driver limits, clamp ordering, modes (reason or None)."""
    drv = driver_of(values)
    r = drv.validate()
    if r:
        return f"driver.{r}"
    for a in AXES:
        v = by_prefix(values, f"{a}.")
        for k in ("i_clamp", "u_clamp"):
            if v[f"{k}_min"] > v[f"{k}_max"]:
                return f"{a}.{k}_min ({v[f'{k}_min']}) > {a}.{k}_max ({v[f'{k}_max']})"
        g = gains_of(values, a, drv)
        r = g.validate()
        if r:
            if g.u_clamp_min > g.u_clamp_max:
                return f"{a}.u_clamp range does not intersect the PID range of the driver limits ({r})"
            return f"{a}.{r}"
    return None


def default_params_file(name: str = "pid.yaml") -> Path:
    """share/heli_controller/config/<name> (installed), else the source tree's copy."""
    try:
        from ament_index_python.packages import get_package_share_directory

        p = Path(get_package_share_directory("heli_controller")) / "config" / name
        if p.exists():
            return p
    except (ImportError, LookupError, ValueError):
        pass
    return Path(__file__).resolve().parents[1] / "config" / name


def load_params(*paths: str | Path) -> dict[str, Any]:
    """The controller node's parameter dict: the declared defaults (node_params.param_specs: the
    shell's and every registered controller's), then ROS params files (``/**: ros__parameters:``,
    nested or dotted names), later files overriding earlier ones as with repeated ``--params-file``.
    No path: config/pid.yaml. The files hold only what differs from the defaults."""
    from heli_controller.node_params import param_specs  # (imports the controllers, which import this module)
    from heli_msgs_py.spec import defaults

    values: dict[str, Any] = defaults(param_specs())
    for path in paths or (default_params_file(),):
        doc = yaml.safe_load(Path(path).read_text())
        (section,) = doc.values()
        values.update(flatten(section.get("ros__parameters") or {}))
    return values


def tuned_params() -> dict[str, Any]:
    """config/pid.yaml + config/pid_tuned.yaml (the gains that meet the closed-loop criterion)."""
    return load_params(default_params_file(), default_params_file("pid_tuned.yaml"))


PLANT_FILE = "lqr_plant.yaml"  # heli_controller/config: the plant model's hover linearisation (heli_model_sim.linearize)


def hover_collective() -> float:
    """U_col of the plant model's hover (the ``collective`` that heli_model_sim.linearize copied from
    belt_cpx.yaml's hover_collective into config/lqr_plant.yaml; a test keeps the file current), so a
    pid_node started by hand holds hover collective, not 0."""
    doc = yaml.safe_load(default_params_file(PLANT_FILE).read_text())
    return float(doc["collective"])
