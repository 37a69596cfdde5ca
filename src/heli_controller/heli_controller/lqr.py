"""controller.type 'lqr': discrete LQR with integral action on the attitude error; no ROS.

Plant: the hover linear model of the plant core (config/lqr_plant.yaml, written by
``python -m heli_model_sim.linearize`` from belt_cpx.yaml; states FLU roll, pitch, yaw, p, q, r
and the four flapping angles, inputs U_lat, U_lon, U_ped, about U_col = the model's
hover_collective, the file's ``collective``). U_col is held at ``driver.collective``, the one
held-collective parameter of the node for every controller (launch_rig and the offline closed
loop set it from the model YAML, as for the PID). Design, at Ts = sample_period (50 Hz)::

    Ad, Bd = zero-order-hold discretisation (expm of [[A, B], [0, 0]] Ts)
    xi[k+1] = xi[k] + Ts (y[k] - r[k])           integral of the attitude error (3 states)
    Aa = [[Ad, 0], [Ts C, I]], Ba = [[Bd], [0]]  C picks roll, pitch, yaw
    P = solve_discrete_are(Aa, Ba, Q, R), K = (R + Ba' P Ba)^-1 Ba' P Aa   (3 x 13)
    u[k] = sat(-K [wrap(y - r), w, z_hat, xi])   U_col = driver.collective

Q = diag(q_attitude (3), q_rates (3), q_flapping x 4, q_integral (3)), R = diag(r (3)): ROS
parameters ``lqr.*``; a change redesigns K (configure, called from the node's post-set callback).
The integral removes the steady-state error the gravity torque (and the Coulomb friction the
linear model leaves out) would leave away from hover.

Flapping states are not measured. Their rows of the model depend only on the body rates, the
flapping angles themselves and the inputs (Mettler's form, erratum 7: tau_f beta' = -tau_f q -
beta + A_lon U_lon + A_c c, ...), all known here, and they are fast and stable (poles -20 and
-3.3 1/s on belt_cpx.yaml): a model-driven reduced observer z_hat[k+1] = Ad_zz z_hat + Ad_zm x_m
+ Bd_z u (x_m = measured attitude and rates, u the saturated command) converges at the rotor's
own time constants with no output-injection gain to tune, and the LQR keeps its full-state
design. (An excitation added after the controller is not in u: z_hat then lags by that part.)

Measured rates may be low-pass filtered first (lqr.rate_filter_time_constant, tau; the design
does not model that lag, so keep tau well below the closed-loop time constants).

The attitude reference may be low-pass filtered first (lqr.reference_filter_time_constant, tau_r,
default 0 = none): a prefilter outside the loop, r_f[k] = r_f[k-1] + Ts/(tau_r + Ts) wrap(r[k] - r_f[k-1])
(backward Euler; yaw wrapped), the error and the integral then on wrap(y - r_f). It slows what the loop
is asked to follow (a 40 deg yaw step no longer drives the roll coupling at full rate) and leaves the
feedback, so the loop margins, unchanged. Bumpless: after a reset (and when it is switched on) r_f
starts at the measured attitude, so the first error is a fraction of the reference change, not all of
it. A non-finite sample does not stay in the filter (it restarts at the next finite one).

With the prefilter on, its rate may be the rate states' reference too (lqr.reference_rate_feedforward,
default false): w_ref[k] = body_rates(y[k], wrap(r_f[k] - r_f[k-1]) / Ts) (the filtered reference's ZYX
Euler-angle rates as FLU body rates at the measured attitude, heli_msgs_py.kinematics), and the rate part
of the state error is w - w_ref instead of w - 0: the reference model x_ref = [r_f, w_ref] the loop follows,
so it no longer brakes against the reference's own motion (the lag the integral then winds up on), and a yaw
turn at a tilt asks for the body roll rate it needs (p = roll' - sin(pitch) yaw'). Outside the loop like the
prefilter: the loop margins are unchanged. Zero on the first sample after a (re)start of the filter.

Design delay (lqr.design_delay_samples, d, 0 or 1, default 0). With d = 1 the design assumes the command
computed at sample k acts over [k+1, k+2] (the hardware's N3 = N1 + 1 timing; the lockstep graph's command acts
over [k, k+1]): the previous command u[k-1] (the controller's own saturated output, known exactly) becomes a
state of the design model::

    x[k+1] = Ad x + Bd u[k-1],  u[k-1] -> u[k]       Aa = [[Ad, Bd, 0], [0, 0, 0], [Ts C, 0, I]], Ba = [[0], [I], [0]]
    u[k] = sat(-K [wrap(y - r), w, z_hat, u[k-1], xi])                 (3 x 16)

and the flapping observer is driven by the command that acts in that interval in the design's timing,
z_hat[k+1] = Ad_zz z_hat + Ad_zm x_m + Bd_z u[k-1]. Q of u[k-1] is 0 (its cost is R's, one sample earlier).
On the lockstep loop (no delay) it is a deliberately conservative design: it gives higher phase margins for the same
weights (heli_controller README); d = 0 is today's design, outputs bit-identical.

Anti-windup: conditional integration per axis (xi_j does not integrate while input j is
at its limit and the integration would push it further), and |xi| <= integral_limit per axis.
Yaw errors are wrapped to (-pi, pi], as the PID's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
import yaml

from heli_controller.config import PLANT_FILE, default_params_file
from heli_controller.controller import NonFiniteOutput, Outputs
from heli_msgs_py import actuator_limits
from heli_msgs_py.channels import AXES, LATERAL, LONGITUDINAL, PEDAL
from heli_msgs_py.kinematics import body_rates
from heli_msgs_py.spec import Spec, in_range
from heli_msgs_py.units import wrap_angle

N_MEASURED = 6  # roll, pitch, yaw, p, q, r
N_INT = 3  # integral states (roll, pitch, yaw error)
WEIGHT_RANGE = (0.0, 1.0e6)  # Q entries (1/rad^2, s^2/rad^2, 1/(rad s)^2)
R_RANGE = (1.0e-3, 1.0e6)  # R entries (1/input^2): > 0, R must be positive definite
INTEGRAL_LIMIT_RANGE = (0.0, 100.0)  # rad s
RATE_FILTER_RANGE = (0.0, 1.0)  # s
REFERENCE_FILTER_RANGE = (0.0, 5.0)  # s
DESIGN_DELAY_RANGE = (0, 1)  # samples: the command delay the design assumes (0: lockstep timing, 1: N3 = N1 + 1)
DRIVEN = (LATERAL, LONGITUDINAL, PEDAL)  # actuator channel of input j (= of axis j: roll, pitch, yaw)


@dataclass(frozen=True)
class LinearPlant:
    """x' = A x + B u about hover (continuous time), u = (U_lat, U_lon, U_ped), U_col = collective."""

    a: np.ndarray
    b: np.ndarray
    collective: float
    states: tuple[str, ...]

    @property
    def n(self) -> int:
        """State dimension (measured + flapping)."""
        return self.a.shape[0]


