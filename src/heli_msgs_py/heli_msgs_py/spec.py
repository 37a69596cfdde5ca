"""The one parameter-spec format of nodes, roles and config blocks (no rclpy).

A :class:`Spec` is one parameter: name, default (its type fixes the ROS type), description,
check (a callable returning a reason when a value is bad; a :class:`Range` publishes its finite
bounds, :func:`one_of` its choices) and the read-only flag. Node shells declare them with
heli_msgs_py.params.declare (``params.Param`` is this class); a role implementation lists its
own with the class method ``specs()`` (docs/ARCHITECTURE.md), the estimator config blocks
derive theirs from their fields (heli_estimator.base.ConfigBlock.specs); the params-file YAML
of a node is generated from the same list (:func:`defaults`, :func:`to_tree`).
"""

from __future__ import annotations

import array
import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any

Check = Callable[[Any], "str | None"]  # returns a reason when the value is bad
SEQUENCES = (list, tuple, array.array)  # array values: rclpy hands a live-set DOUBLE_ARRAY as array('d')


@dataclass(frozen=True)
class Spec:
    """One parameter: name, default (its type fixes the ROS type), description, check, read-only."""

    name: str
    default: Any
    description: str = ""
    check: Check | None = None
    read_only: bool = False

    def prefixed(self, prefix: str) -> Spec:
        """The same spec named ``prefix + name`` (a config block's field as a node parameter)."""
        return replace(self, name=prefix + self.name)

    def validate(self, v: Any) -> str | None:
        """A reason if ``v`` is not an acceptable value, else None (non-finite floats always fail)."""
        if v is None:
            return "has no value"
        if self.check is None:
            return finite(v) if isinstance(v, (float, *SEQUENCES)) else None
        try:
            return self.check(v)
        except (TypeError, ValueError) as e:
            return f"invalid value {v!r}: {e}"

    @property
    def bounds(self) -> tuple[float, float] | None:
        """(lo, hi) of the published range, if any."""
        r = range_of(self)
        return None if r is None else (r.lo, r.hi)

    @property
    def choices(self) -> tuple[str, ...] | None:
        """The allowed strings of a :func:`one_of` check, if any."""
        return getattr(self.check, "choices", None)


def finite(v: Any) -> str | None:
    """Reject NaN/inf (in scalars and lists)."""
    vals = v if isinstance(v, SEQUENCES) else [v]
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


class Range:
    """Check: finite and in [lo, hi] (each element of a list); the bounds are published in the
    parameter descriptor (FloatingPointRange / IntegerRange) so ROS tools show them."""

    def __init__(self, lo: float, hi: float) -> None:
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"a range needs finite lo <= hi, got [{lo}, {hi}]")
        self.lo = lo
        self.hi = hi

    def __call__(self, v: Any) -> str | None:
        vals = v if isinstance(v, SEQUENCES) else [v]
        for x in vals:
            r = finite(x)
            if r:
                return r
            if not self.lo <= float(x) <= self.hi:
                return f"must be in [{self.lo:g}, {self.hi:g}], got {x}"
        return None

    def __repr__(self) -> str:
        return f"Range({self.lo:g}, {self.hi:g})"


def in_range(lo: float, hi: float) -> Range:
    """Finite and in [lo, hi] (each element, for a list); published in the descriptor."""
    return Range(lo, hi)


def one_of(*choices: str) -> Check:
    """One of the given strings (``.choices`` holds them, for help texts)."""

    def _c(v: Any) -> str | None:
        return None if v in choices else f"must be one of {list(choices)}, got {v!r}"

    _c.choices = tuple(choices)  # type: ignore[attr-defined]
    return _c


def length(n: int, each: Check | None = finite) -> Check:
    """A list of exactly ``n`` values, each passing ``each`` (a :class:`Range` there is
    published in the descriptor)."""

    def _c(v: Any) -> str | None:
        if len(v) != n:
            return f"must have {n} values, got {len(v)}"
        for x in v:
            r = each(x) if each else None
            if r:
                return r
        return None

    _c.each = each  # type: ignore[attr-defined]
    return _c


