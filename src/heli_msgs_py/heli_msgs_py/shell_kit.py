"""The node-shell kit: what the role shells (controller_node, the estimator node) share, pure part
(no rclpy; the clock-jump watch is heli_msgs_py.shell_clock).

One place for each constant: the default and range of ``stamp_window`` (s) and of
``diagnostics_period`` (s, steady clock), and the parameter specs built from them.
"""

from __future__ import annotations

from heli_msgs_py import stamps
from heli_msgs_py.spec import Spec, in_range

STAMP_WINDOW = 1.0  # s: default accepted |input stamp - node clock|
DIAGNOSTICS_PERIOD = 1.0  # s (steady clock): default period of /diagnostics
DIAGNOSTICS_PERIOD_RANGE = (0.05, 60.0)  # s, steady clock


def stamp_window_spec(inputs: str) -> Spec:
    """The ``stamp_window`` parameter of a shell whose ``inputs`` are checked against its clock."""
    return Spec("stamp_window", STAMP_WINDOW, f"s: {inputs} stamps further than this ahead of or behind the node clock are rejected",
                in_range(*stamps.WINDOW_RANGE_S))


def diagnostics_period_spec(name: str = "diagnostics_period") -> Spec:
    """The period of /diagnostics (s, steady clock: it keeps coming while sim time stands still)."""
    return Spec(name, DIAGNOSTICS_PERIOD, "period of /diagnostics (s, steady clock: also while sim time stands still)",
                in_range(*DIAGNOSTICS_PERIOD_RANGE))
