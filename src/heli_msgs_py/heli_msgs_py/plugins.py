"""Role implementations found by Python entry points (no rclpy): the one registry of the three roles.

A distribution declares ``<type> = <module>:<Class>`` in a group (setup.py ``entry_points``):

    heli_rig.controllers   controller.type  (heli_controller.controller.Controller)
    heli_rig.estimators    estimator.type   (heli_estimator.interface.Estimator)
    heli_rig.backends      backend.type     (heli_interface.backend.RigBackend)

and the role's ``*.type`` parameter selects it with no edit in this repository. The class is
imported only when it is first used (:func:`load`). The class-side API of each role is in
docs/ARCHITECTURE.md ("The three roles").
"""

from __future__ import annotations

import functools
from importlib.metadata import EntryPoint, entry_points
from typing import Any

CONTROLLERS = "heli_rig.controllers"
ESTIMATORS = "heli_rig.estimators"
BACKENDS = "heli_rig.backends"
GROUPS = (CONTROLLERS, ESTIMATORS, BACKENDS)


class PluginError(ValueError):
    """An unknown type, an entry point naming two different classes, or one that does not import."""


@functools.cache
def registered(group: str) -> dict[str, EntryPoint]:
    """Type name -> entry point of ``group`` (one per name; the same target found twice, as a
    symlinked colcon install lists it, counts once)."""
    out: dict[str, EntryPoint] = {}
    clashes: dict[str, set[str]] = {}
    for ep in entry_points(group=group):
        old = out.get(ep.name)
        if old is not None and old.value != ep.value:
            clashes.setdefault(ep.name, {old.value}).add(ep.value)
        out.setdefault(ep.name, ep)
    for name, values in clashes.items():  # refused when used: a node must not pick one at random
        out[name] = EntryPoint(name, "!" + " | ".join(sorted(values)), group)
    return out


def names(group: str, first: str = "") -> tuple[str, ...]:
    """The registered type names of ``group``: ``first`` (the role's default) first, then sorted."""
    found = sorted(registered(group))
    return tuple([first] if first in found else []) + tuple(n for n in found if n != first)


@functools.cache
def load(group: str, name: str) -> Any:
    """The class registered as ``name`` in ``group``; PluginError naming the known types otherwise."""
    ep = registered(group).get(name)
    param = group.rpartition(".")[2].rstrip("s") + ".type"
    if ep is None:
        raise PluginError(f"{param} must be one of {list(names(group))}, got {name!r} (entry-point group {group})")
    if ep.value.startswith("!"):
        raise PluginError(f"{param} {name!r} is registered twice in {group}, as {ep.value[1:]}: remove one distribution")
    try:
        return ep.load()
    except Exception as e:  # noqa: BLE001 - a broken third-party plug-in: one line naming it
        raise PluginError(f"{param} {name!r} ({ep.value}, entry-point group {group}) does not load: {e!r}") from None


def refresh() -> None:
    """Forget the cached entry points (after installing a distribution in this process)."""
    registered.cache_clear()
    load.cache_clear()
