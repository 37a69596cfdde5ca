"""One controller sample: the three PIDs + the output driver (fig. 4.12), finite or nothing; no ROS.

pid_node publishes what :func:`control_step` returns and nothing when it raises
:class:`NonFiniteOutput` (DESIGN.md: no parameter value or input may produce non-finite output).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from heli_controller.controller import NonFiniteOutput
from heli_controller.driver import DriverConfig, drive
from heli_controller.pid import Pid
from heli_msgs_py.channels import AXES

__all__ = ["NonFiniteOutput", "control_step"]


def control_step(
    pids: Mapping[str, Pid], driver: DriverConfig, ref: Sequence[float], rpy: Sequence[float], dt: float,
    rates: Sequence[float] | None = None,
) -> tuple[list[float], list[float]]:
    """PIDs on FLU ZYX angles (rad) with sample time ``dt`` (s) -> (u = [U_col, U_lat, U_lon, U_ped],
    pid_state values in channels.pid_state_names() order). ``rates``: FLU body rates (p, q, r, rad/s),
    the rate of roll, pitch, yaw for an axis with derivative_on 'rate' (ignored by the others).
    Raises NonFiniteOutput (PID state is then unreliable: the caller resets the PIDs)."""
    w = [None] * len(AXES) if rates is None else [float(x) for x in rates]
    outs = [pids[a].update(float(ref[i]), float(rpy[i]), dt, w[i]) for i, a in enumerate(AXES)]
    u, limited = drive(driver, *(o.output for o in outs))
    vals: list[float] = []
    for o, lim in zip(outs, limited, strict=True):
        v = o.values()
        v[-1] = float(o.saturated or lim)
        vals += v
    cmd = [float(x) for x in u]
    if not all(map(math.isfinite, cmd)) or not all(map(math.isfinite, vals)):
        raise NonFiniteOutput(f"non-finite output: u = {cmd}, PID outputs {[o.output for o in outs]}")
    return cmd, vals
