"""ROS parameter declaration with validation (DESIGN.md: validated in an
on-set-parameters callback that rejects bad values with a reason).

Each node lists :class:`Param` specs; :func:`declare` declares them with
descriptors (description, read-only flag, the finite range of an :func:`in_range`
check as FloatingPointRange / IntegerRange) and installs three callbacks:
- pre-set: an integer given for a double parameter becomes that double (ROS users type
  ``-p roll.p:=30`` and ``param set /heli/pid roll.p 30``), and so does a string of numbers
  (the ros2 CLI's YAML typing turns ``1e-06`` into a string: :func:`coerce`); the same
  coercion applies to command-line and params-file overrides before declaration;
- on-set: checks every changed value and the node's cross-parameter rule, rejecting with
  a one-line reason; nothing is changed there. It also applies the run-time policy: the
  start-up set (:func:`startup_names`: the specs marked ``read_only``, which rclpy itself
  refuses at run time, and rclpy's own ``use_sim_time``, refused here with
  :data:`STARTUP_RCLPY`'s reason) takes values at start-up only (``--ros-args -p``, a params
  file); setting one to the value it has is no change and passes (a dump loaded back);
- post-set: hands the accepted changes to the node (side effects: timers, gains); a value set
  to what it already is is no change (a dump loaded back into the running node changes nothing).
Non-finite values are rejected for every numeric parameter, so ``ros2 param dump`` ->
``ros2 param load`` round-trips (no ``.inf`` strings). A bad initial value or type (a bad
params file or ``-p``) raises ValueError with the reason, which executor.run prints as one line.
"""

from __future__ import annotations

import array
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from heli_msgs_py.spec import (
    SEQUENCES,
    Check,
    Range,
    Spec,
    finite,
    frame_id,
    in_range,
    is_numeric,
    length,
    missing_ranges,
    names,
    nonneg,
    one_of,
    positive,
    range_of,
    text,
)

# the spec format and its checks live in heli_msgs_py.spec (pure); re-exported here for the node shells
__all__ = ["SEQUENCES", "Check", "Param", "Range", "Spec", "coerce", "declare", "descriptor", "finite", "frame_id", "in_range",
           "is_numeric", "length", "missing_ranges", "names", "nonneg", "one_of", "positive", "range_of", "runtime_refusal", "same_value",
           "startup_names", "text"]
Param = Spec  # one ROS parameter: the one spec format (name, default, description, check, read_only)


# rclpy's own parameters in the start-up set (DESIGN.md: changeable at run time except a start-up
# set, listed in docs/INTERFACES.md): rclpy declares them, so the on-set callback refuses a
# change with this reason (the nodes' own start-up parameters say read_only in their descriptor)
STARTUP_RCLPY: dict[str, str] = {
    "use_sim_time": "set at start-up only (--ros-args -p use_sim_time:=true or a params file): switching the "
    "node's clock at run time makes every stamp look years old or a jump back in time, which stops the loop",
}
STARTUP_OTHER = "set at start-up only (rclpy's own parameter)"


def startup_names(specs: Iterable[Param]) -> list[str]:
    """The start-up set of a node with ``specs``: its read-only specs and rclpy's
    :data:`STARTUP_RCLPY` (refused at run time with a reason; everything else is live)."""
    return sorted({p.name for p in specs if p.read_only} | set(STARTUP_RCLPY))


def runtime_refusal(name: str, current: Any, new: Any) -> str | None:
    """Why setting rclpy's own parameter ``name`` (not one of the node's specs) from
    ``current`` to ``new`` at run time is refused; None for the same value (no change)."""
    if same_value(current, new):
        return None
    return f"{name}: {STARTUP_RCLPY.get(name, STARTUP_OTHER)}"


