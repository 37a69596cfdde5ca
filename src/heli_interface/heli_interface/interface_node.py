"""interface_node: the real rig in place of plant_node (same topics, DESIGN.md).

The node is the shell of the rig backend role (heli_interface.backend): topics, stamps,
calibration to SI, the fail-safe watchdog and its supervisor, reconnect handling,
diagnostics levels and live parameters, once for every backend. Backends (parameter
``backend.type``, entry-point group ``heli_rig.backends``): ``serial`` (Arduino / Raspberry
Pi firmware speaking tables 3.1 / 3.2 over a serial port) or ``i2c`` (this host is the
Raspberry Pi: SEN-10724 and a PCA9685 on /dev/i2c-N; ``i2c.bus: fake`` runs a register-level
simulation).

Publishes imu/data_raw, imu/mag (same stamp), imu/raw_counts, /diagnostics; subscribes
actuator_cmd; service ~/clear_failsafe. See src/heli_interface/README.md.

The rig's firmware (firmware/, issue 22) reports its own latched/armed state in ``#`` lines
(heli_interface.board); the node then adds a ``board`` status (WARN "board latched: waiting for
arm", ERROR once it had been armed and latched itself, never OK while latched) and sends the
re-arm line only on an operator's arm action: ``~/clear_failsafe`` (also for a board that
booted latched while the host has not tripped) or ``board.arm_on_start`` (launch_rig's hardware
runs, tests, benches); never on a connect or reconnect alone. A board without ``#`` lines
(the thesis Arduino, firmware_emulator) sees nothing new.

The run's start (``start_subscribers``, ``start_joint_subscribers``; 0 = at once): the stream is
held -- samples read, none published, no command taken, no arm -- until imu/data_raw (and
joint_states) has that many matched readers, as plant_node's ``start_subscribers``: on a real rig
nothing is armed before the recorder and the estimator listen, and the bag has the first sample.
The ``link`` status is WARN while it waits, ERROR after ``start_timeout_s`` (it stays held).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState, MagneticField
from std_msgs.msg import Int32MultiArray, MultiArrayDimension, MultiArrayLayout
from std_srvs.srv import Trigger

from heli_interface import actuators as act
from heli_interface.backend import DEFAULT_TYPE, BackendTypeError, all_specs, make_backend
from heli_interface.backend import types as backend_types
from heli_interface.board import board_health
from heli_interface.timing import TimingStats
from heli_interface.watchdog import CLEARED, TRIPPED, WAITING, Watchdog, stamp_verdict
from heli_msgs_py import actuator_limits, executor, joints, topics
from heli_msgs_py import diagnostics as diag
from heli_msgs_py.actuator_limits import ActuatorLimits
from heli_msgs_py.convert import CommandError, command_to_numpy, imu_msg, mag_msg
from heli_msgs_py.diagnostics import EventCounter
from heli_msgs_py.frames import IMU_FRAME
from heli_msgs_py.joint_reader import JointReader
from heli_msgs_py.params import Param, declare, frame_id, in_range, one_of, text
from heli_msgs_py.qos import PUBLISHER_QOS, RELIABLE_SUB_QOS
from heli_msgs_py.sen10724 import RAW_FIELDS, CalibrationError, Sen10724Calibration
from heli_msgs_py.shell_kit import DIAGNOSTICS_PERIOD, DIAGNOSTICS_PERIOD_RANGE, ReaderWait, diagnostics_period_spec

DEPRECATED_PERIOD = "diagnostics_period_s"  # the interface's spelling before issue 26 (the other nodes: diagnostics_period)
ARM_SETTLE_S = 1.0  # board.arm_on_start: s of live outputs (valid commands flowing) before the arm
START_TIMEOUT_S = 10.0  # default start_timeout_s: wall s of a held stream before the wait is an ERROR


def _cal_check(v: str) -> str | None:
    if not v:
        return None
    r = text(4096)(v)
    if r:
        return r
    try:
        Sen10724Calibration.load_yaml(v)
    except (OSError, CalibrationError, ValueError) as e:
        return f"cannot load calibration: {e}"
    return None


def _specs() -> list[Param]:
    """The shell's parameters, then every registered backend's (backend.all_specs), then the actuator mapping's."""
    s = [
        Param(
            "backend.type",
            DEFAULT_TYPE,
            f"rig backend, one of {list(backend_types())} (serial: Arduino / Pi firmware, tables 3.1-3.2; i2c: SEN-10724 + "
            "PCA9685 on this host; entry-point group heli_rig.backends)",
            one_of(*backend_types()),
            read_only=True,
        ),
        Param("frame_id", IMU_FRAME, "header.frame_id of imu/data_raw and imu/mag (REP-145)", frame_id),
        Param("linear_acceleration_stddev", 0.04, "m/s^2, fills linear_acceleration_covariance diagonal", in_range(0.0, 50.0)),
        Param("angular_velocity_stddev", 0.0066, "rad/s, fills angular_velocity_covariance diagonal", in_range(0.0, 5.0)),
        Param("magnetic_field_stddev", 3.0e-7, "T, fills magnetic_field_covariance diagonal", in_range(0.0, 1.0e-3)),
        Param("calibration_file", "", "YAML with a 'calibration' mapping (Sen10724Calibration); empty: datasheet gains", _cal_check),
        Param(
            "actuator_limits_file",
            "",
            "servo travel = actuator limits YAML ('' = share/heli_msgs_py/config/actuator_limits.yaml, the file plant_node uses)",
            _limits_check,
            read_only=True,
        ),
        Param("rate_hz", 50.0, "sample rate, Hz: i2c read pacing; serial nominal period (jitter, fail-safe timeout)", in_range(1.0, 500.0)),
        Param("publish_raw_counts", True, "publish imu/raw_counts (std_msgs/Int32MultiArray) for calibrate"),
        diagnostics_period_spec(),
        Param(DEPRECATED_PERIOD, DIAGNOSTICS_PERIOD, "deprecated name of diagnostics_period (s): accepted with a warning",
              in_range(*DIAGNOSTICS_PERIOD_RANGE)),
        Param(
            "failsafe.timeout_samples",
            5,
            "latch the fail-safe after this many sample periods without a valid sample or (outputs live) a valid command",
            in_range(2, 50),
        ),
        Param("failsafe.start_latched", False, "start tripped: an operator must clear before the first command acts", read_only=True),
        Param("board.arm_on_start", False, "send the rig firmware's re-arm line once, when the board reports and the outputs have "
              f"been live for {ARM_SETTLE_S:g} s (an operator's arm at start: launch_rig's hardware runs, benches); never again "
              "on a reconnect", read_only=True),
        Param("start_subscribers", 0, "hold the stream (no sample published, outputs neutral, no arm) until imu/data_raw has "
              "this many matched readers (0 = stream at once; launch_rig: cekf + recorder, + hil_node on --hil)",
              in_range(0, 100), read_only=True),
        Param("start_joint_subscribers", 0, "with serial.joint_fields > 0, also hold it until joint_states has this many "
              "matched readers (launch_rig --joints: the recorder, and cekf with the joint aiding on)", in_range(0, 100),
              read_only=True),
        Param("start_timeout_s", START_TIMEOUT_S, "wall s of a held stream after which the wait is an ERROR in /diagnostics "
              "(the stream stays held: never armed before its readers listen)", in_range(0.1, 3600.0)),
        Param("command.stamp_max_age_s", 0.1, "s: reject a command stamped older than the latest sample minus this", in_range(0.001, 10.0)),
        Param("command.stamp_max_lead_s", 0.02, "s: reject a command stamped later than the latest sample plus this", in_range(0.0, 1.0)),
    ]
    s += all_specs()
    s += joints.specs()  # gimbal pots' calibration (serial.joint_fields > 0; heli_msgs_py.joints)
    default = act.ServoConfig(source="collective")
    for ch in act.SERVO_CHANNELS:  # the travel (source, centre, gain, end stops) is in the actuator limits file
        s += [
            Param(f"{ch}.pulse_min_us", default.pulse_min_us, "pulse at 0 deg, us", in_range(*act.PULSE_RANGE_US)),
            Param(f"{ch}.pulse_max_us", default.pulse_max_us, "pulse at 180 deg, us", in_range(*act.PULSE_RANGE_US)),
            Param(f"{ch}.pca9685_channel", act.SERVO_CHANNELS.index(ch), "PCA9685 output (i2c backend)", in_range(0, 15)),
        ]
    e = act.EscConfig()
    s += [
        Param("esc.idle_throttle", e.idle_throttle, "throttle while disarmed / fail-safe, 0..1", in_range(0.0, 1.0)),
        Param("esc.run_throttle", e.run_throttle, "throttle once armed (constant rotor speed), 0..1", in_range(0.0, 1.0)),
        Param("esc.arm_s", e.arm_s, "s of idle pulse before the ramp (ESC arming)", in_range(0.0, 30.0)),
        Param("esc.ramp_per_s", e.ramp_per_s, "throttle ramp, 1/s", in_range(0.01, 10.0)),
        Param("esc.pulse_min_us", e.pulse_min_us, "pulse at throttle 0, us", in_range(*act.PULSE_RANGE_US)),
        Param("esc.pulse_max_us", e.pulse_max_us, "pulse at throttle 1, us", in_range(*act.PULSE_RANGE_US)),
        Param("esc.pca9685_channel", e.pca9685_channel, "PCA9685 output (i2c backend)", in_range(0, 15)),
    ]
    return s


