"""pid_node: three discrete PIDs (roll, pitch, yaw) + output driver, event-driven on `attitude`.

Subscribes attitude (QuaternionStamped, FLU) and attitude_ref (Vector3Stamped, used when
reference.profile = 'topic'); publishes actuator_cmd (stamped with the attitude stamp it
answers), pid_state and /diagnostics. Parameters: see README.md and config/pid.yaml.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from heli_controller.config import TABLE_4_6, cross_check, driver_of, gains_of
from heli_controller.driver import DRIVEN_CHANNELS, HOVER_COLLECTIVE, Channel, drive
from heli_controller.pid import ANTIWINDUP_STRATEGIES, DERIVATIVE_MODES, Pid
from heli_controller.profiles import PROFILE_NAMES, PROFILES
from heli_msgs_py import cdr, executor, topics
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import params as prm
from heli_msgs_py.channels import ACTUATOR_CHANNELS, AXES, pid_state_names
from heli_msgs_py.convert import rpy_stamped_to_numpy
from heli_msgs_py.diagnostics import EventCounter
from heli_msgs_py.qos import PUBLISHER_QOS, RELIABLE_SUB_QOS
from heli_msgs_py.quaternion import to_euler_zyx

INF = math.inf
QUAT_NORM_TOL = 1e-3  # |q| within 1 +- this is renormalised; further off is rejected

# driver defaults (config/pid.yaml): signs FLU -> thesis input conventions, see README.md
DRIVER_DEFAULTS: dict[str, Channel] = {
    "lateral": Channel(gain=0.3, offset=0.0, min=-1.0, max=1.0),
    "longitudinal": Channel(gain=-0.2, offset=0.0, min=-1.0, max=1.0),
    "pedal": Channel(gain=0.02, offset=0.0, min=-1.0, max=1.0),
}


def not_nan(v: Any) -> str | None:
    """Reject NaN (clamps may be +-inf = no clamp)."""
    return "must not be NaN" if isinstance(v, float) and math.isnan(v) else None


def param_specs() -> list[prm.Param]:
    """All parameters of pid_node with their defaults (= config/pid.yaml)."""
    specs: list[prm.Param] = []
    for a in AXES:
        kp, ki, kd = TABLE_4_6[a]
        specs += [
            prm.Param(f"{a}.p", kp, f"{a} Kp (PID units / rad)", prm.nonneg),
            prm.Param(f"{a}.i", ki, f"{a} Ki (PID units / (rad s))", prm.nonneg),
            prm.Param(f"{a}.d", kd, f"{a} Kd (PID units s / rad)", prm.nonneg),
            prm.Param(f"{a}.i_clamp_max", INF, f"{a} upper bound of the integral term (PID units; inf = none)", not_nan),
            prm.Param(f"{a}.i_clamp_min", -INF, f"{a} lower bound of the integral term", not_nan),
            prm.Param(f"{a}.u_clamp_max", INF, f"{a} upper bound of the PID output (also limited by the driver)", not_nan),
            prm.Param(f"{a}.u_clamp_min", -INF, f"{a} lower bound of the PID output", not_nan),
            prm.Param(
                f"{a}.antiwindup_strategy",
                "back_calculation",
                f"{a}: one of {list(ANTIWINDUP_STRATEGIES)}",
                prm.one_of(*ANTIWINDUP_STRATEGIES),
            ),
            prm.Param(f"{a}.tracking_time_constant", 0.0, f"{a} back-calculation Tt, s (0 = sqrt(Kd/Ki))", prm.nonneg),
            prm.Param(f"{a}.error_deadband", 0.0, f"{a}: |error| <= this (rad) does not integrate", prm.nonneg),
            prm.Param(
                f"{a}.derivative_filter_time_constant", 0.0, f"{a} first-order D filter tau, s (0 = eq. 2.21 difference)", prm.nonneg
            ),
            prm.Param(f"{a}.derivative_on", "measurement", f"{a}: one of {list(DERIVATIVE_MODES)}", prm.one_of(*DERIVATIVE_MODES)),
        ]
    specs.append(prm.Param("driver.collective", HOVER_COLLECTIVE, "U_col held constant (hover 0.018315)", prm.finite))
    for ch in DRIVEN_CHANNELS:
        d = DRIVER_DEFAULTS[ch]
        specs += [
            prm.Param(f"driver.{ch}.gain", d.gain, f"{ch}: model input per PID output unit (sign = frame convention)", prm.finite),
            prm.Param(f"driver.{ch}.offset", d.offset, f"{ch}: offset added after the gain (c[0] of eq. 2.21)", prm.finite),
            prm.Param(f"driver.{ch}.min", d.min, f"{ch}: lower limit of the model input", prm.finite),
            prm.Param(f"driver.{ch}.max", d.max, f"{ch}: upper limit of the model input", prm.finite),
        ]
    specs += [
        prm.Param("reference.profile", "zero", f"reference source: one of {list(PROFILE_NAMES)}", prm.one_of(*PROFILE_NAMES)),
        prm.Param(
            "reference.start_time", -1.0, "ROS time (s) at which the profile starts; < 0 = first attitude after selection", prm.finite
        ),
        prm.Param("sample_period", 0.02, "nominal attitude period Ts (s): first-sample dt and stale window unit", prm.positive),
        prm.Param(
            "stale_samples",
            3,
            "attitude older than stale_samples * sample_period stops the output",
            lambda v: None if v >= 1 else f"must be >= 1, got {v}",
        ),
        prm.Param("diagnostics_period", 1.0, "period of /diagnostics (s, ROS clock)", prm.positive),
    ]
    return specs


class PidNode(Node):
    """ROS shell around Pid x3 + the output driver."""

    def __init__(self) -> None:
        super().__init__(topics.CONTROLLER_NODE, namespace=topics.NAMESPACE)
        self.events = EventCounter()
        self.values = prm.declare(self, param_specs(), on_change=self._on_params, cross_check=cross_check)
        self.driver = driver_of(self.values)
        self.pids = {a: Pid(gains_of(self.values, a, self.driver)) for a in AXES}
        self.ref_topic = np.zeros(3)
        self.profile_start_ns: int | None = None
        self.last_stamp_ns: int | None = None
        self.last_age_s = math.nan
        self.stale = False
        self.samples = 0
        self.commands = 0
        self.names = pid_state_names()

        self.pub_cmd = self.create_publisher(JointState, topics.ACTUATOR_CMD, PUBLISHER_QOS)
        self.pub_state = self.create_publisher(JointState, topics.PID_STATE, PUBLISHER_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, PUBLISHER_QOS)
        # the loop's hop: serialized in and out (heli_msgs_py.cdr), per-message cost down
        self.t_cmd = cdr.joint_state_template(ACTUATOR_CHANNELS)
        self.t_state = cdr.joint_state_template(self.names)
        self.create_subscription(QuaternionStamped, topics.ATTITUDE, self._on_attitude, RELIABLE_SUB_QOS, raw=True)
        self.create_subscription(Vector3Stamped, topics.ATTITUDE_REF, self._on_ref, RELIABLE_SUB_QOS)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self._stale_timer = self.create_timer(self.values["sample_period"], self._check_stale)
        self._diag_timer = self.create_timer(self.values["diagnostics_period"], self._publish_diag)
        self.get_logger().info(
            f"pid_node up: profile={self.values['reference.profile']}, gains (p,i,d) = "
            + ", ".join(f"{a}=({g.p}, {g.i}, {g.d})" for a, g in ((a, p.gains) for a, p in self.pids.items()))
        )

    # ---------------------------------------------------------------- parameters
    def _on_params(self, changed: dict[str, Any]) -> None:
        """Accepted changes (already validated): apply bumplessly before the next sample."""
        self.driver = driver_of(self.values)
        for a in AXES:
            self.pids[a].set_gains(gains_of(self.values, a, self.driver))
        if "reference.profile" in changed or "reference.start_time" in changed:
            self.profile_start_ns = None
        if "sample_period" in changed:
            self._stale_timer.cancel()
            self._stale_timer = self.create_timer(self.values["sample_period"], self._check_stale)
        if "diagnostics_period" in changed:
            self._diag_timer.cancel()
            self._diag_timer = self.create_timer(self.values["diagnostics_period"], self._publish_diag)
        self.get_logger().info(f"parameters changed: {changed}")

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

    def _window_ns(self) -> int:
        return round(self.values["stale_samples"] * self.values["sample_period"] * 1e9)

    def _on_attitude(self, data: bytes) -> None:
        try:
            stamp_ns, q = cdr.quaternion_stamped_to_numpy(data)
        except cdr.CdrError as e:
            self.events.count("bad_attitude", f"malformed message: {e}")
            return
        n = float(np.linalg.norm(q)) if np.all(np.isfinite(q)) else math.nan
        if not abs(n - 1.0) <= QUAT_NORM_TOL:
            self.events.count("bad_attitude", f"quaternion {q.tolist()} (|q| = {n:.6g})")
            return
        rpy = to_euler_zyx(q / n, check=False)
        now_ns = self.get_clock().now().nanoseconds
        self.last_age_s = (now_ns - stamp_ns) * 1e-9
        window = self._window_ns()
        if now_ns - stamp_ns > window:
            self.events.count("stale_attitude", f"attitude stamp {stamp_ns * 1e-9:.3f} s is {self.last_age_s:.3f} s old")
            self._set_stale(True, f"attitude {self.last_age_s:.3f} s old")
            return
        if self.last_stamp_ns is not None and stamp_ns <= self.last_stamp_ns:
            self.events.count("out_of_order", f"stamp {stamp_ns} <= last {self.last_stamp_ns}")
            return
        dt_ns = None if self.last_stamp_ns is None else stamp_ns - self.last_stamp_ns
        if self.stale or (dt_ns is not None and dt_ns > window):
            self._resume()
            dt_ns = None
        self.last_stamp_ns = stamp_ns
        dt = self.values["sample_period"] if dt_ns is None else dt_ns * 1e-9

        ref = self._reference(stamp_ns)
        outs = [self.pids[a].update(float(ref[i]), float(rpy[i]), dt) for i, a in enumerate(AXES)]
        u, limited = drive(self.driver, *(o.output for o in outs))
        self.pub_cmd.publish(self.t_cmd.message(stamp_ns, position=[float(x) for x in u]))
        vals: list[float] = []
        for o, lim in zip(outs, limited, strict=True):
            v = o.values()
            v[-1] = float(o.saturated or lim)
            vals += v
        self.pub_state.publish(self.t_state.message(stamp_ns, position=cdr.finite_or_nan(vals)))
        self.samples += 1
        self.commands += 1

    # ---------------------------------------------------------------- staleness
    def _resume(self) -> None:
        """Attitude fresh again after a stale period: restart the PIDs from zero."""
        for p in self.pids.values():
            p.reset()
        self.events.count("resumed")
        self._set_stale(False, "attitude fresh again; PIDs reset")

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
        if self.last_stamp_ns is None:
            return
        now_ns = self.get_clock().now().nanoseconds
        if now_ns - self.last_stamp_ns > self._window_ns():
            self._set_stale(True, f"no attitude for {(now_ns - self.last_stamp_ns) * 1e-9:.3f} s")

    # ---------------------------------------------------------------- services / diagnostics
    def _on_reset(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        for p in self.pids.values():
            p.reset()
        self.events.count("reset")
        self._publish_diag()
        res.success, res.message = True, "integrators and derivative history reset"
        return res

    def _publish_diag(self) -> None:
        if self.last_stamp_ns is None:
            level, message = diag.WARN, "waiting for attitude"
        elif self.stale:
            level, message = diag.ERROR, "attitude stale: output stopped"
        else:
            level, message = diag.OK, "running"
        values: dict[str, object] = {
            "state": "stale" if self.stale else ("waiting" if self.last_stamp_ns is None else "running"),
            "samples": self.samples,
            "commands": self.commands,
            "last_attitude_age_s": self.last_age_s,
            "profile": self.values["reference.profile"],
        }
        for k in ("stale", "stale_attitude", "bad_attitude", "out_of_order", "bad_reference", "resumed", "reset"):
            values[k] = self.events[k]
        for k, r in self.events.last_reason.items():
            values[f"last_reason.{k}"] = r
        st = diag.status(f"{self.get_name()}: controller", "heli_controller", level, message, values)
        self.pub_diag.publish(diag.array(self.get_clock().now().nanoseconds, [st]))


def main(args: list[str] | None = None) -> None:
    """Entry point (console_scripts pid_node); exit 2 on bad parameters."""
    rc = executor.run(PidNode, "pid_node", args)
    if rc:
        raise SystemExit(rc)


if __name__ == "__main__":
    main()
