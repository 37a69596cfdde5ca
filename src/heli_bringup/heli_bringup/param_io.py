"""Parameter files as ``ros2 param dump`` writes them and ``ros2 param load`` reads them
(pure: no rclpy). The dump nests dotted names (``roll.p`` -> ``roll: {p: ...}``) under
``<node>: {ros__parameters: ...}``; the load flattens them again and types each value the
way ros2param does: ``yaml.safe_load(str(value))``. That is why a dumped ``.inf`` comes
back as the string ``'inf'``: our nodes hold no non-finite values, so a dump loads back."""

from __future__ import annotations

import contextlib
from typing import Any

import yaml

from heli_msgs_py.param_tree import flatten
from heli_msgs_py.yaml_file import parse


def nest(values: dict[str, Any]) -> dict[str, Any]:
    """{'roll.p': 1.0, 'rate_hz': 50.0} -> {'roll': {'p': 1.0}, 'rate_hz': 50.0}."""
    out: dict[str, Any] = {}
    for name in sorted(values):
        d = out
        *head, last = name.split(".")
        for h in head:
            d = d.setdefault(h, {})
        d[last] = values[name]
    return out


def dump(node_fqn: str, values: dict[str, Any]) -> str:
    """YAML text of one node's parameters in the params-file form."""
    return yaml.safe_dump({node_fqn: {"ros__parameters": nest(values)}}, default_flow_style=False, sort_keys=True)


def typed(value: Any) -> Any:
    """The value ros2param would send for a loaded value (``yaml.safe_load(str(value))``;
    a value YAML cannot read back stays the string)."""
    text = str(value)
    try:
        v = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if v is None:
        return text
    if isinstance(v, list) and not (all(isinstance(x, bool) for x in v) or all(isinstance(x, int) and not isinstance(x, bool) for x in v)
                                    or all(isinstance(x, float) for x in v) or all(isinstance(x, str) for x in v)):
        return text
    return v


def load(text: str, node_fqn: str) -> dict[str, Any]:
    """Parameters for ``node_fqn`` from a params file (its own key, or ``/**``), typed as
    :func:`typed` does. Raises ValueError (one line) when the text is not YAML (safe loader, no
    aliases: heli_msgs_py.yaml_file) or holds nothing for the node."""
    doc = parse(text, "params file") or {}
    if not isinstance(doc, dict):
        raise ValueError("a parameter file is a mapping of node names")
    found: dict[str, Any] = {}
    for key in ("/**", node_fqn, node_fqn.lstrip("/")):
        block = doc.get(key)
        if isinstance(block, dict) and isinstance(block.get("ros__parameters"), dict):
            found.update(flatten(block["ros__parameters"]))
    if not found:
        raise ValueError(f"no ros__parameters for {node_fqn} in the file")
    return {k: typed(v) for k, v in found.items()}


def foreign_blocks(text: str, node_fqn: str) -> list[str]:
    """Top-level keys of a params file that :func:`load` does not read for ``node_fqn`` (blocks for
    other nodes; [] when every block is the node's own or ``/**``)."""
    doc = parse(text, "params file") or {}
    if not isinstance(doc, dict):
        raise ValueError("a parameter file is a mapping of node names")
    return [str(k) for k in doc if k not in ("/**", node_fqn, node_fqn.lstrip("/"))]


def unknown_or_bad(values: dict[str, Any], specs: list, builtins: tuple[str, ...] = ("use_sim_time", "start_type_description_service")
                   ) -> list[str]:
    """One reason per parameter of ``values`` that is not in ``specs`` (heli_msgs_py.spec.Spec; nor
    one of rclpy's ``builtins``) or that its spec refuses (integers and '1e-06' strings count as
    floats for a float parameter, as the nodes take them: heli_msgs_py.params.coerce)."""
    by_name = {s.name: s for s in specs}
    out = []
    for name, v in values.items():
        s = by_name.get(name)
        if s is None:
            if name not in builtins:
                out.append(f"{name}: no such parameter")
            continue
        if isinstance(s.default, float) and not isinstance(v, bool) and isinstance(v, (int, str)):
            with contextlib.suppress(ValueError):  # a string that is no number: the spec says why
                v = float(v)
        reason = s.validate(v)
        if reason:
            out.append(f"{name}: {reason}")
    return out
