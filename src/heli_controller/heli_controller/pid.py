"""Discrete PID core (thesis section 2.7, eq. 2.21), no ROS.

Eq. 2.21 (thesis)::

    c[k] = c[0] + Kp e[k] + Ki Ts sum_{j=0}^{k-1} e[j] + Kd (e[k] - e[k-1]) / Ts

implemented per sample k (dt = Ts, or the measured sample interval) as::

    e[k]   = r[k] - y[k]                        (wrapped to (-pi, pi] for yaw)
    P[k]   = Kp e[k]
    I[k]   = Ki Ts sum_{j<k} e[j]               (the *term* is stored: Ki changes are bumpless)
    D[k]   = Kd x'_f[k]   with x = e (derivative_on='error', eq. 2.21)
             or -Kd y'_f[k] (derivative_on='measurement', default: no kick on a setpoint step)
             or -Kd w_f[k]  (derivative_on='rate': w = the axis' measured angular rate, rad/s,
                             passed to update(); no kick on a setpoint step, no sample of lag)
             x'_f = first-order filtered difference, tau_d x'_f' + x'_f = dx/dt, backward Euler:
             x'_f[k] = (tau_d x'_f[k-1] + (x[k] - x[k-1])) / (tau_d + Ts)   (tau_d = 0: eq. 2.21)
             w_f[k]  = (tau_d w_f[k-1] + Ts w[k]) / (tau_d + Ts)   (the same filter; tau_d = 0: w[k])
    u[k]   = P + I + D ;  output = clamp(v, u_clamp_min, u_clamp_max)
    v[k]   = u[k]  (lead_time_constant T = 0, the default: eq. 2.21)
             or the lead C(s) = (T s + 1) / (a T s + 1) of u (a = lead_ratio in (0, 1)), backward Euler,
             as C = 1/a - (1/a - 1) / (a T s + 1):
             f[k] = (a T f[k-1] + Ts u[k]) / (a T + Ts) ;  v[k] = u[k] / a - (1/a - 1) f[k]
    I[k+1] = clamp(I[k] + Ki Ts e[k] + AW, i_clamp_min, i_clamp_max)

The setpoint weight b (setpoint_weight, default 1) makes P act on b r - y (Astrom's 2-DOF PID):
P[k] = Kp (e[k] - (1 - b) r[k]); I and D are unchanged (b = 1: eq. 2.21; not on a wrapped axis).

c[0] (the output bias of eq. 2.21) is the driver offset (driver.py). On the first sample
after a reset x[k-1] = x[k] (no derivative); the rate mode needs no history (its first
sample already has D); the lead starts from f = u (v = u: no kick), and keeps f, the low-passed u (= u in
steady state), across a change of T or a: bumpless as the integral. For the rig's axes the rate is the FLU body rate (p, q, r for roll,
pitch, yaw; pid_controller.py), the small-angle map the LQR's rate states use. Anti-windup AW: 'none' (only the i clamps),
'conditional_integration' (do not integrate while the output is saturated and the error
pushes further into saturation), 'back_calculation' (AW = Ts/Tt (output - u), Tt =
tracking_time_constant, 0 -> sqrt(Kd/Ki), or Kp/Ki without D); both see v, the output after the lead. |e| <= error_deadband
stops integration (control_toolbox semantics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from heli_msgs_py.units import wrap_angle

INF = math.inf
ANTIWINDUP_STRATEGIES: tuple[str, ...] = ("none", "back_calculation", "conditional_integration")
DERIVATIVE_MODES: tuple[str, ...] = ("measurement", "error", "rate")
RATE_MODE = "rate"  # D on the measured angular rate (update(..., rate=w))


@dataclass(frozen=True)
class PidGains:
    """Gains and options of one axis (names as control_toolbox's PidROS where it has one).

    Units: error in rad, output in PID units (the driver maps it to a model input).
    """

    p: float = 0.0  # Kp, 1/rad
    i: float = 0.0  # Ki, 1/(rad s)
    d: float = 0.0  # Kd, s/rad
    i_clamp_min: float = -INF  # bounds of the integral term (output units)
    i_clamp_max: float = INF
    u_clamp_min: float = -INF  # bounds of the output
    u_clamp_max: float = INF
    antiwindup_strategy: str = "none"
    tracking_time_constant: float = 0.0  # Tt, s (back_calculation); 0 = default
    error_deadband: float = 0.0  # rad; |e| <= deadband does not integrate
    derivative_filter_time_constant: float = 0.0  # tau_d, s; 0 = raw difference (eq. 2.21)
    derivative_on: str = "measurement"  # 'measurement' | 'error' | 'rate' (update's rate, rad/s)
    wrap: bool = False  # angle error wrapped to (-pi, pi] (yaw)
    lead_time_constant: float = 0.0  # T, s, of the lead (T s + 1) / (a T s + 1) on the output; 0 = no lead (eq. 2.21)
    lead_ratio: float = 0.2  # a in (0, 1): the lead's pole at 1 / (a T); its high-frequency gain 1 / a
    setpoint_weight: float = 1.0  # b in [0, 1]: P on b r - y (1 = on the error, eq. 2.21)

    def validate(self) -> str | None:
        """A reason why these gains are invalid, or None."""
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and math.isnan(v):
                return f"{f.name} is NaN"
        for name in ("p", "i", "d", "tracking_time_constant", "error_deadband", "derivative_filter_time_constant",
                     "lead_time_constant"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                return f"{name} must be finite and >= 0, got {v}"
        if not 0.0 < self.lead_ratio < 1.0:
            return f"lead_ratio must be in (0, 1) (the lead's pole / zero ratio), got {self.lead_ratio}"
        if not 0.0 <= self.setpoint_weight <= 1.0:
            return f"setpoint_weight must be in [0, 1], got {self.setpoint_weight}"
        if self.wrap and self.setpoint_weight != 1.0:
            return f"setpoint_weight must be 1 on a wrapped axis (b r of an angle is not defined), got {self.setpoint_weight}"
        if self.i_clamp_min > self.i_clamp_max:
            return f"i_clamp_min ({self.i_clamp_min}) > i_clamp_max ({self.i_clamp_max})"
        if self.u_clamp_min > self.u_clamp_max:
            return f"u_clamp_min ({self.u_clamp_min}) > u_clamp_max ({self.u_clamp_max})"
        if self.antiwindup_strategy not in ANTIWINDUP_STRATEGIES:
            return f"antiwindup_strategy must be one of {list(ANTIWINDUP_STRATEGIES)}, got {self.antiwindup_strategy!r}"
        if self.derivative_on not in DERIVATIVE_MODES:
            return f"derivative_on must be one of {list(DERIVATIVE_MODES)}, got {self.derivative_on!r}"
        return None

    def tracking_tc(self) -> float:
        """Tt of back-calculation (s): the parameter, or sqrt(Ti Td) = sqrt(Kd/Ki), or Ti = Kp/Ki."""
        if self.tracking_time_constant > 0:
            return self.tracking_time_constant
        if self.i <= 0:
            return INF
        if self.d > 0:
            return math.sqrt(self.d / self.i)
        return self.p / self.i if self.p > 0 else 1.0


@dataclass(frozen=True)
class PidOutput:
    """One sample of the PID state, fields in heli_msgs_py.channels.PID_STATE_FIELDS order."""

    reference: float
    measurement: float
    error: float
    p: float
    i: float
    d: float
    output: float
    saturated: bool

    def values(self) -> list[float]:
        """Values in PID_STATE_FIELDS order (saturated as 0.0 / 1.0)."""
        return [self.reference, self.measurement, self.error, self.p, self.i, self.d, self.output, float(self.saturated)]


class Pid:
    """One discrete PID axis. ``update`` once per sample."""

    def __init__(self, gains: PidGains | None = None) -> None:
        self._g = PidGains()
        self.set_gains(gains or PidGains())
        self.reset()

    @property
    def gains(self) -> PidGains:
        """Current gains."""
        return self._g

    @property
    def i_term(self) -> float:
        """Integral term I[k] the next update will use (output units)."""
        return self._i

    def set_gains(self, gains: PidGains) -> None:
        """Replace the gains (raises ValueError with the reason if invalid).

        Bumpless: the stored integral *term* is kept (only re-clamped to the new i clamps),
        so a change of Ki does not move the output; changes of Kp/Kd act on the next sample;
        switching derivative_on restarts the derivative (no kick).
        """
        reason = gains.validate()
        if reason:
            raise ValueError(reason)
        old = self._g
        self._g = gains
        if hasattr(self, "_i"):
            self._i = min(max(self._i, gains.i_clamp_min), gains.i_clamp_max)
            if gains.derivative_on != old.derivative_on:  # x changes meaning (e <-> y <-> w): no kick
                self._x_prev = None
                self._dx_f = 0.0
            if gains.lead_time_constant <= 0:  # lead off: it restarts from v = u when switched on again
                self._lead_f = None

    def update_gains(self, **changes: object) -> None:
        """``set_gains(replace(gains, **changes))``."""
        self.set_gains(replace(self._g, **changes))

    def reset(self, i_term: float = 0.0) -> None:
        """Integrator reset (to ``i_term``) and forget the derivative history."""
        self._i = min(max(float(i_term), self._g.i_clamp_min), self._g.i_clamp_max)
        self._x_prev: float | None = None  # e[k-1] or y[k-1]
        self._dx_f = 0.0  # filtered derivative of x (1/s units of x; the filtered rate in rate mode)
        self._lead_f: float | None = None  # the lead's low-passed u (output units); None: next sample starts it at u

    def update(self, reference: float, measurement: float, dt: float, rate: float | None = None) -> PidOutput:
        """One sample: returns the state incl. the (clamped) output. ``dt`` in s, > 0. ``rate``: the
        axis' measured angular rate (rad/s), used (and required) only with derivative_on='rate'."""
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, got {dt}")
        g = self._g
        e = reference - measurement
        if g.wrap:
            e = wrap_angle(e)
        tau = g.derivative_filter_time_constant
        if g.derivative_on == RATE_MODE:
            if rate is None:
                raise ValueError("derivative_on 'rate' needs the measured rate (update(..., rate=w))")
            self._dx_f = (tau * self._dx_f + dt * float(rate)) / (tau + dt) if tau > 0 else float(rate)
        else:
            x = e if g.derivative_on == "error" else measurement
            if self._x_prev is None:
                dx = 0.0
            else:
                dx = x - self._x_prev
                if g.wrap:
                    dx = wrap_angle(dx)
            self._x_prev = x
            self._dx_f = (tau * self._dx_f + dx) / (tau + dt)
        p_term = g.p * e if g.setpoint_weight == 1.0 else g.p * (e - (1.0 - g.setpoint_weight) * reference)
        i_term = self._i
        d_term = g.d * self._dx_f if g.derivative_on == "error" else -g.d * self._dx_f
        u = p_term + i_term + d_term
        if g.lead_time_constant > 0:  # v = u / a - (1/a - 1) f, f = u low-passed with a T (backward Euler)
            at = g.lead_ratio * g.lead_time_constant
            f = u if self._lead_f is None else (at * self._lead_f + dt * u) / (at + dt)
            self._lead_f = f if math.isfinite(f) else self._lead_f  # a non-finite sample is not kept
            u = u / g.lead_ratio - (1.0 / g.lead_ratio - 1.0) * f
        out = min(max(u, g.u_clamp_min), g.u_clamp_max)
        saturated = out != u

        # integral for the next sample (eq. 2.21: the sum runs to k-1)
        inc = g.i * dt * e if abs(e) > g.error_deadband else 0.0
        if g.antiwindup_strategy == "conditional_integration":
            if saturated and inc * (u - out) > 0:
                inc = 0.0
        elif g.antiwindup_strategy == "back_calculation":
            tt = g.tracking_tc()
            if math.isfinite(tt):
                inc += min(dt / tt, 1.0) * (out - u)  # factor <= 1: never over-corrects
        self._i = min(max(self._i + inc, g.i_clamp_min), g.i_clamp_max)
        return PidOutput(float(reference), float(measurement), float(e), p_term, i_term, d_term, out, saturated)