_LIMITS: dict[str, ActuatorLimits] = {}  # actuator limits file -> limits, loaded once (the parameter is read-only)


def _limits(path: str) -> ActuatorLimits:
    if path not in _LIMITS:
        _LIMITS[path] = actuator_limits.load(path or None)
    return _LIMITS[path]


def _limits_check(v: str) -> str | None:
    r = text(4096, allow_empty=True)(v)
    if r:
        return r
    try:
        _limits(v)
    except (OSError, ValueError) as e:  # LimitsError is a ValueError
        return f"cannot load actuator limits: {e}"
    return None


def _mapper_check(values: dict[str, Any]) -> str | None:
    try:
        act.from_params(_act_values(values), _limits(values["actuator_limits_file"]))
    except (OSError, TypeError, ValueError) as e:  # ConfigError / LimitsError are ValueErrors
        return str(e)
    return None


def _act_values(values: dict[str, Any]) -> dict[str, Any]:
    keys = tuple(c + "." for c in act.OUTPUT_CHANNELS)
    return {k: int(v) if k.endswith("pca9685_channel") else float(v) for k, v in values.items() if k.startswith(keys)}


class InterfaceNode(Node):
    """Thin ROS shell around a rig backend and the actuator / watchdog / timing cores.

    Threads: the executor (actuator_cmd, ~/clear_failsafe, parameters, /diagnostics timer),
    the reader (``backend.read()`` in a loop: samples), and the supervisor, which trips the
    fail-safe at its deadline even when no sample comes, keeps a neutral frame per period on
    the wire while the outputs are not live, and sends the neutral frame first on shutdown.
    ``self.lock`` (re-entrant) guards the watchdog, the ESC, the mapper and every write.
    """

    def __init__(self) -> None:
        super().__init__(topics.INTERFACE_NODE, namespace=topics.NAMESPACE)
        self.lock = threading.RLock()
        self.events = EventCounter()
        self._final = False  # shutdown began: only neutral lines go out from now on
        self._running = True
        self._wake = threading.Event()
        self._diag_now = False
        if "backend" in self._parameter_overrides:  # the selector before backend.type (issue 26: removed)
            raise BackendTypeError("parameter 'backend' was removed: use backend.type (one of "
                                   f"{list(backend_types())})")
        self.p = declare(self, _specs(), on_change=self._on_params, cross_check=_mapper_check)
        self.cal = Sen10724Calibration.load_yaml(self.p["calibration_file"]) if self.p["calibration_file"] else Sen10724Calibration()
        self.limits = _limits(self.p["actuator_limits_file"])
        self.mapper = act.from_params(_act_values(self.p), self.limits)
        self.esc = act.EscArming(self.mapper.esc)
        self.period_s = 1.0 / float(self.p["rate_hz"])
        self.watchdog = Watchdog(int(self.p["failsafe.timeout_samples"]), self.period_s, bool(self.p["failsafe.start_latched"]))
        self.timing = TimingStats(int(self.period_s * 1e9))
        self.last_u: np.ndarray | None = None
        self.last_outputs: act.Outputs = self.mapper.neutral()
        self.latest_stamp_ns: int | None = None  # ROS stamp of the latest valid sample
        self.samples_ok = 0
        self.frames_sent = 0
        self.failsafe_frames = 0
        self._last_tx_ns = 0
        self._up_since_ns = time.monotonic_ns()  # link up (opened / initialised) since
        self._diag_prev: dict[str, int] = {}
        # an operator's arm of the rig firmware waiting for the board to report (monotonic ns deadline; 0: none)
        self._arm_until_ns = (1 << 62) if self.p["board.arm_on_start"] else 0
        self._arm_on_start = bool(self.p["board.arm_on_start"])  # pending: waits for the loop to run (ARM_SETTLE_S)
        self._active_since_ns: int | None = None  # the watchdog is active (outputs live) since
        self.board_arms = 0
        # the stream is held (samples read, none published, commands not taken, no arm) until its readers match
        self._held_samples = 0

        self.pub_imu = self.create_publisher(Imu, topics.IMU_RAW, PUBLISHER_QOS)
        self.pub_mag = self.create_publisher(MagneticField, topics.MAG, PUBLISHER_QOS)
        self.pub_raw = self.create_publisher(Int32MultiArray, topics.IMU_RAW_COUNTS, PUBLISHER_QOS)
        self.pub_diag = self.create_publisher(diag.DiagnosticArray, topics.DIAGNOSTICS, PUBLISHER_QOS)
        self.create_subscription(JointState, topics.ACTUATOR_CMD, self._on_command, RELIABLE_SUB_QOS)
        self.create_service(Trigger, topics.CLEAR_FAILSAFE, self._on_clear)
        self.raw_layout = MultiArrayLayout(dim=[MultiArrayDimension(label=",".join(RAW_FIELDS), size=9, stride=9)], data_offset=0)

        self.kind = self.p["backend.type"]
        self.backend = make_backend(self.kind, self.p, self.cal, lambda: self.mapper.neutral())
        n_joints = int(self.p.get("serial.joint_fields", 0)) if self.kind == "serial" else 0
        self.joints = JointReader(joints.config_from_values(self.p, n_joints), self.period_s)
        self.pub_joints = self.create_publisher(JointState, topics.JOINT_STATES, PUBLISHER_QOS) if n_joints else None
        self.start_wait = ReaderWait(self._wanted_readers())  # 0 readers asked for: stream at once
        self.backend.on_up = self._on_link_up
        self.backend.on_error = self._link_error
        self.backend.open()
        self.reader = threading.Thread(target=self._read_loop, name="backend_reader", daemon=True)
        self.reader.start()
        if DEPRECATED_PERIOD in self._parameter_overrides:  # the interface's own spelling before issue 26
            self.get_logger().warn(f"parameter {DEPRECATED_PERIOD} is deprecated: use diagnostics_period (as the other nodes)")
            if "diagnostics_period" not in self._parameter_overrides:  # the new name, when given, wins
                self.p["diagnostics_period"] = self.p[DEPRECATED_PERIOD]
                self.set_parameters([Parameter("diagnostics_period", Parameter.Type.DOUBLE, float(self.p[DEPRECATED_PERIOD]))])
        self._diag_timer = self.create_timer(float(self.p["diagnostics_period"]), self._publish_diagnostics)
        self.supervisor = threading.Thread(target=self._supervise, name="failsafe_supervisor", daemon=True)
        self.supervisor.start()
        self.get_logger().info(
            f"interface ({self.kind}) up; calibration: {self.p['calibration_file'] or 'datasheet defaults'}; "
            f"fail-safe after {self.watchdog.timeout_samples} periods ({self.watchdog.timeout_ns / 1e6:.0f} ms)"
        )

    # --- parameters -----------------------------------------------------------------------
    def _on_params(self, changed: dict[str, Any]) -> None:
        """Accepted changes act at once (post-set callback, executor thread)."""
        with self.lock:
            if "calibration_file" in changed:
                v = changed["calibration_file"]
                self.cal = Sen10724Calibration.load_yaml(v) if v else Sen10724Calibration()
            if any(k.startswith(tuple(c + "." for c in act.OUTPUT_CHANNELS)) for k in changed):
                self.mapper = act.from_params(_act_values(self.p), self.limits)
                self.esc.cfg = self.mapper.esc
            if "rate_hz" in changed or "failsafe.timeout_samples" in changed:
                self.period_s = 1.0 / float(self.p["rate_hz"])
                self.watchdog.set_timing(int(self.p["failsafe.timeout_samples"]), self.period_s)
                self.timing.nominal = int(self.period_s * 1e9)
            self.backend.configure(self.p)  # the backend takes its live keys (rate, wire format, ...)
        period = changed.get("diagnostics_period", changed.get(DEPRECATED_PERIOD))
        if DEPRECATED_PERIOD in changed:
            self.get_logger().warn(f"parameter {DEPRECATED_PERIOD} is deprecated: use diagnostics_period")
        if period is not None:
            self._diag_timer.timer_period_ns = int(float(period) * 1e9)
            self._diag_timer.reset()
        self._wake.set()  # the supervisor re-reads the deadlines

    # --- backend ---------------------------------------------------------------------------
    def _link_up(self) -> bool:
        return self.backend.is_up

    def _on_link_up(self) -> None:
        """The link (re)opened (reader thread): stay latched, put the neutral frame on the wire at once."""
        self.timing.reset_period()
        with self.lock:
            self._up_since_ns = time.monotonic_ns()
            self._send(self.mapper.neutral(), neutral=True)

    def _link_error(self, why: str) -> None:
        """Port vanished, read or write error (any thread): latch if the outputs were live."""
        with self.lock:
            self.events.count("link_errors", why)
            if self.watchdog.on_link_error(time.monotonic_ns(), why):
                self._tripped()

    def _read_loop(self) -> None:
        """Reader thread: the backend's samples (it paces itself and reconnects) until shutdown."""
        while self._running:
            sample = self.backend.read()
            self._service_arm()
            if self._stopping():
                self._go_final()  # SIGINT / SIGTERM: neutral first, before anything else
                return
            if sample is not None:
                self._on_sample(sample.raw, sample.read_ns, sample.adc)

    def _send(self, out: act.Outputs, neutral: bool = False) -> bool:
        """Send one actuator frame to the device (caller holds the lock); after shutdown
        began only the neutral frame goes out. A failed write reports a link error."""
        if self._final and not neutral:
            return False
        self.last_outputs = out
        ok = self.backend.neutral() if neutral else self.backend.write(out)  # a failure calls _link_error (re-entrant lock)
        if ok:
            self.frames_sent += 1
            self._last_tx_ns = time.monotonic_ns()
        return ok

    def _send_neutral(self) -> None:
        self.esc.update(0.0, False)
        if self._send(self.mapper.neutral(), neutral=True):
            self.failsafe_frames += 1

    def _tripped(self) -> None:
        """The watchdog just latched (caller holds the lock): neutral on the wire at once."""
        wd = self.watchdog
        self.events.count("failsafe_trips", wd.reason)
        self._send_neutral()
        self.get_logger().error(
            f"FAIL-SAFE: {wd.reason}: neutral servos, idle throttle; call ~/clear_failsafe, then fresh commands re-arm the ESC"
        )
        self._diag_now = True
        self._wake.set()

    def _go_final(self) -> None:
        """Shutdown: neutral line first; from now on nothing else reaches the device."""
        with self.lock:
            if self._final:
                return
            self._final = True
            self._send_neutral()

    def _stopping(self) -> bool:
        """A stop was requested (SIGINT / SIGTERM / parent gone: executor.STOP) or the context is gone."""
        return bool(executor.STOP) or not self.context.ok()

    def _supervise(self) -> None:
        """Fail-safe deadlines, the neutral keep-alive and the shutdown check, on wall time."""
        while self._running:
            now = time.monotonic_ns()
            if self._stopping():
                self._go_final()
                return
            with self.lock:
                wd = self.watchdog
                if wd.check(now):
                    self._tripped()
                keep_alive_ns = int(1.5 * self.period_s * 1e9)  # > 1 period: no extra line while samples drive them
                idle = not self._final and not wd.output_enabled and self._link_up()
                if idle and now - self._last_tx_ns >= keep_alive_ns:
                    self._send_neutral()  # a neutral line about every period even when no sample comes
                wake = [now + keep_alive_ns]
                if idle:
                    wake.append(self._last_tx_ns + keep_alive_ns)
                deadline = wd.deadline_ns()
                if deadline is not None:
                    wake.append(deadline + 100_000)  # just past it: check() trips on > timeout
                diag_now, self._diag_now = self._diag_now, False
            if diag_now:
                self._publish_diagnostics()
            self._wake.wait(max(min(wake) - time.monotonic_ns(), 200_000) / 1e9)
            self._wake.clear()

    # --- the stream's start: its readers matched (start_subscribers) ---------------------------------
    def _wanted_readers(self) -> list[tuple[str, Any, int]]:
        """(topic, publisher, matched readers it waits for) of the held stream's topics."""
        out = [(topics.IMU_RAW, self.pub_imu, int(self.p["start_subscribers"]))]
        if self.pub_joints is not None:
            out.append((topics.JOINT_STATES, self.pub_joints, int(self.p["start_joint_subscribers"])))
        return out

    def _stream_held(self) -> bool:
        """True while the stream waits for its readers (reader thread, with each sample); at
        the first sample they are all matched it starts, said once in the log."""
        w = self.start_wait
        if not w.waiting:
            return False
        held_s = w.held_s()
        event = w.poll(float(self.p["start_timeout_s"]))
        if event == "matched":
            self.get_logger().info(f"stream started: {w.text()} matched after {held_s:.2f} s "
                                   f"({self._held_samples} samples read before, not published)")
            self._diag_now = True
            self._wake.set()
            return False
        self._held_samples += 1
        if event == "timeout":
            self.get_logger().error(f"stream held for {self.p['start_timeout_s']:g} s: {w.text()} matched; "
                                    "no sample published, outputs neutral, not armed (is the recorder / estimator up?)")
            self._diag_now = True
            self._wake.set()
        return True

    # --- the rig firmware's arm (operator actions only) -------------------------------------------
    def _board(self) -> Any:
        """The backend's BoardState when the board reports one since the link came up, else None."""
        b = getattr(self.backend, "board", None)
        return b if b is not None and b.known and hasattr(self.backend, "arm") else None

    def _service_arm(self) -> None:
        """Send a pending operator arm once the board has reported (reader thread)."""
        if not self._arm_until_ns:
            return
        if time.monotonic_ns() > self._arm_until_ns:
            self._arm_until_ns = 0
            self.events.count("board_arm_expired", "no board status within 3 s of ~/clear_failsafe")
            return
        if self._board() is None:
            return
        if self._arm_on_start:
            if self.start_wait.waiting:
                return  # the run has not started: its readers do not listen yet
            # the run's start: arm once the loop runs (outputs live for ARM_SETTLE_S), so the board's
            # own 100 ms watchdog does not latch it again in the start-up transient of the graph
            with self.lock:
                live = self.watchdog.output_enabled
                now = time.monotonic_ns()
                if not live:
                    self._active_since_ns = None
                    return
                if self._active_since_ns is None:
                    self._active_since_ns = now
                if now - self._active_since_ns < ARM_SETTLE_S * 1e9:
                    return
            self._arm_on_start = False
        self._arm_now()

    def _arm_now(self) -> bool:
        with self.lock:
            self._arm_until_ns = 0
            if self._final:
                return False
            ok = bool(self.backend.arm())
        if ok:
            self.board_arms += 1
            self.get_logger().warning("board: re-arm line sent (operator arm)")
            self._diag_now = True
            self._wake.set()
        return ok

    # --- samples -----------------------------------------------------------------------------
    def _on_sample(self, raw: np.ndarray, read_ns: int, adc: tuple[int, ...] = ()) -> None:
        stamp = self.get_clock().now().nanoseconds
        gyro, accel, mag = self.cal.raw_to_si(raw)
        with self.lock:
            if self._final:
                return
            self.samples_ok += 1
            self.latest_stamp_ns = stamp
            self.timing.on_sample(stamp, read_ns)
            self.watchdog.on_sample(time.monotonic_ns())
            throttle = self.esc.update(self.period_s, self.watchdog.output_enabled)
            if not self.watchdog.output_enabled:
                self._send_neutral()  # one neutral line per sample while not live
            elif self.last_u is not None and self.esc.state == "ramping":
                self._send(self.mapper.map(self.last_u, throttle))  # keep the ramp moving between commands
        if self._stream_held():
            return  # read (the link and its watchdog live), not published: the run starts once its readers listen
        sa, sg, sm = (float(self.p[k]) for k in ("linear_acceleration_stddev", "angular_velocity_stddev", "magnetic_field_stddev"))
        fid = self.p["frame_id"]
        if self.pub_joints is not None:  # the pots read with this sample, calibrated, faults left out (heli_msgs_py.joint_reader);
            # before the Imu sample: an aiding estimator takes them with it
            names, rad = self.joints.read(adc, gyro)
            msg = JointState(name=names, position=rad)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            self._publish(self.pub_joints, msg)
        self._publish(self.pub_imu, imu_msg(stamp, gyro, accel, fid, gyro_cov=sg * sg, accel_cov=sa * sa))
        self._publish(self.pub_mag, mag_msg(stamp, mag, fid, cov=sm * sm))
        if self.p["publish_raw_counts"]:
            self._publish(self.pub_raw, Int32MultiArray(layout=self.raw_layout, data=[int(x) for x in raw]))

    def _publish(self, pub: Any, msg: Any) -> None:
        """Publish from any thread; after shutdown began (context invalid) go final quietly."""
        if self._final:
            return
        try:
            pub.publish(msg)
        except executor.SHUTDOWN_ERRORS as e:  # the context went away under us (someone called rclpy.shutdown)
            if self._stopping():
                self._go_final()
                return
            self.events.count("publish_errors", str(e))

    # --- commands ----------------------------------------------------------------------------
    def _on_command(self, msg: JointState) -> None:
        arrival = self.get_clock().now().nanoseconds
        try:
            stamp, u = command_to_numpy(msg)
        except CommandError as e:
            self.events.count("bad_commands", str(e))
            self.get_logger().warning(f"actuator_cmd rejected: {e}", throttle_duration_sec=2.0)
            return
        with self.lock:
            if self._final:
                return
            if self.start_wait.waiting:  # no sample published yet: no command can answer one
                self.events.count("commands_not_live", "stream held: waiting for its readers")
                return
            kind = stamp_verdict(
                stamp,
                self.latest_stamp_ns,
                int(float(self.p["command.stamp_max_age_s"]) * 1e9),
                int(float(self.p["command.stamp_max_lead_s"]) * 1e9),
            )
            if kind is not None:
                rel = "" if self.latest_stamp_ns is None else f", {(stamp - self.latest_stamp_ns) / 1e9:+.3f} s from the latest sample"
                why = f"stamp {stamp / 1e9:.3f} s {kind}{rel}"
                self.events.count("commands_rejected_stamp", why)
                self.events.count(f"stamp_rejected.{kind}", why)
                self.get_logger().warning(f"actuator_cmd rejected: {why}", throttle_duration_sec=2.0)
                return
            self.timing.on_command(stamp, arrival)
            ok, why = self.watchdog.on_command(time.monotonic_ns(), self._link_up())
            if not ok:
                self.events.count("commands_ignored_latched" if self.watchdog.state == TRIPPED else "commands_not_live", why)
                return
            self.last_u = u
            out = self.mapper.map(u, self.esc.throttle)
            if out.clamped:
                self.events.count("clamped_commands", f"clamped {list(out.clamped)}")
            self._send(out)

    def _on_clear(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        with self.lock:
            res.success, res.message = self.watchdog.clear(time.monotonic_ns(), self._link_up())
            board = self._board()
            if board is not None and (res.success or board.latched):
                # the operator's arm: the rig firmware leaves its latch too (also a board that booted
                # latched while this host had not tripped)
                if self._arm_now():
                    res.message = (res.message + "; board re-armed") if res.success else "board re-armed (host fail-safe not tripped)"
                    res.success = True
            elif board is None and getattr(getattr(self.backend, "board", None), "statuses", 0):
                # a firmware board between a reconnect and its next status line (<= 1 s): arm when it reports
                self._arm_until_ns = time.monotonic_ns() + 3_000_000_000
        self.get_logger().warning(f"~/clear_failsafe: {res.message}")
        self._diag_now = True
        self._wake.set()
        return res

    # --- diagnostics -------------------------------------------------------------------------
    _DROPS = ("publish_errors", "link_errors", "backend.drops")
    _REJECTS = ("bad_commands", "commands_rejected_stamp", "commands_ignored_latched", "commands_not_live")

    def _publish_diagnostics(self) -> None:
        """Levels tell the truth (DESIGN.md): OK only while valid samples and commands flow and
        the link takes the writes; WARN while dropping, rejecting or waiting; ERROR in
        fail-safe or with the link down / no valid sample."""
        with self.lock:
            now = time.monotonic_ns()
            wd = self.watchdog
            st = self.backend.diagnostics()
            ev = {**self.events, "backend.drops": st.drops, "backend.dropped_inputs": st.dropped_inputs}
            delta = {k: v - self._diag_prev.get(k, 0) for k, v in ev.items()}
            self._diag_prev = ev
            t = self.timing.summary()
            link_up = self._link_up()
            age_ms = None if wd.last_sample_ns is None else (now - wd.last_sample_ns) / 1e6
            link_vals: dict[str, object] = {
                "backend": self.kind,
                "samples_ok": self.samples_ok,
                "last_valid_sample_age_ms": -1.0 if age_ms is None else age_ms,
                "link_errors": ev.get("link_errors", 0),
                "publish_errors": ev.get("publish_errors", 0),
                "stream_held": self.start_wait.waiting,
                **st.values,
            }
            if "link_errors" in self.events.last_reason:
                link_vals["last_link_error"] = self.events.last_reason["link_errors"]
            drops = sum(delta.get(k, 0) for k in self._DROPS)
            timeout_ms = wd.timeout_ns / 1e6
            if not link_up:
                level, msg = diag.ERROR, st.down_message
            elif age_ms is None:
                since_ms = (now - self._up_since_ns) / 1e6
                level = diag.ERROR if since_ms > timeout_ms else diag.WARN
                msg = f"no valid sample in {since_ms:.0f} ms since the link came up ({st.dropped_inputs} lines dropped)"
            elif age_ms > timeout_ms:
                level = diag.ERROR
                msg = f"no valid sample for {age_ms:.0f} ms ({delta.get('backend.dropped_inputs', 0)} lines dropped in the last period)"
            elif self.start_wait.waiting:
                held_s = self.start_wait.held_s()
                level = diag.ERROR if held_s > float(self.p["start_timeout_s"]) else diag.WARN
                msg = (f"stream held {held_s:.1f} s (start_timeout_s {self.p['start_timeout_s']:g}): waiting for "
                       f"{self.start_wait.text()} matched; {self._held_samples} samples read, none published, no arm")
            elif drops:
                level, msg = diag.WARN, f"streaming, {drops} lines/writes dropped in the last period"
            else:
                level, msg = diag.OK, "streaming"

            rejected = sum(delta.get(k, 0) for k in self._REJECTS)
            fs_vals = {
                "state": wd.state,
                "latched": wd.latched,
                "reason": wd.reason,
                "trips": wd.trips,
                **{f"trips.{k}": v for k, v in sorted(wd.trip_causes.items())},
                "samples_since_command": wd.samples_since_command,
                "timeout_samples": wd.timeout_samples,
                "timeout_ms": timeout_ms,
                "ignored_while_latched": wd.ignored_while_latched,
                "bad_commands": ev.get("bad_commands", 0),
                "commands_rejected_stamp": ev.get("commands_rejected_stamp", 0),
                **{k: v for k, v in sorted(ev.items()) if k.startswith("stamp_rejected.")},
                "commands_not_live": ev.get("commands_not_live", 0),
                "clamped_commands": ev.get("clamped_commands", 0),
                "frames_sent": self.frames_sent,
                "failsafe_frames": self.failsafe_frames,
                "esc_state": self.esc.state,
                "esc_throttle": self.esc.throttle,
                "u_limits": " ".join(f"{c}=[{lo:g},{hi:g}]" for c, (lo, hi) in self.limits.as_dict().items()),
            }
            for k in ("bad_commands", "commands_rejected_stamp"):
                if k in self.events.last_reason:
                    fs_vals[f"last_{k}"] = self.events.last_reason[k]
            if wd.state == TRIPPED:
                fs_level, fs_msg = diag.ERROR, f"FAIL-SAFE latched: {wd.reason}; call ~/clear_failsafe, then fresh commands re-arm"
            elif wd.state == CLEARED:
                fs_level, fs_msg = diag.WARN, "cleared, waiting for a fresh command (the ESC re-arms from idle)"
            elif wd.state == WAITING:
                fs_level, fs_msg = diag.WARN, "waiting for the first valid command (outputs neutral)"
            elif rejected:
                fs_level, fs_msg = diag.WARN, f"commands flowing, {rejected} rejected in the last period"
            elif self.esc.state != "running":
                fs_level, fs_msg = diag.WARN, f"commands flowing, ESC {self.esc.state} (idle for esc.arm_s, then ramp)"
            else:
                fs_level, fs_msg = diag.OK, "commands flowing"
            board = board_health(st.board, bool(self._arm_until_ns)) if st.board is not None else None
        name = self.get_name()
        hw = st.hardware_id
        statuses = [
            diag.status(f"{name}: link", hw, level, msg, link_vals),
            diag.status(f"{name}: fail-safe", hw, fs_level, fs_msg, fs_vals),
            diag.status(f"{name}: timing", hw, diag.OK, "tables 4.1/4.2, N1/N2/N3", t),
        ]
        if board is not None:
            b_vals = {k: v for k, v in st.values.items() if k.startswith("board")}
            b_vals["board_arms"] = self.board_arms
            statuses.append(diag.status(f"{name}: board", hw, getattr(diag, board[0]), board[1], b_vals))
        if self.pub_joints is not None:
            j_level, j_msg, j_vals = self.joints.health()
            statuses.append(diag.status(f"{name}: joints", hw, getattr(diag, j_level), j_msg, j_vals))
        self._publish(self.pub_diag, diag.array(self.get_clock().now().nanoseconds, statuses))

    # --- shutdown ----------------------------------------------------------------------------
    def shutdown_failsafe(self) -> None:
        """SIGINT / SIGTERM / exit: the neutral line first, then stop the threads, close the device."""
        self._go_final()
        self._running = False
        self._wake.set()
        for th in (self.reader, self.supervisor):
            if th is not None and th.is_alive():
                th.join(timeout=1.0)
        self.backend.close()


def _failsafe_on_exit(node: InterfaceNode) -> None:
    node.shutdown_failsafe()
    print("interface_node: fail-safe sent, device closed", flush=True)


def main(args: list[str] | None = None) -> None:
    """Entry point: spin; on SIGINT/SIGTERM send the fail-safe before closing the device."""
    executor.run_or_exit(InterfaceNode, "interface_node", args, finalize=_failsafe_on_exit)


if __name__ == "__main__":
    main()
