"""``controller.type: pd``: a trivial attitude controller as a heli rig plug-in.

Per axis u = gain * (kp * wrap(r - y) - kd * w), clipped to [-1, 1] (roll -> U_lat, pitch -> U_lon,
yaw -> U_ped, FLU body rates w), U_col held at ``driver.collective`` (the node's, every controller
holds it). No integrator: the steady-state error against a constant torque stays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from heli_controller.controller import NonFiniteOutput, Outputs
from heli_msgs_py.spec import Spec, in_range

AXES = ("roll", "pitch", "yaw")
GAIN = {"roll": 0.3, "pitch": -0.2, "yaw": 0.02}  # model input per unit (sign = the frame convention, as the PID's driver)
KP = {"roll": 50.0, "pitch": 30.0, "yaw": 20.0}
KD = {"roll": 10.0, "pitch": 10.0, "yaw": 50.0}


class PdController:
    """See the module docstring."""

    uses_rates = True

    def __init__(self, values: dict[str, Any]) -> None:
        self.configure(values)
        self.reset()

    @staticmethod
    def specs() -> list[Spec]:
        out = []
        for a in AXES:
            out += [Spec(f"pd.{a}.kp", KP[a], f"{a} proportional gain (1/rad)", in_range(0.0, 1000.0)),
                    Spec(f"pd.{a}.kd", KD[a], f"{a} rate gain (s/rad)", in_range(0.0, 1000.0))]
        return out

    @staticmethod
    def check(values: dict[str, Any]) -> str | None:
        return None

    def configure(self, values: dict[str, Any]) -> None:
        self.collective = float(values["driver.collective"])
        self.k = {a: (float(values[f"pd.{a}.kp"]), float(values[f"pd.{a}.kd"])) for a in AXES}

    def reset(self) -> None:
        self._state = [0.0] * 24

    def update(self, ref_rpy: Sequence[float], rpy: Sequence[float], rates: Sequence[float], dt: float) -> Outputs:
        u, state = [], []
        for i, a in enumerate(AXES):
            e = math.remainder(ref_rpy[i] - rpy[i], math.tau)
            kp, kd = self.k[a]
            p, d = kp * e, -kd * rates[i]
            raw = GAIN[a] * (p + d)
            out = min(1.0, max(-1.0, raw))
            u.append(out)
            state += [ref_rpy[i], rpy[i], e, p, 0.0, d, out, float(out != raw)]
        if not all(math.isfinite(x) for x in (*u, *state)):
            raise NonFiniteOutput(f"pd: non-finite output {u}")
        self._state = state
        return (self.collective, u[0], u[1], u[2])

    def state_values(self) -> list[float]:
        return list(self._state)
