"""Plant stepping of plant_node without ROS: input saturation, hold, the non-finite guard, sim time.

    core = PlantCore(HeliModel(p), actuator_limits.load(), period_s=0.02,
                     initial_rpy=(0, 0, 0), hold_s=2.0, initial_command=(p.hover_collective, 0, 0, 0))
    hit = core.set_command(u)     # saturated at the actuators' limits; names of clipped channels
    core.advance()                # one sample period with the held command; k += 1
    core.reset()                  # sim time back to 0, initial attitude and command (plant restart)
    core.k, core.model.time       # sample index, sim s (= k * period)
    core.counts                   # saturated_commands, saturated_<channel>, nonfinite_resets

    sched = RealtimeSchedule(period_s=0.02, real_time_factor=1.0, max_catch_up=2)
    sched.start(time.monotonic(), core.k)
    for _ in range(sched.owed(time.monotonic(), core.k)): core.advance()   # per tick of the pacing timer

Inputs are clipped at the physical limits of the real actuators (heli_msgs_py.actuator_limits,
the same source interface_node uses), so the simulated rig cannot do what the real one cannot.
The model core itself is finite for any finite input (heli_model_sim.model); should a step
still end non-finite, :meth:`advance` counts it, resets the model to the initial attitude at
the current sim time with the initial command (the offending command is dropped) and steps on:
nothing non-finite is ever returned, time keeps running, the node keeps publishing.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

from heli_model_sim.model import HeliModel, NonFiniteStateError
from heli_msgs_py.actuator_limits import ActuatorLimits

DEFAULT_MAX_CATCH_UP = 2  # samples a late real-time tick publishes at once (plant_node realtime_max_catch_up)


class RealtimeSchedule:
    """Real-time pacing of the samples without ROS (plant_node ``pacing: realtime``).

    Sample k is due at wall time ``t0 + (k - k0) * period_s / real_time_factor`` (anchor ``(t0, k0)``).
    :meth:`owed` says how many samples a tick of the pacing timer publishes now:

    - a lag of up to ``max_catch_up`` samples (the OS woke the tick late; rcl skips periods) is caught
      up at once, so sim time stays locked to wall time x real_time_factor;
    - a longer lag means the plant process itself did not run (a CPU stall of the host): the schedule
      re-anchors at this moment and one sample is published, so sim time slips by the stall (counted:
      ``slips``, ``slipped_s``). Publishing the owed samples in a burst instead would step the model
      through the whole stall with one held command (an open loop the rig never has: its physics does
      not wait for a computer) and put /clock that far ahead of the estimator's answers, which reach
      the controller one hop later: it judged them older than its stale window and stopped on
      'attitude stale' (issue 24, session 9: a 320 ms plant stall at load 2).
    """

    def __init__(self, period_s: float, real_time_factor: float, max_catch_up: int = DEFAULT_MAX_CATCH_UP) -> None:
        if not 0.0 < period_s < math.inf:
            raise ValueError(f"period_s must be > 0: {period_s}")
        self.period_s = float(period_s)
        self.retime(real_time_factor, max_catch_up)
        self.t0, self.k0 = 0.0, 0
        self.slips = 0
        self.slipped_s = 0.0  # sim s not run in real time (the lag dropped at the slips)
        self.last_slip = ""

    def retime(self, real_time_factor: float, max_catch_up: int) -> None:
        """A new pace; the slip counters run on (one schedule per plant: they are its slips).
        Anchor it again with :meth:`start`."""
        if not (0.0 < real_time_factor < math.inf and max_catch_up >= 1):
            raise ValueError(f"real_time_factor must be > 0, max_catch_up >= 1: {real_time_factor}, {max_catch_up}")
        self.real_time_factor = float(real_time_factor)
        self.max_catch_up = int(max_catch_up)

    def start(self, now_s: float, k: int) -> None:
        """Anchor the schedule: sample ``k`` is due at wall time ``now_s``."""
        self.t0, self.k0 = float(now_s), int(k)

    def due(self, now_s: float) -> int:
        """The sample the wall clock asks for at ``now_s`` (rounded to the nearest)."""
        return self.k0 + int((now_s - self.t0) * self.real_time_factor / self.period_s + 0.5)

    def owed(self, now_s: float, k: int) -> int:
        """Samples to publish at ``now_s`` when sample ``k`` was the last one published (0: none
        due yet); a lag beyond ``max_catch_up`` slips (class docstring) and returns 1."""
        owed = self.due(now_s) - int(k)
        if owed <= self.max_catch_up:
            return max(owed, 0)
        lag_s = (owed - 1) * self.period_s
        self.slips += 1
        self.slipped_s += lag_s
        self.last_slip = (f"{owed} samples due at once ({lag_s * 1e3:.0f} ms of sim time late: the plant did not run): "
                          f"sim time slipped, schedule re-anchored")
        self.start(now_s, int(k) + 1)
        return 1


class PlantCore:
    """Sample-period stepping of :class:`HeliModel` (module docstring)."""

    def __init__(
        self,
        model: HeliModel,
        limits: ActuatorLimits,
        period_s: float,
        initial_rpy: Sequence[float] = (0.0, 0.0, 0.0),
        hold_s: float = 0.0,
        initial_command: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    ) -> None:
        if not 0.0 < period_s < math.inf:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.model = model
        self.limits = limits
        self.period_s = float(period_s)
        self.initial_rpy = tuple(float(a) for a in initial_rpy)
        self.hold_s = float(hold_s)
        self.initial_command = tuple(float(x) for x in initial_command)
        self.counts: Counter[str] = Counter()
        self.last_reason: dict[str, str] = {}
        self.k = 0
        self.reset()

    # --- commands --------------------------------------------------------------
    def set_command(self, u: Sequence[float]) -> tuple[str, ...]:
        """Hold ``u`` (4 finite values) from now on, clipped at the actuator limits.

        Returns the clipped channels (counted as ``saturated_commands`` and
        ``saturated_<channel>``). Raises ValueError for a wrong length or non-finite value.
        """
        sat, hit = self.limits.saturate(u)
        if hit:
            self.counts["saturated_commands"] += 1
            for c in hit:
                self.counts[f"saturated_{c}"] += 1
            self.last_reason["saturated_commands"] = f"{[float(x) for x in u]} clipped to {list(sat)} ({', '.join(hit)})"
        self.u = sat
        return hit

    # --- time ------------------------------------------------------------------
    def reset(self) -> None:
        """Sim time back to 0 (sample 0): initial attitude at rest, hold, initial command."""
        self.k = 0
        self._restart_model(0.0)
        self.set_command(self.initial_command)

    def _restart_model(self, t: float) -> None:
        self.model.reset(rpy=self.initial_rpy, time=t)
        self.hold_until = t + self.hold_s
        self.model.held = self.hold_s > 0.0

    @property
    def holding(self) -> bool:
        """The gimbal is still held at the initial attitude."""
        return self.model.time < self.hold_until - 1e-9

    def advance(self) -> bool:
        """Step one sample period with the held command; k += 1.

        Returns False if the step ended non-finite: then the model was reset to the initial
        attitude at the current sim time with the initial command (counted as
        ``nonfinite_resets``) and stepped from there, so the sample is finite all the same.
        """
        m = self.model
        m.held = self.holding
        try:
            m.step(self.u, self.period_s)
            ok = self.outputs_finite()
        except NonFiniteStateError as e:
            ok, reason = False, str(e)
        else:
            reason = "non-finite outputs after a finite state"
        if not ok:
            self.counts["nonfinite_resets"] += 1
            self.last_reason["nonfinite_resets"] = reason
            t = self.k * self.period_s
            self._restart_model(t)
            self.u = self.limits.saturate(self.initial_command)[0]
            m.held = self.holding
            try:
                m.step(self.u, self.period_s)
            except NonFiniteStateError:  # not seen with the robust core; the reset state then stands
                self.counts["nonfinite_resets"] += 1
        self.k += 1
        m.time = self.k * self.period_s  # exact t_k: no drift from summing periods
        return ok

    def outputs_finite(self) -> bool:
        """Every value a sample publishes is finite (state, rates, specific force, field, rotor)."""
        return self.model.outputs_finite()
