"""Reference profiles (FLU ZYX roll, pitch, yaw in rad), timed from a given start time; no ROS.

``fig_4_13`` reconstructs the stepped reference of the thesis' fig. 4.13. The text of
section 4.6 fixes only its shape: first the references hold the hover attitude (zero),
then they change at different instants -- the yaw step at t = 10 s, whose coupling into
roll the controllers correct --, all three change together at t = 40 s, and at the end
they return to zero at different instants. The figure itself (amplitudes, the other step
times) is not in the text; the table below is our choice, documented in README.md.
Amplitudes are given in the thesis' own (z-down) angles and converted to FLU (pitch and
yaw change sign).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from heli_msgs_py.units import RAD_PER_DEG


@dataclass(frozen=True)
class StepProfile:
    """Piecewise-constant reference: ``steps`` = ((t_s, roll, pitch, yaw), ...) in s and rad (FLU).

    Before the first step time the reference is zero. ``duration`` = time after which
    nothing changes any more (s).
    """

    steps: tuple[tuple[float, float, float, float], ...]
    duration: float

    def at(self, t: float) -> np.ndarray:
        """Reference [roll, pitch, yaw] (rad, FLU) at ``t`` s after the start."""
        ref = np.zeros(3)
        for ts, r, p, y in self.steps:
            if t >= ts:
                ref[:] = (r, p, y)
            else:
                break
        return ref

    def step_times(self, axis: int) -> list[float]:
        """Times at which the reference of ``axis`` (0 roll, 1 pitch, 2 yaw) changes."""
        out, prev = [], 0.0
        for ts, *v in self.steps:
            if v[axis] != prev:
                out.append(ts)
            prev = v[axis]
        return out


def from_thesis_deg(steps: Sequence[tuple[float, float, float, float]], duration: float) -> StepProfile:
    """Steps given as (t, phi, theta, psi) in the thesis' z-down degrees -> FLU radians."""
    # (+ 0.0 turns -0.0 into 0.0)
    k = RAD_PER_DEG
    return StepProfile(tuple((float(t), r * k + 0.0, -p * k + 0.0, -y * k + 0.0) for t, r, p, y in steps), float(duration))


# (t [s], phi, theta, psi [deg, thesis z-down]) -- reconstruction of fig. 4.13 (see module doc)
FIG_4_13 = from_thesis_deg(
    (
        (10.0, 0.0, 0.0, 20.0),  # yaw step alone at t = 10 s (its coupling into roll is corrected)
        (20.0, 0.0, 10.0, 20.0),  # pitch step
        (30.0, 10.0, 10.0, 20.0),  # roll step
        (40.0, -10.0, -10.0, -20.0),  # all three together at t = 40 s
        (48.0, -10.0, -10.0, 0.0),  # back to zero at different instants (yaw, pitch, roll:
        (51.0, -10.0, 0.0, 0.0),  # slowest-settling axis first), each axis holding every
        (54.0, 0.0, 0.0, 0.0),  # reference >= 6 s, so the profile fits the 60 s main job
    ),
    duration=60.0,
)

ZERO = StepProfile((), 0.0)

# built-in profiles by name (parameter reference.profile); 'topic' = attitude_ref, handled by the node
PROFILES: dict[str, StepProfile] = {"zero": ZERO, "fig_4_13": FIG_4_13}
PROFILE_NAMES: tuple[str, ...] = ("topic", *PROFILES)


def timed(profile: StepProfile, start_time: float) -> Callable[[float], np.ndarray]:
    """``f(now)`` = reference at ``now - start_time`` (s on any clock, e.g. ROS sim time)."""
    return lambda now: profile.at(now - start_time)