def load_plant(path: str | Path | None = None) -> LinearPlant:
    """The plant file (default: config/lqr_plant.yaml of this package); ValueError if malformed."""
    p = Path(path) if path else default_params_file(PLANT_FILE)
    doc = yaml.safe_load(p.read_text())
    try:
        a = np.array(doc["A"], dtype=float)
        b = np.array(doc["B"], dtype=float)
        states = tuple(doc["states"])
        col = float(doc["collective"])
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{p}: not a linear plant file ({e!r})") from None
    n = a.shape[0] if a.ndim == 2 else 0
    if n <= N_MEASURED or a.shape != (n, n) or b.shape != (n, 3) or len(states) != n or tuple(states[:3]) != AXES:
        raise ValueError(f"{p}: A {a.shape}, B {b.shape}, states {states}: need n > 6 states starting {AXES}, p, q, r and 3 inputs")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and math.isfinite(col)):
        raise ValueError(f"{p}: non-finite entries")
    return LinearPlant(a, b, col, states)


def discretize(a: np.ndarray, b: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold (Ad, Bd) at sample time ``ts`` s: expm([[A, B], [0, 0]] ts)."""
    n, m = b.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n], blk[:n, n:] = a, b
    e = scipy.linalg.expm(blk * ts)
    return e[:n, :n], e[:n, n:]


def augment_delay(ad: np.ndarray, bd: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(Aa, Ba) of the delay design: state [x, u[k-1], xi], x[k+1] = ad x + bd u[k-1], u[k-1] -> u[k] (module docstring)."""
    n, m = bd.shape
    aa = np.zeros((n + m + N_INT, n + m + N_INT))
    aa[:n, :n], aa[:n, n:n + m] = ad, bd
    aa[n + m:, :N_INT] = ts * np.eye(N_INT)
    aa[n + m:, n + m:] = np.eye(N_INT)
    ba = np.zeros((n + m + N_INT, m))
    ba[n:n + m] = np.eye(m)
    return aa, ba


def augment(ad: np.ndarray, bd: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(Aa, Ba) with the integral states xi[k+1] = xi[k] + ts (roll, pitch, yaw)[k] appended."""
    n, m = bd.shape
    aa = np.eye(n + N_INT)
    aa[:n, :n] = ad
    aa[n:, :N_INT] = ts * np.eye(N_INT)
    ba = np.zeros((n + N_INT, m))
    ba[:n] = bd
    return aa, ba


@dataclass(frozen=True)
class Weights:
    """Diagonal LQR weights."""

    q_attitude: tuple[float, float, float]
    q_rates: tuple[float, float, float]
    q_flapping: float
    q_integral: tuple[float, float, float]
    r: tuple[float, float, float]

    def q_diag(self, n_flap: int) -> np.ndarray:
        """diag(Q) over [attitude, rates, flapping, integral]."""
        return np.array([*self.q_attitude, *self.q_rates, *([self.q_flapping] * n_flap), *self.q_integral], dtype=float)


@dataclass(frozen=True)
class Design:
    """A gain and the discrete model it was designed on."""

    k: np.ndarray  # (3, n + 3)
    ad: np.ndarray  # (n, n)
    bd: np.ndarray  # (n, 3)
    ts: float
    spectral_radius: float  # of Aa - Ba K (< 1: stable)
    delay: int = 0  # lqr.design_delay_samples: K is (3, n + 6) over [x, u[k-1], xi] when 1

    @property
    def i0(self) -> int:
        """Column of K where the integral states start."""
        return self.ad.shape[0] + (self.bd.shape[1] if self.delay else 0)


def design(plant: LinearPlant, ts: float, w: Weights, delay: int = 0) -> Design:
    """DARE design on the augmented 50 Hz model (``delay`` 1: with the previous command as a state, module
    docstring); ValueError if no stabilising gain results."""
    if delay not in DESIGN_DELAY_RANGE:
        raise ValueError(f"lqr.design_delay_samples must be 0 or 1, got {delay!r}")
    ad, bd = discretize(plant.a, plant.b, ts)
    qd = w.q_diag(plant.n - N_MEASURED)
    if delay:
        aa, ba = augment_delay(ad, bd, ts)
        qd = np.concatenate([qd[:plant.n], np.zeros(bd.shape[1]), qd[plant.n:]])
    else:
        aa, ba = augment(ad, bd, ts)
    q = np.diag(qd)
    r = np.diag(np.asarray(w.r, dtype=float))
    try:
        p = scipy.linalg.solve_discrete_are(aa, ba, q, r)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise ValueError(f"lqr: no solution of the Riccati equation for these weights ({e})") from None
    k = np.linalg.solve(r + ba.T @ p @ ba, ba.T @ p @ aa)
    rho = float(np.max(np.abs(np.linalg.eigvals(aa - ba @ k)))) if np.all(np.isfinite(k)) else math.inf
    if not rho < 1.0:
        raise ValueError(f"lqr: the gain for these weights does not stabilise the model (spectral radius {rho:.4g})")
    return Design(k, ad, bd, ts, rho, int(delay))


def weights_of(values: dict[str, Any]) -> Weights:
    """Weights from the lqr.* parameters."""
    return Weights(tuple(values["lqr.q_attitude"]), tuple(values["lqr.q_rates"]), float(values["lqr.q_flapping"]),
                   tuple(values["lqr.q_integral"]), tuple(values["lqr.r"]))  # type: ignore[arg-type]


_plants: dict[str, LinearPlant] = {}


def _plant(values: dict[str, Any]) -> LinearPlant:
    key = str(values["lqr.plant_file"])
    if key not in _plants:
        _plants[key] = load_plant(key or None)
    return _plants[key]


class LqrController:
    """LQR + integral action + flapping observer (module docstring)."""

    uses_rates = True

    def __init__(self, values: dict[str, Any]) -> None:
        self.plant = _plant(values)
        lim = actuator_limits.load()
        self.lo = np.array([lim.lo[c] for c in DRIVEN])
        self.hi = np.array([lim.hi[c] for c in DRIVEN])
        self._key: tuple | None = None
        self.configure(values)
        self.reset()

    @staticmethod
    def specs() -> list[Spec]:
        """The lqr.* parameters with their defaults."""
        q, r, lim = in_range(*WEIGHT_RANGE), in_range(*R_RANGE), in_range(*INTEGRAL_LIMIT_RANGE)
        return [
            Spec("lqr.q_attitude", [1000.0, 1000.0, 1000.0], "Q of the roll, pitch, yaw errors (1/rad^2)", q),
            Spec("lqr.q_rates", [20.0, 20.0, 20.0], "Q of the body rates p, q, r (s^2/rad^2)", q),
            Spec("lqr.q_flapping", 0.0, "Q of each flapping angle (1/rad^2)", q),
            Spec("lqr.q_integral", [3000.0, 3000.0, 3000.0], "Q of the integrals of the roll, pitch, yaw errors (1/(rad s)^2)", q),
            Spec("lqr.r", [3.0, 3.0, 1000.0], "R of U_lat, U_lon, U_ped (1/input^2, > 0)", r),
            Spec("lqr.rate_filter_time_constant", 0.05, "first-order low-pass of the measured body rates, s (0 = none; "
                 "the gyro carries rotor vibration the PID, on the estimated attitude, does not see)", in_range(*RATE_FILTER_RANGE)),
            Spec("lqr.reference_filter_time_constant", 0.0, "first-order low-pass of the attitude reference (roll, pitch, yaw), s "
                 "(0 = none): a prefilter outside the loop, bumpless from the measured attitude after a reset",
                 in_range(*REFERENCE_FILTER_RANGE)),
            Spec("lqr.reference_rate_feedforward", False, "with the reference prefilter on: its rate (as FLU body rates "
                 "at the measured attitude) is the rate states' reference, w - w_ref instead of w (outside the loop: "
                 "margins unchanged; false = the rates regulated to 0)"),
            Spec("lqr.design_delay_samples", 0, "command delay the design assumes, samples: 0 = the lockstep timing (the "
                 "command of k acts over [k, k+1]), 1 = N3 = N1 + 1 (acts from k+1; the previous command is a design state "
                 "and drives the flapping observer; on the lockstep loop a more conservative design, higher margins)",
                 in_range(*DESIGN_DELAY_RANGE)),
            Spec("lqr.integral_limit", 1.0, "|integral of each attitude error| <= this (rad s): anti-windup bound", lim),
            Spec("lqr.plant_file", "", f"linear plant YAML ('' = share/heli_controller/config/{PLANT_FILE})", read_only=True),
        ]

    @staticmethod
    def check(values: dict[str, Any]) -> str | None:
        """A reason if the weights give no stabilising gain, the plant file is bad or the lists have the wrong length."""
        for k, n in (("lqr.q_attitude", 3), ("lqr.q_rates", 3), ("lqr.q_integral", 3), ("lqr.r", 3)):
            if len(values[k]) != n:
                return f"{k} must have {n} values, got {len(values[k])}"
        delay = values["lqr.design_delay_samples"]
        if delay not in DESIGN_DELAY_RANGE or isinstance(delay, bool):
            return f"lqr.design_delay_samples must be 0 or 1, got {delay!r}"
        try:
            design(_plant(values), float(values["sample_period"]), weights_of(values), int(delay))
        except OSError as e:
            return f"lqr.plant_file: {e}"
        except ValueError as e:
            return str(e)
        return None

    def configure(self, values: dict[str, Any]) -> None:
        """Redesign K when the weights or the sample period changed (the integral and observer states are kept)."""
        w, ts = weights_of(values), float(values["sample_period"])
        self.integral_limit = float(values["lqr.integral_limit"])
        self.collective = float(values["driver.collective"])
        self.rate_tau = float(values["lqr.rate_filter_time_constant"])
        self.ref_tau = float(values["lqr.reference_filter_time_constant"])
        self.ref_ff = bool(values["lqr.reference_rate_feedforward"])
        delay = int(values["lqr.design_delay_samples"])
        if (w, ts, delay) != self._key:
            self.design = design(self.plant, ts, w, delay)
            self._key = (w, ts, delay)
        if hasattr(self, "xi"):
            self.xi = np.clip(self.xi, -self.integral_limit, self.integral_limit)

    @property
    def gain(self) -> np.ndarray:
        """K (3 x (n + 3); 3 x (n + 6) with the design delay) in use."""
        return self.design.k

    def reset(self) -> None:
        """Integrals, the flapping estimate and the previous command to zero."""
        self.xi = np.zeros(N_INT)
        self.u_prev = np.zeros(len(DRIVEN))  # the last saturated command (a design state when design_delay_samples = 1)
        self.z_hat = np.zeros(self.plant.n - N_MEASURED)
        self.w_f: np.ndarray | None = None  # filtered body rates (None: take the next sample as it is)
        self.r_f: np.ndarray | None = None  # filtered reference (None: start at the next measured attitude)
        self._state = [0.0] * (len(AXES) * 8)

    def update(self, ref_rpy: Sequence[float], rpy: Sequence[float], rates: Sequence[float], dt: float) -> Outputs:
        """u = sat(-K [wrap(y - r), w - w_ref, z_hat, xi]) (w_ref = 0 without lqr.reference_rate_feedforward); then xi
        and z_hat advance one sample."""
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, got {dt}")
        r = np.asarray(ref_rpy, dtype=float)
        y = np.asarray(rpy, dtype=float)
        w = np.asarray(rates, dtype=float)
        w_ref = None
        if self.ref_tau > 0:
            r_prev = self.r_f
            r = self._prefilter(r, y, dt)
            if self.ref_ff and r_prev is not None and self.r_f is not None:
                w_ref = body_rates(y, wrap_angle(self.r_f - r_prev) / dt)
        else:
            self.r_f = None
        if self.w_f is not None and self.rate_tau > 0:  # backward-Euler first-order low-pass
            w = self.w_f + dt / (self.rate_tau + dt) * (w - self.w_f)
        self.w_f = w
        xm = np.concatenate([y, w])
        e = wrap_angle(y - r)
        d = self.design
        k = d.k
        ew = w if w_ref is None else w - w_ref  # the rates' error (the reference's rate: lqr.reference_rate_feedforward)
        x = np.concatenate([e, ew, self.z_hat, self.u_prev, self.xi] if d.delay else [e, ew, self.z_hat, self.xi])
        u_lin = -k @ x
        u = np.clip(u_lin, self.lo, self.hi)
        sat = u != u_lin
        if not np.all(np.isfinite(u)):
            raise NonFiniteOutput(f"non-finite LQR output {u_lin.tolist()} (x = {x.tolist()})")
        # conditional integration per axis: no integration that would push an input further into its limit
        i0 = d.i0
        n_i = k[np.arange(N_INT), i0 + np.arange(N_INT)]  # dU_j / dxi_j
        push = sat & (-n_i * e * (u_lin - u) > 0)
        self.xi = np.clip(self.xi + dt * np.where(push, 0.0, e), -self.integral_limit, self.integral_limit)
        u_act = self.u_prev if d.delay else u  # the command acting over [k, k+1] in the design's timing
        self.z_hat = d.ad[N_MEASURED:, :N_MEASURED] @ xm + d.ad[N_MEASURED:, N_MEASURED:] @ self.z_hat + d.bd[N_MEASURED:] @ u_act
        self.u_prev = u
        p_part = -k[:, :3] @ e
        d_part = -k[:, 3:i0] @ x[3:i0]
        i_part = -k[:, i0:] @ x[i0:]
        st: list[float] = []
        for j in range(len(AXES)):
            st += [float(r[j]), float(y[j]), float(-e[j]), float(p_part[j]), float(i_part[j]), float(d_part[j]), float(u[j]), float(sat[j])]
        self._state = st
        return (self.collective, float(u[0]), float(u[1]), float(u[2]))

    def _prefilter(self, r: np.ndarray, y: np.ndarray, dt: float) -> np.ndarray:
        """One backward-Euler step of the reference low-pass (module docstring); r itself while non-finite."""
        prev = y if self.r_f is None else self.r_f
        r_f = wrap_angle(prev + dt / (self.ref_tau + dt) * wrap_angle(r - prev))
        if not np.all(np.isfinite(r_f)):
            self.r_f = None
            return r
        self.r_f = r_f
        return r_f

    def state_values(self) -> list[float]:
        """pid_state values: per axis reference, measurement, error (r - y), p = attitude feedback,
        i = integral feedback, d = rate + flapping (+ previous command, design delay 1) feedback (the parts of the axis'
        input), output, saturated."""
        return self._state
