"""The controller role: one small interface, implementations chosen by ``controller.type``; no ROS.

    ctl = make_controller(values)        # values: the flat parameter dict of the controller node
    ctl.reset()
    u = ctl.update(ref_rpy, rpy, rates, dt)   # -> (U_col, U_lat, U_lon, U_ped), model inputs
    ctl.state_values()                   # this sample's per-axis state, channels.pid_state_names() order
    ctl.configure(values)                # live parameter change (bumpless), after check(values) passed

Angles are FLU ZYX (rad), rates FLU body rates (rad/s), dt in s. The controller node
(controller_node.py) and the offline closed loop (heli_bringup.closed_loop) drive the same
objects. Adding a controller = one module with a class of this shape + an entry in
:data:`REGISTRY` + its config block (``<type>.*`` parameters in :meth:`specs`, config/pid.yaml).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

Outputs = tuple[float, float, float, float]  # U_col, U_lat, U_lon, U_ped (ACTUATOR_CHANNELS order)


@dataclass(frozen=True)
class Spec:
    """One parameter of a controller's config block, without ROS (the node turns it into a
    heli_msgs_py.params.Param): numeric ones have the finite range [lo, hi] (each element of
    a list), strings a set of choices."""

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False


@runtime_checkable
class Controller(Protocol):
    """An attitude controller: FLU reference, attitude and body rates in, model inputs out."""

    uses_rates: bool  # False: the node need not wait for the body rates of a sample

    def reset(self) -> None:
        """Forget the dynamic state (integrators, derivative history, observer)."""

    def update(self, ref_rpy: Sequence[float], rpy: Sequence[float], rates: Sequence[float], dt: float) -> Outputs:
        """One sample -> (U_col, U_lat, U_lon, U_ped). Raises NonFiniteOutput (then reset) or ValueError."""

    def state_values(self) -> list[float]:
        """The last sample's state, 8 values per axis (channels.PID_STATE_FIELDS: reference,
        measurement, error, p, i, d, output, saturated)."""

    def configure(self, values: dict[str, Any]) -> None:
        """Apply a changed parameter dict (already accepted by :meth:`check`)."""


class ControllerClass(Protocol):
    """What the registry needs of an implementation's class."""

    def __call__(self, values: dict[str, Any]) -> Controller: ...
    def specs(self) -> list[Spec]: ...
    def check(self, values: dict[str, Any]) -> str | None: ...


# controller.type -> (module, class). Imported on first use (the LQR pulls in scipy).
REGISTRY: dict[str, tuple[str, str]] = {
    "pid": ("heli_controller.pid_controller", "PidController"),
    "lqr": ("heli_controller.lqr", "LqrController"),
}
CONTROLLER_TYPES: tuple[str, ...] = tuple(REGISTRY)


class NonFiniteOutput(ArithmeticError):
    """A command or state value of this sample is NaN or infinite (nothing may be published)."""


def controller_class(name: str) -> Any:
    """The class registered as ``name``; ValueError naming the known types otherwise."""
    if name not in REGISTRY:
        raise ValueError(f"controller.type must be one of {list(CONTROLLER_TYPES)}, got {name!r}")
    mod, cls = REGISTRY[name]
    return getattr(importlib.import_module(mod), cls)


def make_controller(values: dict[str, Any]) -> Controller:
    """The controller ``values['controller.type']`` (default 'pid') configured from ``values``."""
    name = values.get("controller.type", "pid")
    cls = controller_class(name)
    reason = cls.check(values)
    if reason:
        raise ValueError(reason)
    return cls(values)


def all_specs() -> list[Spec]:
    """The config blocks of every registered controller (the node declares them all, so one
    params file serves every type)."""
    out: list[Spec] = []
    for name in CONTROLLER_TYPES:
        out += controller_class(name).specs()
    return out


def check(values: dict[str, Any]) -> str | None:
    """Cross-parameter check of the configured controller type (a reason, or None)."""
    try:
        cls = controller_class(values.get("controller.type", "pid"))
    except ValueError as e:
        return str(e)
    return cls.check(values)

