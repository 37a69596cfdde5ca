"""ROS parameter declaration with validation (DESIGN.md: validated in an
on-set-parameters callback that rejects bad values with a reason).

Each node lists :class:`Param` specs; :func:`declare` declares them with
descriptors and installs one callback that checks every changed value and the
cross-parameter rule of the node, then hands accepted changes to the node.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

Check = Callable[[Any], "str | None"]  # returns a reason when the value is bad


@dataclass(frozen=True)
class Param:
    """One ROS parameter: name, default (its type fixes the ROS type), description, check."""

    name: str
    default: Any
    description: str = ""
    check: Check | None = None
    read_only: bool = False


def finite(v: Any) -> str | None:
    """Reject NaN/inf (in scalars and lists)."""
    vals = v if isinstance(v, (list, tuple)) else [v]
    for x in vals:
        if isinstance(x, float) and not math.isfinite(x):
            return f"must be finite, got {x}"
    return None


def nonneg(v: Any) -> str | None:
    """Finite and >= 0."""
    return finite(v) or (None if float(v) >= 0 else f"must be >= 0, got {v}")


def positive(v: Any) -> str | None:
    """Finite and > 0."""
    return finite(v) or (None if float(v) > 0 else f"must be > 0, got {v}")


def in_range(lo: float, hi: float) -> Check:
    """Finite and in [lo, hi]."""

    def _c(v: Any) -> str | None:
        return finite(v) or (None if lo <= float(v) <= hi else f"must be in [{lo}, {hi}], got {v}")

    return _c


def one_of(*choices: str) -> Check:
    """One of the given strings."""

    def _c(v: Any) -> str | None:
        return None if v in choices else f"must be one of {list(choices)}, got {v!r}"

    return _c


def length(n: int, each: Check | None = finite) -> Check:
    """A list of exactly ``n`` values, each passing ``each``."""

    def _c(v: Any) -> str | None:
        if len(v) != n:
            return f"must have {n} values, got {len(v)}"
        for x in v:
            r = each(x) if each else None
            if r:
                return r
        return None

    return _c


def declare(
    node: Node,
    specs: Sequence[Param],
    on_change: Callable[[dict[str, Any]], None] | None = None,
    cross_check: Callable[[dict[str, Any]], str | None] | None = None,
) -> dict[str, Any]:
    """Declare ``specs`` on ``node``, validate initial values, install the set callback.

    ``cross_check`` gets the full would-be parameter dict and may return a reason
    (e.g. "roll.u_clamp_min > roll.u_clamp_max"). ``on_change`` gets the accepted
    changes. Returns the current values. Raises ValueError on a bad initial value
    (a bad params file), with the reason.
    """
    by_name = {p.name: p for p in specs}
    for p in specs:
        node.declare_parameter(p.name, p.default, ParameterDescriptor(description=p.description, read_only=p.read_only))
    values = {p.name: node.get_parameter(p.name).value for p in specs}
    for name, v in values.items():
        reason = _check(by_name[name], v)
        if reason:
            raise ValueError(f"parameter {name}: {reason}")
    if cross_check:
        reason = cross_check(values)
        if reason:
            raise ValueError(reason)

    def _cb(params: list[Parameter]) -> SetParametersResult:
        new = dict(values)
        changed: dict[str, Any] = {}
        for prm in params:
            spec = by_name.get(prm.name)
            if spec is None:
                continue  # parameters we do not own (use_sim_time, ...)
            reason = _check(spec, prm.value)
            if reason:
                return SetParametersResult(successful=False, reason=f"{prm.name}: {reason}")
            new[prm.name] = prm.value
            changed[prm.name] = prm.value
        if cross_check:
            reason = cross_check(new)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        values.update(changed)
        if on_change and changed:
            on_change(changed)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(_cb)
    return values


def _check(spec: Param, v: Any) -> str | None:
    if v is None:
        return "has no value"
    if spec.check is None:
        return finite(v) if isinstance(v, float) else None
    try:
        return spec.check(v)
    except (TypeError, ValueError) as e:
        return f"invalid value {v!r}: {e}"


def values_by_prefix(values: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """{'roll.p': 1, 'pitch.p': 2} with prefix 'roll.' -> {'p': 1}."""
    return {k[len(prefix) :]: v for k, v in values.items() if k.startswith(prefix)}


def names(specs: Iterable[Param]) -> list[str]:
    """Names of the specs."""
    return [p.name for p in specs]
