"""Per-pot fault checks of the gimbal joint sensors (pure Python, one sample at a time).

    mon = PotMonitor(calibration)           # heli_msgs_py.joints.PotCalibration
    kind = mon.check(counts, angle_rad, joint_rate=None, dt=0.02)   # None: good, else the fault

Faults (counted by the caller, WARN in /diagnostics, never published as angles, left out of the
aiding):

- ``rail``: the reading sits at 0 or 1023 (+- ``rail_margin``): an open pot or a wiper dropout (a
  spike to a rail). The joint's travel keeps every valid reading off the rails.
- ``jump``: more than ``max_step_rad`` from the last good angle in one sample (a spike not at a
  rail). A new level that holds ``settle`` samples in a row is taken as the truth again.
- ``noisy``: the RMS of the second difference over the last ``window`` samples is above
  ``noise_limit_rad`` (a noise burst: a dirty track, a loose wiper).
- ``stuck``: with the joint rate from the gyro given, the gyro says the joint turned (net) more than
  ``stuck_motion_rad`` over the last ``window`` samples while the pot moved less than a tenth of it.
"""

from __future__ import annotations

import math
from collections import deque

from heli_msgs_py.joints import PotCalibration

FAULT_KINDS = ("rail", "jump", "noisy", "stuck")


class PotMonitor:
    """Fault checks of one pot (module docstring)."""

    def __init__(self, pot: PotCalibration, max_step_rad: float = math.radians(3.0), settle: int = 3, window: int = 25,
                 noise_limit_rad: float = math.radians(0.6), stuck_motion_rad: float = math.radians(4.0)) -> None:
        self.pot = pot
        self.max_step = max_step_rad
        self.settle = settle
        self.noise_limit = noise_limit_rad
        self.stuck_motion = stuck_motion_rad
        self.last_good: float | None = None
        self._pending: list[float] = []  # a new level after a jump, until it has held `settle` samples
        self._hist: deque[float] = deque(maxlen=window)  # recent angles that passed rail/jump
        self._motion: deque[float] = deque(maxlen=window)  # gyro joint rate * dt per sample, rad

    def reset(self) -> None:
        """Forget the history (a link reconnect)."""
        self.last_good = None
        self._pending.clear()
        self._hist.clear()
        self._motion.clear()

    def check(self, counts: int, angle: float, joint_rate: float | None = None, dt: float = 0.02) -> str | None:
        """One sample: None if good, else the fault kind (FAULT_KINDS)."""
        if joint_rate is not None and math.isfinite(joint_rate):
            self._motion.append(joint_rate * dt)
        if self.pot.at_rail(counts) or not math.isfinite(angle):
            return "rail"
        if self.last_good is not None and abs(angle - self.last_good) > self.max_step:
            if self._pending and abs(angle - self._pending[-1]) <= self.max_step:
                self._pending.append(angle)
            else:
                self._pending = [angle]
            if len(self._pending) < self.settle:
                return "jump"
            self._hist.clear()  # a level that held: the truth again
        self._pending = []
        self.last_good = angle
        self._hist.append(angle)
        h = self._hist
        if len(h) >= 5:
            d2 = [h[i] - 2.0 * h[i - 1] + h[i - 2] for i in range(2, len(h))]
            if math.sqrt(sum(x * x for x in d2) / len(d2)) > self.noise_limit:
                return "noisy"
        if len(self._motion) == self._motion.maxlen and len(h) == h.maxlen:
            turned = abs(sum(self._motion))  # net rotation the gyro saw (vibration averages out)
            if turned > self.stuck_motion and abs(h[-1] - h[0]) < 0.1 * turned:
                return "stuck"
        return None
