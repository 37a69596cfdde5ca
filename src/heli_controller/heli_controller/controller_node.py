"""Controller node shell (executable controller_node, alias pid_node; node /heli/pid): any controller.type, event-driven on `attitude`.

The controller (heli_controller.controller: 'pid' = three discrete PIDs + output driver,
'lqr' = heli_controller.lqr) is pure; this shell holds the role-independent logic once:
subscribes attitude (QuaternionStamped, FLU), the body rates when the controller uses them
(``rates.source``: 'imu' = angular_velocity of sensor_msgs/Imu on imu/data, the estimator's;
'vector3' = Vector3Stamped on ground_truth/rates, the plant's truth; paired with the attitude
by stamp) and attitude_ref (Vector3Stamped, used when reference.profile = 'topic');
publishes actuator_cmd (stamped with the attitude stamp it answers, u = u_controller +
u_excitation), pid_state (the controller's per-axis state) and /diagnostics. Parameters:
see README.md and config/pid.yaml.

Stamps and time (README.md "Stamps, time jumps, diagnostics"): an attitude stamped more than
``stamp_window`` s ahead of or behind the node clock is rejected and counted (heli_msgs_py.stamps);
on the wall-clock path the offset of the attitude stamps' clock (the rig computer's: the estimator
keeps the imu stamps) against the node clock is measured, shown (``clock_offset_*``), compensated
in the staleness and stamp checks up to ``clock_offset_limit`` s and refused beyond it (ERROR
naming it; heli_msgs_py.shell_offset); a backward jump of the clock (rclpy jump callback) or a stamp regression restarts the controller and
the stamp state, so the loop resumes on the next sample. /diagnostics runs on the steady clock.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.clock import Clock, ClockType, TimeJump
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from heli_controller import controller as ctl
from heli_controller.controller import NonFiniteOutput
from heli_controller.excitation import add_and_saturate
from heli_controller.node_params import RATE_SOURCES, excitation_of, param_specs
from heli_controller.profiles import PROFILES
from heli_msgs_py import actuator_limits, cdr, executor, shell_kit, shell_offset, stamps, topics
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import params as prm
from heli_msgs_py.channels import ACTUATOR_CHANNELS, pid_state_names
from heli_msgs_py.convert import rpy_stamped_to_numpy
from heli_msgs_py.diagnostics import EventCounter
from heli_msgs_py.qos import PUBLISHER_QOS, RELIABLE_SUB_QOS
from heli_msgs_py.quaternion import to_euler_zyx
from heli_msgs_py.shell_clock import watch_time_jumps

QUAT_NORM_TOL = 1e-3  # |q| within 1 +- this is renormalised; further off is rejected
REJECTIONS = ("bad_attitude", "stale_attitude", *stamps.REJECTED, "bad_rates", "rates_missing", *shell_offset.DROPS)
RATES_KEPT = 16  # body-rate samples kept for pairing with an attitude of the same stamp
RESTARTS = ("time_jump", stamps.REGRESSION, "reset")

class ControllerNode(Node):
    """ROS shell around one controller (controller.type)."""

    def __init__(self) -> None:
        super().__init__(topics.CONTROLLER_NODE, namespace=topics.NAMESPACE)
        self.events = EventCounter()
        self._rates_subscribed: bool | None = None  # set once the controller exists (start-up check: any)
        self.values = prm.declare(self, param_specs(), on_change=self._on_params, cross_check=self._check)
        self.controller = ctl.make_controller(self.values)
        self._rates_subscribed = bool(self.controller.uses_rates)
        self.rates: dict[int, np.ndarray] = {}  # stamp ns -> FLU body rates (rad/s), the last RATES_KEPT
        self.pending: tuple[int, np.ndarray, int] | None = None  # (stamp, q, |q|) waiting for its rates
        self.gate = stamps.StampGate(round(self.values["stamp_window"] * 1e9))
        self.offset = shell_offset.ClockOffset(self.values["clock_offset_tolerance"], self.values["clock_offset_limit"],
                                               enabled=not self.get_parameter("use_sim_time").value, inputs="attitude")
        self.ref_topic = np.zeros(3)
        self.profile_start_ns: int | None = None
        self.excitation = excitation_of(self.values)
        self.excitation_start_ns: int | None = None
        self.limits = actuator_limits.load()
        self.last_age_s = math.nan
        self.stale = False
        self.received = 0  # attitude messages taken
        self.samples = 0  # attitude samples answered
        self.commands = 0
        self.wall_last_attitude: float | None = None  # time.monotonic() of the last attitude taken
        self._win: tuple[Counter, int, int] = (Counter(), 0, 0)  # events, received, commands at the last diagnostics
        self.names = pid_state_names()

        self.pub_cmd = self.create_publisher(JointState, topics.ACTUATOR_CMD, PUBLISHER_QOS)
        self.pub_state = self.create_publisher(JointState, topics.PID_STATE, PUBLISHER_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, PUBLISHER_QOS)
        # the loop's hop: serialized in and out (heli_msgs_py.cdr), per-message cost down
        self.t_cmd = cdr.joint_state_template(ACTUATOR_CHANNELS)
        self.t_state = cdr.joint_state_template(self.names)
        self.create_subscription(QuaternionStamped, topics.ATTITUDE, self._guarded(self._attitude), RELIABLE_SUB_QOS, raw=True)
        self.create_subscription(Vector3Stamped, topics.ATTITUDE_REF, self._on_ref, RELIABLE_SUB_QOS)
        if self._rates_subscribed:
            src = self.values["rates.source"]
            mtype = Imu if src == "imu" else Vector3Stamped
            self.create_subscription(mtype, RATE_SOURCES[src], self._guarded(self._rates), RELIABLE_SUB_QOS, raw=True)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._stale_timer = self.create_timer(self.values["sample_period"], self._check_stale)  # node (sim) clock
        self._diag_timer = self.create_timer(self.values["diagnostics_period"], self._on_diag_timer, clock=self.steady)
        self._jump = watch_time_jumps(self, self._on_time_jump)
        self.get_logger().info(f"controller up: type={self.values['controller.type']}, profile={self.values['reference.profile']}"
                               + (f", rates from {RATE_SOURCES[self.values['rates.source']]}" if self._rates_subscribed else ""))

    def destroy_node(self) -> None:
        """Unregister the jump callback, then the usual."""
        self._jump.unregister()
        super().destroy_node()

    def _shutting_down(self, e: Exception) -> bool:
        """True if ``e`` came from publishing while the context shuts down (SIGINT): not a fault."""
        return not self.context.ok()

    # ---------------------------------------------------------------- parameters
    def _check(self, values: dict[str, Any]) -> str | None:
        """ctl.check, and (live) no change that makes the controller use body rates when the node
        started without them (the rate subscription is made at start: e.g. a PID axis switched to
        derivative_on 'rate'; start the node with it in the params file instead)."""
        reason = ctl.check(values)
        if reason or self._rates_subscribed is None or self._rates_subscribed:
            return reason
        needs = getattr(type(self.controller), "uses_rates_of", None)
        if needs is not None and needs(values):
            return ("these parameters make the controller use the body rates (derivative_on 'rate'), but the node "
                    "started without them and is not subscribed to the rates: set them at start (params file)")
        return None

    def _on_params(self, changed: dict[str, Any]) -> None:
        """Accepted changes (already validated): apply bumplessly before the next sample."""
        self.controller.configure(self.values)  # (LQR: the gain is recomputed here, after validation)
        if "reference.profile" in changed or "reference.start_time" in changed:
            self.profile_start_ns = None
        if any(k.startswith("excitation.") for k in changed):
            self.excitation = excitation_of(self.values)
            if "excitation.profile" in changed or "excitation.start_time" in changed:
                self.excitation_start_ns = None
        if "stamp_window" in changed:
            self.gate.window_ns = round(changed["stamp_window"] * 1e9)
        if "clock_offset_tolerance" in changed or "clock_offset_limit" in changed:
            self.offset.configure(self.values["clock_offset_tolerance"], self.values["clock_offset_limit"])
        if "sample_period" in changed:
            self.destroy_timer(self._stale_timer)
            self._stale_timer = self.create_timer(self.values["sample_period"], self._check_stale)
        if "diagnostics_period" in changed:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(self.values["diagnostics_period"], self._on_diag_timer, clock=self.steady)
        shown = ", ".join(f"{k} = {list(v) if hasattr(v, 'typecode') else v}" for k, v in changed.items())  # arrays as lists
        self.get_logger().info(f"parameters changed: {shown}")

    # ---------------------------------------------------------------- inputs
    def _on_ref(self, msg: Vector3Stamped) -> None:
        _, r = rpy_stamped_to_numpy(msg)
        if not np.all(np.isfinite(r)):
            self.events.count("bad_reference", f"non-finite attitude_ref {r.tolist()}")
            return
        self.ref_topic = r

    def _reference(self, stamp_ns: int) -> np.ndarray:
        name = self.values["reference.profile"]
        if name == "topic":
            return self.ref_topic
        if self.profile_start_ns is None:
            st = self.values["reference.start_time"]
            self.profile_start_ns = stamp_ns if st < 0 else round(st * 1e9)
        return PROFILES[name].at((stamp_ns - self.profile_start_ns) * 1e-9)

    def _excite(self, u: list[float], stamp_ns: int) -> list[float]:
        """u + the excitation at this stamp (ROS clock), saturated at the actuator limits."""
        if self.excitation.profile == "none":
            return u
        if self.excitation_start_ns is None:
            st = self.values["excitation.start_time"]
            self.excitation_start_ns = stamp_ns if st < 0 else round(st * 1e9)
        t = (stamp_ns - self.excitation_start_ns) * 1e-9 - self.values["excitation.delay"]
        out, hit = add_and_saturate(u, self.excitation.at(t), self.limits.lo, self.limits.hi)
        if hit:
            self.events.count("excitation_saturated", f"u + excitation clipped on {list(hit)}")
        return out

    def _window_ns(self) -> int:
        return round(self.values["stale_samples"] * self.values["sample_period"] * 1e9)

    def _guarded(self, handler: Callable[[bytes], None]) -> Callable[[bytes], None]:
        """The subscription callback of ``handler``: an exception while the context shuts down is swallowed."""

        def callback(data: bytes) -> None:
            try:
                handler(data)
            except Exception as e:
                if not self._shutting_down(e):
                    raise

        return callback

    def _rates(self, data: bytes) -> None:
        """Body rates (FLU rad/s) by stamp; answers the attitude waiting for them."""
        try:
            if self.values["rates.source"] == "imu":
                stamp_ns, w, _ = cdr.imu_to_numpy(data)
            else:
                stamp_ns, w = cdr.vector3_stamped_to_numpy(data)
        except cdr.CdrError as e:
            self.events.count("bad_rates", f"malformed message: {e}")
            return
        if not np.all(np.isfinite(w)):
            self.events.count("bad_rates", f"non-finite body rates {w.tolist()}")
            return
        self.rates[stamp_ns] = np.asarray(w, dtype=float)
        while len(self.rates) > RATES_KEPT:
            del self.rates[min(self.rates)]
        if self.pending is not None and self.pending[0] == stamp_ns:
            self._answer(*self.pending, self.rates[stamp_ns])

    def _latest_rates(self, stamp_ns: int) -> np.ndarray:
        """Rates of the newest stamp <= stamp_ns (zeros if none): for an attitude whose own never came."""
        older = [s for s in self.rates if s <= stamp_ns]
        return self.rates[max(older)] if older else np.zeros(3)

    def _flush_pending(self) -> None:
        """An attitude still waiting for its rates when the next one arrives: answer it with the latest."""
        if self.pending is None:
            return
        stamp_ns = self.pending[0]
        self.events.count("rates_missing", f"no body rates stamped {stamp_ns * 1e-9:.3f} s: answered with the latest before it")
        self._answer(*self.pending, self._latest_rates(stamp_ns))

    def _attitude(self, data: bytes) -> None:
        self._flush_pending()
        self.received += 1
        self.wall_last_attitude = time.monotonic()
        try:
            stamp_ns, q = cdr.quaternion_stamped_to_numpy(data)
        except cdr.CdrError as e:
            self.events.count("bad_attitude", f"malformed message: {e}")
            return
        n = float(np.linalg.norm(q)) if np.all(np.isfinite(q)) else math.nan
        if not abs(n - 1.0) <= QUAT_NORM_TOL:
            self.events.count("bad_attitude", f"quaternion {q.tolist()} (|q| = {n:.6g})")
            return
        now_ns = self.offset.screen(stamp_ns, self.get_clock().now().nanoseconds, self.events)
        if now_ns is None:  # held while the clock offset is measured, or refused
            return
        self.last_age_s = (now_ns - stamp_ns) * 1e-9
        window = self._window_ns()
        if now_ns - stamp_ns > window:  # too old to act on: the output stops (the interface fails safe)
            self.events.count("stale_attitude", f"attitude stamp {stamp_ns * 1e-9:.3f} s is {self.last_age_s:.3f} s old")
            self._set_stale(True, f"attitude {self.last_age_s:.3f} s old")
            return
        prev = self.gate.latest_ns
        verdict = self.gate.screen(stamp_ns, now_ns, self.events)
        if verdict != stamps.ACCEPT:
            if verdict != stamps.REGRESSION:
                return
            self._restart(verdict, "stamps went back: controller and stamp state restarted", keep_gate=True)
            prev = None
        dt_ns = None if prev is None else stamp_ns - prev
        if self.stale or (dt_ns is not None and dt_ns > window):
            self._resume()
            dt_ns = None
        dt = self.values["sample_period"] if dt_ns is None else dt_ns * 1e-9
        rpy = to_euler_zyx(q / n, check=False)
        if not self.controller.uses_rates:
            self._answer(stamp_ns, rpy, dt, np.zeros(3))
        elif stamp_ns in self.rates:
            self._answer(stamp_ns, rpy, dt, self.rates[stamp_ns])
        else:  # its rates come on another topic: answered when they arrive (or with the next attitude)
            self.pending = (stamp_ns, rpy, dt)

    def _answer(self, stamp_ns: int, rpy: np.ndarray, dt: float, rates: np.ndarray) -> None:
        """One controller sample -> actuator_cmd (+ excitation) and pid_state stamped ``stamp_ns``."""
        self.pending = None
        try:
            u = list(self.controller.update(self._reference(stamp_ns), rpy, rates, dt))
            vals = self.controller.state_values()
        except (NonFiniteOutput, ValueError) as e:  # never published: the controller restarts from zero
            self.controller.reset()
            self.events.count("nonfinite_output", f"{e}: not published, controller reset")
            self.get_logger().error(f"{e}: not published, controller reset")
            return
        u = self._excite(u, stamp_ns)
        self.pub_cmd.publish(self.t_cmd.message(stamp_ns, position=u))
        self.pub_state.publish(self.t_state.message(stamp_ns, position=vals))
        self.samples += 1
        self.commands += 1

    # ---------------------------------------------------------------- staleness, restarts
    def _resume(self) -> None:
        """Attitude fresh again after a stale period: restart the controller from zero."""
        self.controller.reset()
        self.events.count("resumed")
        self._set_stale(False, "attitude fresh again; controller reset")

    def _restart(self, event: str, reason: str, keep_gate: bool = False, restart_profile: bool = True) -> None:
        """Forget the controller and stamp state: the next in-window attitude starts a new run."""
        self.controller.reset()
        self.pending = None
        self.rates.clear()
        if not keep_gate:
            self.gate.reset()
        if restart_profile:
            self.profile_start_ns = None
            self.excitation_start_ns = None
        if event == "time_jump":  # the node clock stepped: the offset against it too
            self.offset.reset()
        if event != stamps.REGRESSION:  # (the gate's verdict was counted by the caller)
            self.events.count(event, reason)
        self.get_logger().warn(f"{event}: {reason}")
        self._set_stale(False, reason)

    def _on_time_jump(self, jump: TimeJump) -> None:
        """rclpy jump callback (node clock went back, or ROS time switched on/off)."""
        try:
            self._restart("time_jump", f"node clock jumped {jump.delta.nanoseconds * 1e-9:+.3f} s ({jump.clock_change.name})")
        except Exception as e:  # a raising jump callback would stop rcl calling the timers' ones
            if not self._shutting_down(e):
                self.get_logger().error(f"time jump handling failed: {e!r}")

    def _set_stale(self, stale: bool, reason: str) -> None:
        if stale == self.stale:
            return
        self.stale = stale
        if stale:
            self.events.count("stale", reason)
            self.get_logger().warn(f"attitude stale ({reason}): output stopped")
        else:
            self.get_logger().info(f"output resumed ({reason})")
        self._publish_diag()

    def _check_stale(self) -> None:
        last = self.gate.latest_ns
        if last is None:
            return
        now_ns = self.get_clock().now().nanoseconds + self.offset.correction_ns
        if now_ns - last > self._window_ns():
            try:
                self._set_stale(True, f"no attitude for {(now_ns - last) * 1e-9:.3f} s")
            except Exception as e:
                if not self._shutting_down(e):
                    raise

    # ---------------------------------------------------------------- services / diagnostics
    def _on_reset(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        self._restart("reset", "~/reset: integrators, derivative history and stamp state reset", restart_profile=False)
        self._publish_diag()
        res.success, res.message = True, "integrators, derivative history and stamp state reset: the next attitude starts a new run"
        return res

    def _on_diag_timer(self) -> None:
        try:
            self._publish_diag(roll=True)
        except Exception as e:
            if not self._shutting_down(e):
                raise

    def health(self) -> tuple[int, str]:
        """(level, message) over the current diagnostics window (README.md "Diagnostics levels")."""
        ev0, rx0, cmd0 = self._win
        d = {k: self.events[k] - ev0[k] for k in (*REJECTIONS, *RESTARTS, "nonfinite_output")}
        rx, cmds = self.received - rx0, self.commands - cmd0
        rejected = {k: d[k] for k in REJECTIONS if d[k]}
        restarted = {k: d[k] for k in RESTARTS if d[k]}
        if d["nonfinite_output"]:
            return diag.ERROR, f"non-finite controller output x{d['nonfinite_output']}: not published, controller reset"
        if self.offset.refused:
            return diag.ERROR, self.offset.why()
        if self.offset.holding:
            return diag.WARN, self.offset.why()
        if self.stale:
            return diag.ERROR, "attitude stale: output stopped"
        phase = "running" + (f", clock offset {self.offset.correction_ns * 1e-9:+.3f} s compensated"
                             if self.offset.state == shell_offset.COMPENSATED else "")
        return shell_kit.loop_health(rx, cmds, self.commands, shell_kit.idle_s(self.wall_last_attitude), "attitudes", "attitude",
                                     rejected, f"{phase}, rejecting attitudes {rejected}", restarted, phase)

    def _publish_diag(self, roll: bool = False) -> None:
        """Publish /diagnostics; ``roll``: the timer's call, which starts the next window."""
        level, message = self.health()
        values: dict[str, object] = {
            "state": "stale" if self.stale else ("waiting" if self.commands == 0 else "running"),
            "received": self.received,
            "samples": self.samples,
            "commands": self.commands,
            "last_attitude_age_s": self.last_age_s,
            "controller": self.values["controller.type"],
            "profile": self.values["reference.profile"],
            "excitation": self.values["excitation.profile"],
            "stamp_window_s": self.gate.window_ns * 1e-9,
            **self.offset.take_window(roll),
        }
        for k in ("stale", *REJECTIONS, "bad_reference", "excitation_saturated", "resumed", *RESTARTS, "nonfinite_output"):
            values[k] = self.events[k]
        for k, r in self.events.last_reason.items():
            values[f"last_reason.{k}"] = r
        if roll:
            self._win = (Counter(self.events), self.received, self.commands)
        st = diag.status(f"{self.get_name()}: controller", "heli_controller", level, message, values)
        self.pub_diag.publish(diag.array(self.get_clock().now().nanoseconds, [st]))


def main(args: list[str] | None = None) -> None:
    """Entry point (console_scripts controller_node, alias pid_node); exit 2 on bad parameters."""
    executor.run_or_exit(ControllerNode, "controller_node", args)


if __name__ == "__main__":
    main()
