"""The controller role: one small interface, implementations chosen by ``controller.type``; no ROS.

    ctl = make_controller(values)        # values: the flat parameter dict of the controller node
    ctl.reset()
    u = ctl.update(ref_rpy, rpy, rates, dt)   # -> (U_col, U_lat, U_lon, U_ped), model inputs
    ctl.state_values()                   # this sample's per-axis state, channels.pid_state_names() order
    ctl.configure(values)                # live parameter change (bumpless), after check(values) passed

Angles are FLU ZYX (rad), rates FLU body rates (rad/s), dt in s. The controller node
(controller_node.py) and the offline closed loop (heli_bringup.closed_loop) drive the same
objects. Adding a controller = one module with a class of this shape (class side:
``specs() -> list[Spec]`` with its parameters and defaults, ``check(values) -> str | None``,
``__init__(values)``) + one line in a distribution's entry-point group ``heli_rig.controllers``
(heli_msgs_py.plugins; docs/ARCHITECTURE.md "The three roles"); no edit here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

from heli_msgs_py import plugins
from heli_msgs_py.spec import Spec

Outputs = tuple[float, float, float, float]  # U_col, U_lat, U_lon, U_ped (ACTUATOR_CHANNELS order)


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


TYPE_PARAM = "controller.type"
DEFAULT_TYPE = "pid"


def types() -> tuple[str, ...]:
    """The registered controller.type names (entry-point group heli_rig.controllers), pid first."""
    return plugins.names(plugins.CONTROLLERS, first=DEFAULT_TYPE)


class NonFiniteOutput(ArithmeticError):
    """A command or state value of this sample is NaN or infinite (nothing may be published)."""


def controller_class(name: str) -> Any:
    """The class registered as ``name``; ValueError (plugins.PluginError) naming the known types otherwise."""
    return plugins.load(plugins.CONTROLLERS, name)


def make_controller(values: dict[str, Any]) -> Controller:
    """The controller ``values['controller.type']`` (default 'pid') configured from ``values``."""
    name = values.get(TYPE_PARAM, DEFAULT_TYPE)
    cls = controller_class(name)
    reason = cls.check(values)
    if reason:
        raise ValueError(reason)
    return cls(values)


def all_specs() -> list[Spec]:
    """The config blocks of every registered controller (the node declares them all, so one
    params file serves every type)."""
    out: list[Spec] = []
    for name in types():
        out += controller_class(name).specs()
    return out


def check(values: dict[str, Any]) -> str | None:
    """Cross-parameter check of the configured controller type (a reason, or None)."""
    try:
        cls = controller_class(values.get(TYPE_PARAM, DEFAULT_TYPE))
    except plugins.PluginError as e:
        return str(e)
    return cls.check(values)

