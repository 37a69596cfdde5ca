"""A graph split over two machines (launch_rig --part rig|station --split interface|loop; issue 25).
Which node runs on which half, the names a half gives its recorder and its launcher, and the graph's
name that tells the two halves of one graph from a foreign one. Pure Python, no rclpy.

- ``interface``: the rig runs the sensor source alone (the plant in simulation; on hardware the
  interface, and hil_node with ``--hil``); the station the estimator, the controller, its recorder
  (``recorder_station``), the review and the live view.
- ``loop``: the rig runs the source, the estimator, the controller and a recorder of its own
  (``recorder_rig``), and reviews its own bag; the station a recorder (``recorder_station``) that
  reads the rig's topics with the rig-link QoS (heli_msgs_py.qos.RIG_LINK), the review and the
  live view.

Each half's launcher watcher is ``launch_rig_<part>`` and holds the parameters ``graph`` and
``split``: a half that finds the other half's nodes in its ROS domain starts only when that half's
launcher answers with the same graph name and split (:func:`same_graph`); anything else is a
foreign graph and is refused.
"""

from __future__ import annotations

import re

from heli_msgs_py import topics as T

SPLITS = ("interface", "loop")
PARTS = ("rig", "station")
SOURCES = frozenset({T.PLANT_NODE, T.INTERFACE_NODE, T.HIL_NODE})  # the rig's hardware (or its simulation)
LOOP = frozenset({T.ESTIMATOR_NODE, T.CONTROLLER_NODE})
RECORDER_OF = {"rig": T.RECORDER_RIG_NODE, "station": T.RECORDER_STATION_NODE}
GRAPH_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,62}")


def rig_nodes(split: str) -> frozenset[str]:
    """Graph node names on the rig half of ``split`` (the recorder by its rig name)."""
    if split == "interface":
        return SOURCES
    return SOURCES | LOOP | {T.RECORDER_RIG_NODE}


def station_nodes(split: str) -> frozenset[str]:
    """Graph node names on the station half of ``split`` (the live view only listens: not one)."""
    if split == "interface":
        return LOOP | {T.RECORDER_STATION_NODE}
    return frozenset({T.RECORDER_STATION_NODE})


def half_nodes(part: str, split: str) -> frozenset[str]:
    """Graph node names ``part`` starts."""
    return rig_nodes(split) if part == "rig" else station_nodes(split)


def other_part(part: str) -> str:
    return "station" if part == "rig" else "rig"


def on_half(part: str, split: str, name: str) -> bool:
    """Does node ``name`` (single-host name; the recorder as RECORDER_NODE) run on ``part``?
    The live view runs on the station."""
    if name == T.LIVE_VIEW_NODE:
        return part == "station"
    if name == T.RECORDER_NODE:
        return part == "station" or split == "loop"
    return name in half_nodes(part, split)


def launcher_node(part: str) -> str:
    """The launcher watcher's node name: ``launch_rig`` alone, ``launch_rig_<part>`` for a half."""
    return f"{T.LAUNCHER_NODE}_{part}" if part else T.LAUNCHER_NODE


def default_graph_name(domain: int, split: str) -> str:
    """``--graph``'s default: the domain and the split (both halves derive the same one; two graphs
    sharing a domain need names of their own)."""
    return f"heli-d{int(domain)}-{split}"


def check_graph_name(name: str) -> str | None:
    """None if ``name`` is a usable ``--graph`` (letters, digits, ``_ . -``, <= 63), else why not."""
    if GRAPH_NAME.fullmatch(name):
        return None
    return f"--graph {name!r}: use 1-63 letters, digits, '_', '.', '-' (starting with a letter or digit)"


def same_graph(mine: tuple[str, str], theirs: dict[str, str]) -> str | None:
    """None if the other half's launcher parameters ``theirs`` (graph, split) are of graph ``mine``
    = (graph name, split); else a description of the foreign half for the refusal."""
    g, s = theirs.get("graph", ""), theirs.get("split", "")
    if (g, s) == mine:
        return None
    if not g:
        return "a half that names no graph"
    return f"a half of graph {g!r} (--split {s or '?'}), not {mine[0]!r} (--split {mine[1]})"