def descriptor(spec: Param) -> ParameterDescriptor:
    """The ROS descriptor of a spec: description, read-only flag, published range."""
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    r = range_of(spec)
    if r is not None:
        vals = spec.default if isinstance(spec.default, (list, tuple)) else [spec.default]
        if all(isinstance(x, int) for x in vals) and float(r.lo).is_integer() and float(r.hi).is_integer():
            d.integer_range = [IntegerRange(from_value=int(r.lo), to_value=int(r.hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(r.lo), to_value=float(r.hi), step=0.0)]
    return d


def _is_float_spec(spec: Param) -> bool:
    d = spec.default
    return isinstance(d, float) or (isinstance(d, (list, tuple)) and bool(d) and all(isinstance(x, float) for x in d))


def _floats(text: str) -> float | list[float] | None:
    """'1e-06' -> 1e-06, '[1e-06, 0.0]' -> [1e-06, 0.0]; None when it is not numbers."""
    t = text.strip()
    try:
        if t.startswith("[") and t.endswith("]"):
            inner = t[1:-1].strip()
            return [float(x) for x in inner.split(",")] if inner else None
        return float(t)
    except ValueError:
        return None


def coerce(spec: Param, prm: Parameter) -> Parameter:
    """A value for a double (list) parameter typed otherwise by the ROS tools, as the double
    (list); anything else unchanged:
    - an integer (list): ``-p roll.p:=30`` and ``param set ... 30`` type integers;
    - a string of numbers: the ros2 CLI types values with YAML 1.1, which reads a float in
      exponent notation without a dot (``1e-06``, what Python's str() writes for small values)
      as a string, so ``ros2 param load`` of a dump and ``ros2 param set x 1e-6`` send strings
      (ros2/ros2cli#834). ``'inf'``/``'nan'`` parse too and are then rejected as non-finite."""
    if not _is_float_spec(spec):
        return prm
    if prm.type_ == Parameter.Type.INTEGER:
        return Parameter(prm.name, Parameter.Type.DOUBLE, float(prm.value))
    if prm.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(prm.name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in prm.value])
    if prm.type_ == Parameter.Type.STRING:
        v = _floats(prm.value)
        if isinstance(v, float) and isinstance(spec.default, float):
            return Parameter(prm.name, Parameter.Type.DOUBLE, v)
        if isinstance(v, list) and isinstance(spec.default, (list, tuple)):
            return Parameter(prm.name, Parameter.Type.DOUBLE_ARRAY, v)
    return prm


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
    overrides = node._parameter_overrides  # rclpy's parsed --ros-args -p / --params-file values
    for p in specs:
        if p.name in overrides:
            overrides[p.name] = coerce(p, overrides[p.name])
            reason = _check(p, overrides[p.name].value)
            if reason:
                raise ValueError(f"parameter {p.name}: {reason}")
        try:
            node.declare_parameter(p.name, p.default, descriptor(p))
        except (ParameterException, TypeError) as e:
            raise ValueError(f"parameter {p.name}: {e}") from None
    values = {p.name: node.get_parameter(p.name).value for p in specs}
    for name, v in values.items():
        reason = _check(by_name[name], v)
        if reason:
            raise ValueError(f"parameter {name}: {reason}")
    if cross_check:
        reason = cross_check(values)
        if reason:
            raise ValueError(reason)

    def _pre(params: list[Parameter]) -> list[Parameter]:
        return [coerce(by_name[p.name], p) if p.name in by_name else p for p in params]

    def _cb(params: list[Parameter]) -> SetParametersResult:
        new = dict(values)
        for prm in params:
            spec = by_name.get(prm.name)
            if spec is None:  # rclpy's own (use_sim_time, ...): start-up only (run-time policy)
                reason = runtime_refusal(prm.name, node.get_parameter_or(prm.name).value, prm.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
                continue
            reason = _check(spec, prm.value)
            if reason:
                return SetParametersResult(successful=False, reason=f"{prm.name}: {reason}")
            new[prm.name] = prm.value
        if cross_check:
            reason = cross_check(new)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post(params: list[Parameter]) -> None:
        # side effects run only once rclpy has stored the values (after every check passed), and
        # only for values that differ: loading a dump of the running node must not restart its
        # reference profile or re-align its filter
        changed = {p.name: p.value for p in params if p.name in by_name and not same_value(values[p.name], p.value)}
        values.update(changed)
        if on_change and changed:
            on_change(changed)

    node.add_pre_set_parameters_callback(_pre)
    node.add_on_set_parameters_callback(_cb)
    node.add_post_set_parameters_callback(_post)
    return values


def same_value(a: Any, b: Any) -> bool:
    """Equal parameter values; a list and an array('d') with the same items are equal."""
    if isinstance(a, (list, tuple, array.array)) and isinstance(b, (list, tuple, array.array)):
        return list(a) == list(b)
    return type(a) is type(b) and a == b


def _check(spec: Param, v: Any) -> str | None:
    return spec.validate(v)
