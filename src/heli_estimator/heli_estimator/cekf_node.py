"""The estimator node (executable estimator_node, alias cekf_node; node /heli/cekf): the thin ROS
shell around any heli_estimator Estimator (``estimator.type``, heli_estimator.registry).

Subscribes imu/data_raw + imu/mag (paired by header stamp), publishes attitude,
imu/data, attitude_rpy, imu/rpy/raw (TRIAD debug) and /diagnostics. One output per
imu sample from the first one (identity + large covariance while aligning), so a
lockstep plant never stalls. A mag sample that has not arrived when the imu sample
is processed (at most ``mag_wait`` s later) means a gravity-only correction, counted.

Stamps and time (README.md "Stamps, time jumps, diagnostics"): imu and mag samples stamped
more than ``stamp_window`` s ahead of or behind the node clock are rejected and counted
(heli_msgs_py.stamps). On the wall-clock path the offset of the imu stamps' clock (the rig
computer's) against the node clock is measured and shown (``clock_offset_*``), compensated in
those checks up to ``clock_offset_limit`` s, refused beyond it (ERROR naming it;
heli_msgs_py.shell_offset). A backward jump of the clock (rclpy jump callback) or a stamp
regression resets the estimator (a new alignment, publishing from the next sample on).
/diagnostics runs on the steady clock.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.clock import Clock, ClockType, TimeJump
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, MagneticField

from heli_estimator import joint_aiding, registry
from heli_estimator.base import orientation_covariance
from heli_estimator.registry import LEGACY, TYPE_PARAM, EstimatorSettings, legacy_error, make_estimator
from heli_msgs_py import cdr, convert, diagnostics, executor, frames, params, qos, shell_kit, shell_offset, stamps, topics
from heli_msgs_py import quaternion as quat
from heli_msgs_py.joints import parse_chain, rpy_matrix
from heli_msgs_py.joints import specs as joint_specs
from heli_msgs_py.shell_clock import watch_time_jumps
from heli_msgs_py.shell_kit import diagnostics_period_spec, stamp_window_spec
from heli_msgs_py.timeutil import NS_PER_S

MAG_WAIT_MAX = 0.5  # s (wall): a mag later than this is useless at 50 Hz
RESTARTS = ("time_jump", stamps.REGRESSION)

# DESIGN.md: no accepted value may kill the node or make its output non-finite. A new numeric
# config field needs its range in its block's RANGES (tests/test_heli_estimator_node.py asserts
# none is missing); [a, b] matrix pairs (eye*a + ones*b) per element, their positive
# definiteness is the block's check().


def _specs() -> list[params.Param]:
    """estimator.type, the common block, every registered estimator's block (registry.specs), the shell's."""
    out = registry.specs()
    out += [
        params.Param("mag_wait", 0.01, "s (wall): longest wait for the imu/mag sample of an imu stamp", params.in_range(0.0, MAG_WAIT_MAX)),
        stamp_window_spec("imu/mag"),
        *shell_offset.specs("imu/mag"),
        diagnostics_period_spec(),
        params.Param("frame_id", frames.IMU_FRAME, "frame_id of imu/data", params.frame_id),
        params.Param("estimator.joint_aiding", False, "eskf: aid the tilt (and the heading, with the yaw pot) with the gimbal "
                     "joint sensors (joint_states of the same stamp; heli_estimator.joint_aiding); off: joint_states are not read",
                     read_only=True),
        # the aiding's kinematic chain and board mounting: the sensor source's values (a `calibrate joints` file)
        *[s for s in joint_specs() if s.name in ("joints.chain", "joints.mount_rpy")],
    ]  # fmt: skip
    return out


_EST_PARAMS = frozenset(EstimatorSettings().to_params())


def _settings(values: dict[str, Any]) -> EstimatorSettings:
    return EstimatorSettings.from_params({k: v for k, v in values.items() if k in _EST_PARAMS})


def _cross_check(values: dict[str, Any]) -> str | None:
    try:
        _settings(values)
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
        old = sorted(k for k in self._parameter_overrides if k in LEGACY)
        if old:  # a params file of the single flat config before issue 13
            raise ValueError("; ".join(legacy_error(k) for k in old))
        self.values = params.declare(self, _specs(), self._on_change, _cross_check)
        self.settings = _settings(self.values)
        self.est = make_estimator(self.settings)
        self.gate = stamps.StampGate(round(self.values["stamp_window"] * 1e9))
        self.offset = shell_offset.ClockOffset(self.values["clock_offset_tolerance"], self.values["clock_offset_limit"],
                                               enabled=not self.get_parameter("use_sim_time").value, inputs="imu")
        self.mags: dict[int, np.ndarray] = {}  # stamp ns -> field (T), recent only
        self.pending: tuple[int, np.ndarray, np.ndarray, float] | None = None  # imu waiting for its mag
        self.node_events = diagnostics.EventCounter()
        self.received = 0  # imu messages taken
        self.n_out = 0
        self.wall_last_imu: float | None = None  # time.monotonic() of the last imu message
        self.t_start = time.monotonic()
        self._win: tuple[Counter, Counter, int, int, float] = (Counter(), Counter(), 0, 0, self.t_start)
        self.cost_ns: list[int] = []
        self.pub_att = self.create_publisher(QuaternionStamped, topics.ATTITUDE, qos.PUBLISHER_QOS)
        self.pub_imu = self.create_publisher(Imu, topics.IMU_DATA, qos.PUBLISHER_QOS)
        self.pub_rpy = self.create_publisher(Vector3Stamped, topics.ATTITUDE_RPY, qos.PUBLISHER_QOS)
        self.pub_triad = self.create_publisher(Vector3Stamped, topics.TRIAD_RPY, qos.PUBLISHER_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.PUBLISHER_QOS)
        # serialized in and out (heli_msgs_py.cdr): the lockstep loop's per-message cost;
        # templates per (topic, frame_id): both frames are parameters that may change live
        self._templates: dict[tuple[str, str], cdr.Template] = {}
        # reliable readers (the contract's writers are reliable): a sample dropped on the way (a
        # transport short of buffers while another reader is stalled) is resent, not a lockstep miss.
        # mag first: an executor runs the ready subscriptions in creation order, so a wake-up that finds
        # a sample's mag and imu both waiting processes it at once (imu first had it wait for its mag
        # with the one-shot timer armed, whose reset woke the node once more: 0.45 per sample in lockstep)
        self.create_subscription(MagneticField, topics.MAG, self._on_mag, qos.RELIABLE_SUB_QOS, raw=True)
        self.create_subscription(Imu, topics.IMU_RAW, self._on_imu, qos.RELIABLE_SUB_QOS, raw=True)
        self.joint_ups: dict[int, tuple | None] | None = None  # stamp ns -> (joint tilt, board rotation or None) (aiding on)
        self.joints_seen = False  # aiding: a joint_states message came (from then on a sample waits for its joints)
        mount = tuple(float(x) for x in self.values["joints.mount_rpy"])
        self.joint_chain = parse_chain(self.values["joints.chain"])
        self.joint_mount = rpy_matrix(mount) if any(mount) else None  # None: identity (as before the parameter)
        if self.values["estimator.joint_aiding"]:
            self.joint_ups = {}
            self.create_subscription(JointState, topics.JOINT_STATES, self._on_joints, qos.RELIABLE_SUB_QOS)
        # one-shot wall-clock timer, armed only while an imu sample waits for its mag: on the
        # steady clock because in lockstep sim time stands still until this node answers
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.flush_timer = self.create_timer(max(self.values["mag_wait"], 1e-4), self._flush_pending, clock=self.steady)
        self.flush_timer.cancel()
        # /diagnostics on the steady clock: it keeps coming while sim time stands still
        self.diag_timer = self.create_timer(self.values["diagnostics_period"], self._on_diag_timer, clock=self.steady)
        self._jump = watch_time_jumps(self, self._on_time_jump)
        c = self.settings.common
        self.get_logger().info(f"estimator_node: {TYPE_PARAM} {self.settings.type}, frame {c.reference_frame}, "
                               f"aligning on {c.alignment_samples} samples")

    def destroy_node(self) -> None:
        """Unregister the jump callback, then the usual."""
        self._jump.unregister()
        super().destroy_node()

    def _on_change(self, changes: dict[str, Any]) -> None:
        """Accepted changes (post-set): every parameter acts live."""
        if "mag_wait" in changes:
            self.flush_timer.timer_period_ns = int(max(changes["mag_wait"], 1e-4) * 1e9)
        if "diagnostics_period" in changes:
            self.destroy_timer(self.diag_timer)
            self.diag_timer = self.create_timer(changes["diagnostics_period"], self._on_diag_timer, clock=self.steady)
        if "stamp_window" in changes:
            self.gate.window_ns = round(changes["stamp_window"] * 1e9)
        if "clock_offset_tolerance" in changes or "clock_offset_limit" in changes:
            self.offset.configure(self.values["clock_offset_tolerance"], self.values["clock_offset_limit"])
        if "frame_id" in changes:
            self._templates = {k: t for k, t in self._templates.items() if k[0] != "imu"}
        est_changes = sorted(k for k in changes if k in _EST_PARAMS)
        if est_changes:
            new = _settings(self.values)  # (estimator.type is read-only: the same implementation)
            realigned = self.est.reconfigure(new.common, new.block)
            self.settings = new
            self.get_logger().info(f"parameters changed {est_changes}" + (": re-aligning" if realigned else ""))

    # ------------------------------------------------------------ inputs
    def _decode(self, what: str, decode: Any, data: bytes) -> Any:
        try:
            return decode(data)
        except cdr.CdrError as e:
            self.node_events.count("malformed_message", f"{what}: {e}")
            return None

    def _guarded(self, f: Any, *args: Any) -> None:
        """Run a callback body; an error from publishing while the context shuts down is not a fault."""
        try:
            f(*args)
        except Exception:
            if self.context.ok():
                raise

    def _on_mag(self, data: bytes) -> None:
        self._guarded(self._mag, data)

    def _mag(self, data: bytes) -> None:
        d = self._decode("imu/mag", cdr.mag_to_numpy, data)
        if d is None:
            return
        stamp, m = d
        if self.pending is not None and self.pending[0] == stamp:
            if not self._joints_here(stamp):  # aiding: the sample waits for its joint_states too
                self.mags[stamp] = m
                return
            p = self.pending
            self.pending = None
            self.flush_timer.cancel()
            self._process(p[0], p[1], p[2], m)
            return
        now = self.get_clock().now().nanoseconds + self.offset.correction_ns
        if abs(stamp - now) > self.gate.window_ns:
            verdict = stamps.FUTURE if stamp > now else stamps.STALE
            self.node_events.count(f"mag_{verdict}", "imu/mag " + self.gate.why(verdict, stamp, now))
            return
        latest = self.gate.latest_ns
        if latest is not None and stamp <= latest:
            self.node_events.count("mag_late", f"imu/mag stamp {stamp} arrived after its imu sample was processed")
            return
        self.mags[stamp] = m
        if len(self.mags) > 50:
            for k in sorted(self.mags)[:-50]:
                del self.mags[k]

    def _on_imu(self, data: bytes) -> None:
        self._guarded(self._imu, data)

    def _joints_here(self, stamp: int) -> bool:
        """Aiding off, no joint_states yet (a rig without pots: no sample waits), or this stamp's came (once
        joint_states flow, an Imu sample waits for them as for its mag)."""
        return self.joint_ups is None or not self.joints_seen or stamp in self.joint_ups

    def _on_joints(self, msg: JointState) -> None:
        """joint_states (aiding on): the tilt for the Imu sample of the same stamp (the last 50 kept)."""
        stamp = msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec
        ups = self.joint_ups
        assert ups is not None
        self.joints_seen = True
        angles = dict(zip(msg.name, msg.position, strict=False))
        up = joint_aiding.up_from_joints(angles, self.joint_chain, self.joint_mount)
        # the yaw pot too: the board's rotation for the heading update (heli_estimator.joint_aiding)
        ups[stamp] = None if up is None else (up, joint_aiding.board_from_joints(angles, self.joint_chain, self.joint_mount))
        while len(ups) > 50:
            del ups[next(iter(ups))]
        p = self.pending
        if p is not None and p[0] == stamp and stamp in self.mags:  # the sample waited only for these
            self.pending = None
            self.flush_timer.cancel()
            self._guarded(self._process, p[0], p[1], p[2], self.mags.pop(stamp))

    def _imu(self, data: bytes) -> None:
        self.received += 1
        self.wall_last_imu = time.monotonic()
        d = self._decode("imu/data_raw", cdr.imu_to_numpy, data)
        if d is None:
            return
        stamp, g, a = d
        now = self.offset.screen(stamp, self.get_clock().now().nanoseconds, self.node_events)
        if now is None:  # held while the clock offset is measured, or refused
            return
        verdict = self.gate.screen(stamp, now, self.node_events)
        if verdict != stamps.ACCEPT:
            if verdict != stamps.REGRESSION:
                return
            self._restart(verdict, "imu stamps went back: estimator reset (re-aligning)", keep_gate=True)
        if self.pending is not None:  # the previous one never got its mag (or, aiding, its joints: its mag if it came)
            p = self.pending
            self.pending = None
            self.flush_timer.cancel()
            self._process(p[0], p[1], p[2], self.mags.pop(p[0], None))
        if (stamp in self.mags and self._joints_here(stamp)) or self.values["mag_wait"] <= 0.0:
            self._process(stamp, g, a, self.mags.pop(stamp, None))
        else:
            self.pending = (stamp, g, a, time.monotonic())
            self.flush_timer.reset()

    def _flush_pending(self) -> None:
        self.flush_timer.cancel()
        if self.pending is not None:
            p = self.pending
            self.pending = None
            self._guarded(self._process, p[0], p[1], p[2], self.mags.pop(p[0], None))  # aiding: the mag came, the joints not

    # ------------------------------------------------------------ restarts
    def _restart(self, event: str, reason: str, keep_gate: bool = False) -> None:
        """Forget the estimate and the stamp state: a new alignment from the next sample."""
        self.est.reset()
        self.mags.clear()
        self.pending = None
        self.flush_timer.cancel()
        if not keep_gate:
            self.gate.reset()
        if event == "time_jump":  # the node clock stepped: the offset against it too
            self.offset.reset()
        if event != stamps.REGRESSION:  # (the gate's verdict was counted by the caller)
            self.node_events.count(event, reason)
        self.get_logger().warn(f"{event}: {reason}")

    def _on_time_jump(self, jump: TimeJump) -> None:
        """rclpy jump callback (node clock went back, or ROS time switched on/off)."""
        try:
            self._restart("time_jump", f"node clock jumped {jump.delta.nanoseconds * 1e-9:+.3f} s ({jump.clock_change.name}): "
                          "estimator reset (re-aligning)")
        except Exception as e:  # a raising jump callback would stop rcl calling the timers' ones
            self.get_logger().error(f"time jump handling failed: {e!r}")

    # ------------------------------------------------------------ one sample
    def _process(self, stamp: int, g: np.ndarray, a: np.ndarray, m: np.ndarray | None) -> None:
        t0 = time.perf_counter_ns()
        if self.joint_ups is not None:  # the joints read with this sample, if they came (else: unaided, counted)
            up = self.joint_ups.pop(stamp, None)
            self.est.joint_up = None if up is None else up[0]  # type: ignore[attr-defined]
            self.est.joint_rot = None if up is None else up[1]  # type: ignore[attr-defined]
            if up is None:
                self.node_events.count("joint_missing", f"no joint_states (pitch and roll) with stamp {stamp}")
        try:
            q, P, info = self.est.step(stamp / NS_PER_S, g.tolist(), a.tolist(), None if m is None else m.tolist())
        except Exception as e:  # noqa: BLE001 - never die on one sample
            self.node_events.count("estimator_exception", repr(e))
            q, P, info = self.est.q, self.est.P, self.est.info
        self.cost_ns.append(time.perf_counter_ns() - t0)
        if len(self.cost_ns) > 2000:
            del self.cost_ns[:1000]
        for k in [k for k in self.mags if k <= stamp]:
            del self.mags[k]
        # P finite, so is its 3x3 orientation block J P J^T (|J| <= 2): checked here, the block
        # itself made after the attitude's publish (only imu/data carries it)
        if not (math.isfinite(sum(q)) and math.isfinite(float(P.sum()))):  # never published: a new alignment
            self.est.reset()
            self.node_events.count("state_nonfinite", f"estimate {np.asarray(q).tolist()} not finite at stamp {stamp}: not published, "
                                   "estimator reset (re-aligning)")
            self.get_logger().error(f"non-finite estimate at stamp {stamp}: not published, estimator reset")
            return
        # the attitude first (the controller waits for it), then the debug outputs
        ref = frames.REFERENCE_FRAME if self.est.common.reference_frame == "rig" else frames.WORLD_ENU
        q_xyzw = cdr.xyzw(q)
        self.pub_att.publish(self._template("attitude", ref, cdr.quaternion_stamped_template).message(stamp, quaternion=q_xyzw))
        cov = orientation_covariance(q, P).reshape(9).tolist()
        t = self._template("imu", self.values["frame_id"], _imu_data_template)
        self.pub_imu.publish(t.message(stamp, orientation=q_xyzw, orientation_covariance=cov, angular_velocity=g.tolist(),
                                       linear_acceleration=a.tolist()))
        self._publish_rpy(self.pub_rpy, "rpy", stamp, ref, q)
        tq = info.triad_q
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

    # ------------------------------------------------------------ diagnostics
    def health(self) -> tuple[int, str]:
        """(level, message) over the current diagnostics window (README.md "Diagnostics levels")."""
        est_win, node_win, rx0, out0, _ = self._win
        faults = {k: v - est_win[k] for k, v in self.est.counters.items() if (k.endswith("invalid") or k == "correction_failed")}
        faults.update({k: v - node_win[k] for k, v in self.node_events.items() if k not in (*RESTARTS, "state_nonfinite")})
        faults = {k: v for k, v in faults.items() if v > 0}
        restarted = {k: self.node_events[k] - node_win[k] for k in RESTARTS if self.node_events[k] > node_win[k]}
        rx, out = self.received - rx0, self.n_out - out0
        phase = "aligning" if not self.est.aligned else "running"
        if self.node_events["state_nonfinite"] > node_win["state_nonfinite"]:
            return diagnostics.ERROR, "non-finite estimate: not published, estimator reset"
        if self.offset.refused:
            return diagnostics.ERROR, self.offset.why()
        if self.offset.holding:
            return diagnostics.WARN, self.offset.why()
        if self.offset.state == shell_offset.COMPENSATED:
            phase += f", clock offset {self.offset.correction_ns * 1e-9:+.3f} s compensated"
        return shell_kit.loop_health(rx, out, self.n_out, shell_kit.idle_s(self.wall_last_imu), "imu samples", "imu/data_raw",
                                     faults, f"{phase}, {sum(faults.values())} input faults {faults}", restarted, phase)

    def _on_diag_timer(self) -> None:
        self._guarded(self._publish_diagnostics)

    def _publish_diagnostics(self) -> None:
        est = self.est
        level, msg = self.health()
        now_wall = time.monotonic()
        el = max(now_wall - self.t_start, 1e-9)
        vals: dict[str, object] = {
            "aligning": not est.aligned,
            TYPE_PARAM: est.type_name,
            "reference_frame": est.common.reference_frame,
            "received": self.received,
            "samples": est.samples,
            "published": self.n_out,
            "rate_hz": self.n_out / el,
            "window_rate_hz": (self.n_out - self._win[3]) / max(now_wall - self._win[4], 1e-9),
            "stamp_window_s": self.gate.window_ns * 1e-9,
            **self.offset.take_window(),
            "p_trace": float(np.trace(est.P)),
            "median_update_us": float(np.median(self.cost_ns)) / 1000.0 if self.cost_ns else 0.0,
            "gyro_bias": [round(b, 6) for b in est.bias],
        }
        if self.joint_ups is not None:  # the review: the joint reference is then not independent
            vals["estimator.joint_aiding"] = True
            vals["joint_aided"] = est.counters.get("joint_aided", 0)
            # what the joints aid: the heading too only with the yaw pot (and a rig frame); else the tilt only
            heading = getattr(est, "joint_rot_ref", None) is not None
            vals["joint_aiding_axes"] = "tilt + heading" if heading else "tilt only"
        for k in (*stamps.REJECTED, *RESTARTS, "state_nonfinite"):
            vals[k] = self.node_events[k]
        for k, v in sorted(est.counters.items()):
            vals[k] = v
        for k, v in sorted(self.node_events.items()):
            vals[k] = v
        for k, r in {**est.last_reason, **self.node_events.last_reason}.items():
            vals[f"last_reason.{k}"] = r
        self._win = (Counter(est.counters), Counter(self.node_events), self.received, self.n_out, now_wall)
        now = self.get_clock().now().nanoseconds
        st = diagnostics.status(f"{self.get_name()}: attitude estimator", "heli_estimator", level, msg, vals)
        self.pub_diag.publish(diagnostics.array(now, [st]))


def main(args: list[str] | None = None) -> None:
    """Entry point (console_scripts estimator_node, alias cekf_node); exit 2 on bad parameters."""
    executor.run_or_exit(CekfNode, "estimator_node", args)


if __name__ == "__main__":
    main()