def text(max_len: int = 256, forbid: str = "", allow_empty: bool = False) -> Check:
    """A string of at most ``max_len`` characters, none of ``forbid`` nor a control
    character (newline, CR, NUL, ...), non-empty unless ``allow_empty``."""

    def _c(v: Any) -> str | None:
        if not isinstance(v, str):
            return f"must be a string, got {type(v).__name__}"
        if not v and not allow_empty:
            return "must not be empty"
        if len(v) > max_len:
            return f"must be at most {max_len} characters, got {len(v)}"
        bad = [c for c in v if c in forbid or (ord(c) < 32 and c != "\t") or ord(c) == 127]
        if bad:
            return f"must not contain {bad[0]!r}"
        return None

    return _c


_FRAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_/]*$")


def frame_id(v: Any) -> str | None:
    """A tf2 frame id: non-empty, at most 64 characters, letters, digits, '_' and '/'
    (no leading '/', as tf2 wants), starting with a letter or '_'."""
    if not isinstance(v, str):
        return f"must be a string, got {type(v).__name__}"
    if not v:
        return "must not be empty"
    if len(v) > 64:
        return f"must be at most 64 characters, got {len(v)}"
    if not _FRAME_RE.match(v):
        return f"must be letters, digits, '_' or '/' starting with a letter or '_', got {v[:32]!r}"
    return None


def range_of(spec: Spec) -> Range | None:
    """The :class:`Range` a spec's check publishes (its own, or its list elements'), if any."""
    c = spec.check
    if isinstance(c, Range):
        return c
    each = getattr(c, "each", None)
    return each if isinstance(each, Range) else None


def is_numeric(spec: Spec) -> bool:
    """True for int/float parameters and lists of them (bool is not numeric)."""
    d = spec.default
    vals = d if isinstance(d, (list, tuple)) else [d]
    return bool(vals) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vals)


def missing_ranges(specs: Iterable[Spec]) -> list[str]:
    """Names of numeric specs without a finite :class:`Range` (DESIGN.md: every numeric
    parameter has a finite, physically meaningful range published in its descriptor)."""
    return [p.name for p in specs if is_numeric(p) and range_of(p) is None]


def names(specs: Iterable[Spec]) -> list[str]:
    """Names of the specs."""
    return [p.name for p in specs]


def describe(specs: Iterable[Spec]) -> str:
    """One line per parameter: name = default [range or choices], read-only, description (the
    reference a params file's reader needs: the files hold only what differs)."""
    lines = []
    for sp in specs:
        lim = sp.bounds or sp.choices
        lines.append(f"{sp.name} = {sp.default!r}" + (f"  {list(lim)}" if lim else "") + (", read-only" if sp.read_only else "")
                     + f": {sp.description}")
    return "\n".join(lines)


def defaults(specs: Iterable[Spec]) -> dict[str, Any]:
    """Parameter name -> default (lists for tuples), the values a node starts with."""
    return {p.name: list(p.default) if isinstance(p.default, tuple) else p.default for p in specs}


def to_tree(values: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted names -> nested mappings (the params-file form; heli_msgs_py.param_tree.flatten undoes it)."""
    out: dict[str, Any] = {}
    for k, v in values.items():
        node = out
        *path, leaf = k.split(".")
        for p in path:
            node = node.setdefault(p, {})
        node[leaf] = v
    return out


def differing(specs: Iterable[Spec], values: Mapping[str, Any]) -> dict[str, Any]:
    """The entries of ``values`` (flat names) that differ from the specs' defaults (what a
    params file needs to hold); unknown names are kept."""
    d = defaults(specs)
    out: dict[str, Any] = {}
    for k, v in values.items():
        dv = d.get(k, _MISSING)
        if dv is _MISSING or not _same(dv, v):
            out[k] = v
    return out


_MISSING = object()


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, SEQUENCES) and isinstance(b, SEQUENCES):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(a) == float(b)
    return a == b
