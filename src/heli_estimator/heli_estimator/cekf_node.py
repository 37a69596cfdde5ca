"""cekf_node: the thin ROS shell around heli_estimator.estimator.AttitudeEstimator.

Subscribes imu/data_raw + imu/mag (paired by header stamp), publishes attitude,
imu/data, attitude_rpy, imu/rpy/raw (TRIAD debug) and /diagnostics. One output per
imu sample from the first one (identity + large covariance while aligning), so a
lockstep plant never stalls. A mag sample that has not arrived when the imu sample
is processed (at most ``mag_wait`` s later) means a gravity-only correction, counted.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, MagneticField

from heli_estimator.estimator import FRAMES, MODES, AttitudeEstimator, EstimatorConfig, orientation_covariance
from heli_estimator.triad import VARIANTS
from heli_msgs_py import cdr, convert, diagnostics, executor, frames, params, qos, topics
from heli_msgs_py import quaternion as quat
from heli_msgs_py.timeutil import NS_PER_S

_CHECKS: dict[str, params.Check] = {
    "mode": params.one_of(*MODES),
    "triad_variant": params.one_of(*VARIANTS),
    "reference_frame": params.one_of(*FRAMES),
    "alignment_samples": lambda v: None if int(v) >= 0 else "must be >= 0",
    "mag_bias": params.length(3),
    "magnetic_declination": params.in_range(-math.pi, math.pi),
}
_DESCR = {
    "p0": "P after alignment: eye(4)*a + ones(4)*b, quaternion units^2",
    "q0": "Q0 per prediction: eye(4)*a + ones(4)*b",
    "r0": "R0: eye(5)*a + ones(5)*b",
    "eta_u": "gyro covariance eye(3)*a + ones(3)*b, (rad/s)^2",
    "eta_accel": "accel covariance, (m/s^2)^2",
    "eta_mag": "mag covariance, T^2",
}


def _specs() -> list[params.Param]:
    out = []
    for k, v in EstimatorConfig().to_dict().items():
        default = [float(x) for x in v] if isinstance(v, list) else v
        if isinstance(v, list) and len(v) == 2:
            chk: params.Check = params.length(2)
        else:
            chk = _CHECKS.get(k) or (params.finite if isinstance(v, float) else None)  # type: ignore[assignment]
        out.append(params.Param(k, default, _DESCR.get(k, k.replace("_", " ")), chk))
    out += [
        params.Param("mag_wait", 0.01, "s (wall): longest wait for the imu/mag sample of an imu stamp", params.nonneg),
        params.Param("diagnostics_period", 1.0, "s (wall) between /diagnostics messages", params.positive),
        params.Param("frame_id", frames.IMU_FRAME, "frame_id of imu/data"),
    ]
    return out


def _cross_check(values: dict[str, Any]) -> str | None:
    cfg = {k: v for k, v in values.items() if k in EstimatorConfig.__dataclass_fields__}
    try:
        EstimatorConfig.from_dict(cfg)
    except (TypeError, ValueError) as e:
        return str(e)
    return None


def _imu_data_template(frame_id: str) -> cdr.Template:
    """imu/data: the imu_tools form (rates, accel, estimated orientation + covariance)."""
    z3 = (0.0, 0.0, 0.0)
    return cdr.imu_template_like(convert.imu_msg(0, z3, z3, frame_id, orientation_wxyz=(1.0, 0.0, 0.0, 0.0)))


class CekfNode(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__(topics.ESTIMATOR_NODE, namespace=topics.NAMESPACE)
        self.values = params.declare(self, _specs(), self._on_change, _cross_check)
        self.est = AttitudeEstimator(self._config())
        self.mags: dict[int, np.ndarray] = {}  # stamp ns -> field (T), recent only
        self.pending: tuple[int, np.ndarray, np.ndarray, float] | None = None  # imu waiting for its mag
        self.processed_stamps: list[int] = []
        self.node_events = diagnostics.EventCounter()
        self.n_out = 0
        self.t_start = time.monotonic()
        self.cost_ns: list[int] = []
        self.pub_att = self.create_publisher(QuaternionStamped, topics.ATTITUDE, qos.PUBLISHER_QOS)
        self.pub_imu = self.create_publisher(Imu, topics.IMU_DATA, qos.PUBLISHER_QOS)
        self.pub_rpy = self.create_publisher(Vector3Stamped, topics.ATTITUDE_RPY, qos.PUBLISHER_QOS)
        self.pub_triad = self.create_publisher(Vector3Stamped, topics.TRIAD_RPY, qos.PUBLISHER_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.PUBLISHER_QOS)
        # serialized in and out (heli_msgs_py.cdr): the lockstep loop's per-message cost;
        # templates per (topic, frame_id): both frames are parameters that may change live
        self._templates: dict[tuple[str, str], cdr.Template] = {}
        self.create_subscription(Imu, topics.IMU_RAW, self._on_imu, qos.SENSOR_SUB_QOS, raw=True)
        self.create_subscription(MagneticField, topics.MAG, self._on_mag, qos.SENSOR_SUB_QOS, raw=True)
        # one-shot wall-clock timer, armed only while an imu sample waits for its mag: on the
        # steady clock because in lockstep sim time stands still until this node answers
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.flush_timer = self.create_timer(max(self.values["mag_wait"], 1e-4), self._flush_pending, clock=steady)
        self.flush_timer.cancel()
        self.create_timer(self.values["diagnostics_period"], self._publish_diagnostics)
        self.get_logger().info(f"cekf_node: mode {self.est.config.mode}, frame {self.est.config.reference_frame}, aligning on {self.est.config.alignment_samples} samples")  # noqa: E501

    def _config(self) -> EstimatorConfig:
        return EstimatorConfig.from_dict({k: v for k, v in self.values.items() if k in EstimatorConfig.__dataclass_fields__})

    def _on_change(self, changes: dict[str, Any]) -> None:
        if "mag_wait" in changes:
            self.flush_timer.timer_period_ns = int(max(changes["mag_wait"], 1e-4) * 1e9)
        est_changes = {k: v for k, v in changes.items() if k in EstimatorConfig.__dataclass_fields__}
        if est_changes:
            realigned = self.est.reconfigure(est_changes)
            self.get_logger().info(f"parameters changed {sorted(est_changes)}" + (": re-aligning" if realigned else ""))

    # ------------------------------------------------------------ inputs
    def _decode(self, what: str, decode: Any, data: bytes) -> Any:
        try:
            return decode(data)
        except cdr.CdrError as e:
            self.node_events.count("malformed_message", f"{what}: {e}")
            return None

    def _on_mag(self, data: bytes) -> None:
        d = self._decode("imu/mag", cdr.mag_to_numpy, data)
        if d is None:
            return
        stamp, m = d
        if self.pending is not None and self.pending[0] == stamp:
            p = self.pending
            self.pending = None
            self.flush_timer.cancel()
            self._process(p[0], p[1], p[2], m)
            return
        if self.processed_stamps and stamp <= self.processed_stamps[-1]:
            self.node_events.count("mag_late", f"imu/mag stamp {stamp} arrived after its imu sample was processed")
            return
        self.mags[stamp] = m
        if len(self.mags) > 50:
            for k in sorted(self.mags)[:-50]:
                del self.mags[k]

    def _on_imu(self, data: bytes) -> None:
        d = self._decode("imu/data_raw", cdr.imu_to_numpy, data)
        if d is None:
            return
        stamp, g, a = d
        if self.pending is not None:  # the previous one never got its mag
            p = self.pending
            self.pending = None
            self.flush_timer.cancel()
            self._process(p[0], p[1], p[2], None)
        m = self.mags.pop(stamp, None)
        if m is not None or self.values["mag_wait"] <= 0.0:
            self._process(stamp, g, a, m)
        else:
            self.pending = (stamp, g, a, time.monotonic())
            self.flush_timer.reset()

    def _flush_pending(self) -> None:
        self.flush_timer.cancel()
        if self.pending is not None:
            p = self.pending
            self.pending = None
            self._process(p[0], p[1], p[2], None)

    # ------------------------------------------------------------ one sample
    def _process(self, stamp: int, g: np.ndarray, a: np.ndarray, m: np.ndarray | None) -> None:
        t0 = time.perf_counter_ns()
        try:
            q = self.est.step(stamp / NS_PER_S, g.tolist(), a.tolist(), None if m is None else m.tolist())
        except Exception as e:  # noqa: BLE001 - never die on one sample
            self.node_events.count("estimator_exception", repr(e))
            q = self.est.q
        self.cost_ns.append(time.perf_counter_ns() - t0)
        if len(self.cost_ns) > 2000:
            del self.cost_ns[:1000]
        self.processed_stamps.append(stamp)
        if len(self.processed_stamps) > 100:
            del self.processed_stamps[:50]
        for k in [k for k in self.mags if k <= stamp]:
            del self.mags[k]
        # the attitude first (the controller waits for it), then the debug outputs
        ref = frames.REFERENCE_FRAME if self.est.config.reference_frame == "rig" else frames.WORLD_ENU
        q_xyzw = cdr.xyzw(q)
        self.pub_att.publish(self._template("attitude", ref, cdr.quaternion_stamped_template).message(stamp, quaternion=q_xyzw))
        t = self._template("imu", self.values["frame_id"], _imu_data_template)
        cov = orientation_covariance(q, self.est.P).reshape(9).tolist()
        self.pub_imu.publish(t.message(stamp, orientation=q_xyzw, orientation_covariance=cov, angular_velocity=g.tolist(),
                                       linear_acceleration=a.tolist()))
        self._publish_rpy(self.pub_rpy, "rpy", stamp, ref, q)
        tq = self.est.info.triad_q
        if tq is not None:
            self._publish_rpy(self.pub_triad, "triad", stamp, ref, tq / np.linalg.norm(tq))
        self.n_out += 1

    def _template(self, topic: str, frame_id: str, make: Any) -> cdr.Template:
        t = self._templates.get((topic, frame_id))
        if t is None:
            t = self._templates[(topic, frame_id)] = make(frame_id)
        return t

    def _publish_rpy(self, pub: Any, topic: str, stamp: int, ref: str, q: np.ndarray) -> None:
        rpy = quat.to_euler_zyx(q, check=False).tolist()
        pub.publish(self._template(topic, ref, cdr.vector3_stamped_template).message(stamp, vector=rpy))

    def _publish_diagnostics(self) -> None:
        est = self.est
        level = diagnostics.OK
        msg = "aligning" if not est.aligned else "running"
        faults = sum(v for k, v in est.counters.items() if k.endswith("invalid") or k == "correction_failed")
        if faults or self.node_events:
            level = diagnostics.WARN
            msg += f", {faults + sum(self.node_events.values())} input faults"
        el = max(time.monotonic() - self.t_start, 1e-9)
        vals: dict[str, object] = {
            "aligning": not est.aligned,
            "mode": est.config.mode,
            "reference_frame": est.config.reference_frame,
            "samples": est.samples,
            "published": self.n_out,
            "rate_hz": self.n_out / el,
            "p_trace": float(np.trace(est.P)),
            "median_update_us": float(np.median(self.cost_ns)) / 1000.0 if self.cost_ns else 0.0,
            "gyro_bias": [round(b, 6) for b in est.bias],
        }
        for k, v in sorted(est.counters.items()):
            vals[k] = v
        for k, v in sorted(self.node_events.items()):
            vals[k] = v
        for k, r in {**est.last_reason, **self.node_events.last_reason}.items():
            vals[f"last_reason.{k}"] = r
        now = self.get_clock().now().nanoseconds
        st = diagnostics.status(f"{self.get_name()}: attitude estimator", "heli_estimator", level, msg, vals)
        self.pub_diag.publish(diagnostics.array(now, [st]))


def main(args: list[str] | None = None) -> None:
    """Entry point (console_scripts cekf_node); exit 2 on bad parameters."""
    rc = executor.run(CekfNode, "cekf_node", args)
    if rc:
        raise SystemExit(rc)


if __name__ == "__main__":
    main()

