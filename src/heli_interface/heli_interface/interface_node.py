"""interface_node: the real rig in place of plant_node (same topics, DESIGN.md).

Backends (param ``backend``): ``serial`` (Arduino / Raspberry Pi firmware speaking tables
3.1 / 3.2 over a serial port) or ``i2c`` (this host is the Raspberry Pi: SEN-10724 and a
PCA9685 on /dev/i2c-N; ``i2c.bus: fake`` runs a register-level simulation).

Publishes imu/data_raw, imu/mag (same stamp), imu/raw_counts, /diagnostics; subscribes
actuator_cmd; service ~/clear_failsafe. See src/heli_interface/README.md.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, MagneticField
from std_msgs.msg import Int32MultiArray, MultiArrayDimension, MultiArrayLayout
from std_srvs.srv import Trigger

from heli_interface import actuators as act
from heli_interface.protocol import CommandFormat, ParseError, parse_sample
from heli_interface.timing import TimingStats
from heli_interface.watchdog import Watchdog
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import executor, topics
from heli_msgs_py.convert import CommandError, command_to_numpy, imu_msg, mag_msg
from heli_msgs_py.diagnostics import EventCounter
from heli_msgs_py.frames import IMU_FRAME
from heli_msgs_py.params import Param, declare, in_range, nonneg, one_of, positive
from heli_msgs_py.qos import PUBLISHER_QOS, RELIABLE_SUB_QOS
from heli_msgs_py.sen10724 import RAW_FIELDS, CalibrationError, Sen10724Calibration


def _cal_check(v: str) -> str | None:
    if not v:
        return None
    try:
        Sen10724Calibration.load_yaml(v)
    except (OSError, CalibrationError, ValueError) as e:
        return f"cannot load calibration: {e}"
    return None


def _order_check(v: list[str]) -> str | None:
    return None if sorted(v) == sorted(act.OUTPUT_CHANNELS) else f"must be a permutation of {list(act.OUTPUT_CHANNELS)}, got {list(v)}"


def _specs() -> list[Param]:
    s = [
        Param(
            "backend",
            "serial",
            "serial (Arduino / Pi firmware, tables 3.1-3.2) or i2c (SEN-10724 + PCA9685 on this host)",
            one_of("serial", "i2c"),
            read_only=True,
        ),
        Param("frame_id", IMU_FRAME, "header.frame_id of imu/data_raw and imu/mag (REP-145)"),
        Param("linear_acceleration_stddev", 0.04, "m/s^2, fills linear_acceleration_covariance diagonal", nonneg),
        Param("angular_velocity_stddev", 0.0066, "rad/s, fills angular_velocity_covariance diagonal", nonneg),
        Param("magnetic_field_stddev", 3.0e-7, "T, fills magnetic_field_covariance diagonal", nonneg),
        Param("calibration_file", "", "YAML with a 'calibration' mapping (Sen10724Calibration); empty: datasheet gains", _cal_check),
        Param("rate_hz", 50.0, "sample rate: i2c read timer; serial nominal period for jitter", in_range(1.0, 1000.0)),
        Param("publish_raw_counts", True, "publish imu/raw_counts (std_msgs/Int32MultiArray) for calibrate"),
        Param("diagnostics_period_s", 1.0, "s between /diagnostics messages", positive),
        Param("failsafe.timeout_samples", 3, "trip on the N-th consecutive sample without a valid command", in_range(2, 1000)),
        Param("failsafe.start_latched", False, "start tripped: an operator must clear before the first command acts", read_only=True),
        Param("serial.port", "/dev/ttyUSB0", "serial device (or the firmware emulator's --link)", read_only=True),
        Param("serial.baud", 115200, "baud rate (8N1)", positive, read_only=True),
        Param(
            "serial.channel_order", list(act.DEFAULT_WIRE_ORDER), "output channel of each 'dd.dd' command field (table 3.2)", _order_check
        ),
        Param("serial.separator", "", "string between command fields (thesis: none)"),
        Param("serial.reconnect_backoff_max_s", 0.5, "max s between reopen attempts of a vanished port", positive, read_only=True),
        Param("i2c.bus", "1", "I2C bus number (/dev/i2c-N) or 'fake' (register-level simulation)", read_only=True),
        Param("i2c.block_read", True, "3 block reads per sample (false: 18 byte reads as annex II)"),
        Param("i2c.pca9685_address", 0x40, "PCA9685 7-bit address", in_range(0x03, 0x77), read_only=True),
        Param("i2c.pwm_hz", 50.0, "servo PWM frequency, Hz", in_range(24.0, 1526.0), read_only=True),
        Param("i2c.osc_hz", 25e6, "PCA9685 oscillator, Hz (calibrate against a scope)", positive, read_only=True),
    ]
    default = act.ServoConfig(source="collective")
    for ch in act.SERVO_CHANNELS:
        s += [
            Param(f"{ch}.source", act.DEFAULT_SOURCES[ch], f"model input driving {ch}", one_of(*act.ACTUATOR_CHANNELS)),
            Param(f"{ch}.centre_deg", default.centre_deg, "servo angle at U = 0 (and in fail-safe), deg"),
            Param(f"{ch}.gain_deg", default.gain_deg, "deg per unit U (sign = direction)"),
            Param(f"{ch}.min_deg", default.min_deg, "lower clamp, deg"),
            Param(f"{ch}.max_deg", default.max_deg, "upper clamp, deg"),
            Param(f"{ch}.pulse_min_us", default.pulse_min_us, "pulse at 0 deg, us"),
            Param(f"{ch}.pulse_max_us", default.pulse_max_us, "pulse at 180 deg, us"),
            Param(f"{ch}.pca9685_channel", act.SERVO_CHANNELS.index(ch), "PCA9685 output (i2c backend)", in_range(0, 15)),
        ]
    e = act.EscConfig()
    s += [
        Param("esc.idle_throttle", e.idle_throttle, "throttle while disarmed / fail-safe, 0..1", in_range(0.0, 1.0)),
        Param("esc.run_throttle", e.run_throttle, "throttle once armed (constant rotor speed), 0..1", in_range(0.0, 1.0)),
        Param("esc.arm_s", e.arm_s, "s of idle pulse before the ramp (ESC arming)", nonneg),
        Param("esc.ramp_per_s", e.ramp_per_s, "throttle ramp, 1/s", positive),
        Param("esc.pulse_min_us", e.pulse_min_us, "pulse at throttle 0, us"),
        Param("esc.pulse_max_us", e.pulse_max_us, "pulse at throttle 1, us"),
        Param("esc.pca9685_channel", e.pca9685_channel, "PCA9685 output (i2c backend)", in_range(0, 15)),
    ]
    return s


def _mapper_check(values: dict[str, Any]) -> str | None:
    try:
        act.from_params(_act_values(values))
    except (act.ConfigError, TypeError, ValueError) as e:
        return str(e)
    return None


def _act_values(values: dict[str, Any]) -> dict[str, Any]:
    keys = tuple(c + "." for c in act.OUTPUT_CHANNELS)
    out = {}
    for k, v in values.items():
        if k.startswith(keys):
            out[k] = int(v) if k.endswith("pca9685_channel") else (v if k.endswith(".source") else float(v))
    return out


class InterfaceNode(Node):
    """Thin ROS shell around the protocol / actuator / watchdog / timing cores."""

    def __init__(self) -> None:
        super().__init__(topics.INTERFACE_NODE, namespace=topics.NAMESPACE)
        self.p = declare(self, _specs(), on_change=self._on_params, cross_check=_mapper_check)
        self.lock = threading.Lock()
        self.events = EventCounter()
        self.cal = Sen10724Calibration.load_yaml(self.p["calibration_file"]) if self.p["calibration_file"] else Sen10724Calibration()
        self.mapper = act.from_params(_act_values(self.p))
        self.esc = act.EscArming(self.mapper.esc)
        self.cmd_fmt = CommandFormat(tuple(self.p["serial.channel_order"]), self.p["serial.separator"])
        self.watchdog = Watchdog(int(self.p["failsafe.timeout_samples"]), bool(self.p["failsafe.start_latched"]))
        self.period_s = 1.0 / float(self.p["rate_hz"])
        self.timing = TimingStats(int(self.period_s * 1e9))
        self.last_u: np.ndarray | None = None
        self.last_outputs: act.Outputs = self.mapper.neutral()
        self.samples_ok = 0
        self.frames_sent = 0
        self.failsafe_frames = 0

        self.pub_imu = self.create_publisher(Imu, topics.IMU_RAW, PUBLISHER_QOS)
        self.pub_mag = self.create_publisher(MagneticField, topics.MAG, PUBLISHER_QOS)
        self.pub_raw = self.create_publisher(Int32MultiArray, topics.IMU_RAW_COUNTS, PUBLISHER_QOS)
        self.pub_diag = self.create_publisher(diag.DiagnosticArray, topics.DIAGNOSTICS, PUBLISHER_QOS)
        self.create_subscription(JointState, topics.ACTUATOR_CMD, self._on_command, RELIABLE_SUB_QOS)
        self.create_service(Trigger, topics.CLEAR_FAILSAFE, self._on_clear)
        self.raw_layout = MultiArrayLayout(dim=[MultiArrayDimension(label=",".join(RAW_FIELDS), size=9, stride=9)], data_offset=0)

        self.backend = self.p["backend"]
        self.link = None
        self.i2c = None
        self._running = True
        self._i2c_next_init = 0.0
        self._i2c_backoff = 0.05
        if self.backend == "serial":
            from heli_interface.serial_backend import SerialLink

            self.link = SerialLink(
                self.p["serial.port"], int(self.p["serial.baud"]), backoff_max_s=float(self.p["serial.reconnect_backoff_max_s"])
            )
            self.link.on_reopen = self.timing.reset_period
            self.reader = threading.Thread(target=self._serial_loop, name="serial_reader", daemon=True)
            self.reader.start()
        else:
            self.i2c = self._make_i2c()
            self.create_timer(self.period_s, self._i2c_tick)
        self.create_timer(float(self.p["diagnostics_period_s"]), self._publish_diagnostics)
        self.get_logger().info(f"interface ({self.backend}) up; calibration: {self.p['calibration_file'] or 'datasheet defaults'}")

    # --- parameters -----------------------------------------------------------------------
    def _on_params(self, changed: dict[str, Any]) -> None:
        with self.lock:
            if "calibration_file" in changed:
                v = changed["calibration_file"]
                self.cal = Sen10724Calibration.load_yaml(v) if v else Sen10724Calibration()
            if any(k.startswith(tuple(c + "." for c in act.OUTPUT_CHANNELS)) for k in changed):
                self.mapper = act.from_params(_act_values(self.p))
                self.esc.cfg = self.mapper.esc
            if "serial.channel_order" in changed or "serial.separator" in changed:
                self.cmd_fmt = CommandFormat(tuple(self.p["serial.channel_order"]), self.p["serial.separator"])
            if "failsafe.timeout_samples" in changed:
                self.watchdog.timeout_samples = int(changed["failsafe.timeout_samples"])

    # --- backends ---------------------------------------------------------------------------
    def _make_i2c(self) -> Any:
        from heli_interface.i2c import I2CBackend

        bus_name = str(self.p["i2c.bus"])
        if bus_name == "fake":
            from heli_interface.i2c_fake import FakeSMBus
            from heli_interface.trajectory import Trajectory
            from heli_model_sim.sensor import SimulatedSen10724

            sensor = SimulatedSen10724(self.cal, noise_enabled=False)
            traj = Trajectory()
            t0 = time.monotonic()
            bus = FakeSMBus(lambda: sensor.sample(self.period_s, *traj.truth(time.monotonic() - t0)))
        else:
            from smbus2 import SMBus

            bus = SMBus(int(bus_name))
        return I2CBackend(
            bus,
            bool(self.p["i2c.block_read"]),
            int(self.p["i2c.pca9685_address"]),
            float(self.p["i2c.pwm_hz"]),
            float(self.p["i2c.osc_hz"]),
        )

    def _serial_loop(self) -> None:
        assert self.link is not None
        while self._running:
            for ln in self.link.poll():
                try:
                    raw = parse_sample(ln.data)
                except ParseError as e:
                    self.events.count("parse_errors", e.reason)
                    self.events.count(f"parse_error.{e.kind}", e.reason)
                    continue
                self._on_sample(raw, ln.t_done_ns - ln.t_first_ns)
            overlong = self.link.framer.overlong
            if overlong > self.events["parse_error.overlong_unframed"]:
                n = overlong - self.events["parse_error.overlong_unframed"]
                self.events.count("parse_error.overlong_unframed", "line longer than the framing buffer", n)
                self.events.count("parse_errors", "overlong line", n)

    def _i2c_tick(self) -> None:
        assert self.i2c is not None
        now = time.monotonic()
        if self._i2c_next_init >= 0 and now >= self._i2c_next_init:
            try:
                self.i2c.init()
                self._i2c_next_init = -1.0
                self._i2c_backoff = 0.05
                self.i2c.write_pulses(self.mapper.pca9685_pulses(self.mapper.neutral()))
            except (OSError, RuntimeError) as e:
                self.events.count("i2c_init_failures", str(e))
                self._i2c_next_init = now + self._i2c_backoff
                self._i2c_backoff = min(self._i2c_backoff * 2, 1.0)
                return
        if self._i2c_next_init >= 0:
            return
        t0 = time.monotonic_ns()
        try:
            raw = self.i2c.read()
        except OSError as e:
            self.events.count("i2c_read_errors", str(e))
            if self.events["i2c_read_errors"] % 5 == 0:
                self._i2c_next_init = now  # several errors: re-init the devices
            return
        self._on_sample(raw, time.monotonic_ns() - t0)

    def _send(self, out: act.Outputs) -> None:
        """Send one actuator frame to the device (caller holds the lock)."""
        self.last_outputs = out
        try:
            if self.link is not None:
                if self.link.write_line(self.cmd_fmt.format(out.percent)):
                    self.frames_sent += 1
            elif self.i2c is not None and self._i2c_next_init < 0:
                self.i2c.write_pulses(self.mapper.pca9685_pulses(out))
                self.frames_sent += 1
        except (OSError, ValueError) as e:
            self.events.count("output_errors", str(e))

    # --- samples -----------------------------------------------------------------------------
    def _on_sample(self, raw: np.ndarray, read_ns: int) -> None:
        stamp = self.get_clock().now().nanoseconds
        gyro, accel, mag = self.cal.raw_to_si(raw)
        with self.lock:
            self.samples_ok += 1
            self.timing.on_sample(stamp, read_ns)
            tripped = self.watchdog.on_sample()
            throttle = self.esc.update(self.period_s, self.watchdog.output_enabled)
            if tripped:
                self.get_logger().error(
                    f"FAIL-SAFE: no valid actuator_cmd for {self.watchdog.missed} samples: neutral servos, idle throttle; "
                    "call ~/clear_failsafe and send fresh commands to resume"
                )
            if not self.watchdog.output_enabled:
                self._send(self.mapper.neutral())
                self.failsafe_frames += 1
            elif self.last_u is not None and self.esc.state in ("ramping",):
                self._send(self.mapper.map(self.last_u, throttle))  # keep the ramp moving between commands
        sa, sg, sm = (float(self.p[k]) for k in ("linear_acceleration_stddev", "angular_velocity_stddev", "magnetic_field_stddev"))
        fid = self.p["frame_id"]
        self.pub_imu.publish(imu_msg(stamp, gyro, accel, fid, gyro_cov=sg * sg, accel_cov=sa * sa))
        self.pub_mag.publish(mag_msg(stamp, mag, fid, cov=sm * sm))
        if self.p["publish_raw_counts"]:
            self.pub_raw.publish(Int32MultiArray(layout=self.raw_layout, data=[int(x) for x in raw]))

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
            self.timing.on_command(stamp, arrival)
            if not self.watchdog.on_command():
                self.events.count("commands_ignored_latched", "fail-safe latched: call ~/clear_failsafe")
                return
            self.last_u = u
            out = self.mapper.map(u, self.esc.throttle)
            if out.clamped:
                self.events.count("clamped_commands", f"clamped {list(out.clamped)}")
            self._send(out)

    def _on_clear(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        with self.lock:
            res.success, res.message = self.watchdog.clear()
        self.get_logger().warning(f"~/clear_failsafe: {res.message}")
        return res

    # --- diagnostics -------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        with self.lock:
            wd = self.watchdog
            ev = dict(self.events)
            t = self.timing.summary()
            link_vals: dict[str, object] = {
                "backend": self.backend,
                "samples_ok": self.samples_ok,
                "parse_errors": ev.get("parse_errors", 0),
            }
            for k, v in ev.items():
                if k.startswith("parse_error.") or k.startswith("i2c_"):
                    link_vals[k] = v
            level, msg = diag.OK, "streaming"
            if self.link is not None:
                link_vals.update(
                    port=self.link.port,
                    open=self.link.is_open,
                    **{k: self.link.events[k] for k in ("disconnects", "reopens", "open_failures", "tx_dropped", "tx_errors")},
                )
                if not self.link.is_open:
                    level, msg = diag.ERROR, f"port {self.link.port} not open (reconnecting)"
            elif self._i2c_next_init >= 0:
                level, msg = diag.ERROR, "I2C devices not initialised (retrying)"
            if "parse_errors" in self.events.last_reason:
                link_vals["last_parse_error"] = self.events.last_reason["parse_errors"]
            fs_vals = {
                "state": wd.state,
                "latched": wd.latched,
                "trips": wd.trips,
                "missed_samples": wd.missed,
                "timeout_samples": wd.timeout_samples,
                "ignored_while_latched": wd.ignored_while_latched,
                "bad_commands": ev.get("bad_commands", 0),
                "clamped_commands": ev.get("clamped_commands", 0),
                "frames_sent": self.frames_sent,
                "failsafe_frames": self.failsafe_frames,
                "esc_state": self.esc.state,
                "esc_throttle": self.esc.throttle,
            }
            if "bad_commands" in self.events.last_reason:
                fs_vals["last_bad_command"] = self.events.last_reason["bad_commands"]
            fs_level = diag.WARN if wd.latched else diag.OK
            fs_msg = {
                "tripped": "FAIL-SAFE latched: call ~/clear_failsafe",
                "cleared": "cleared, waiting for a fresh command",
                "waiting": "waiting for the first command",
                "active": "commands flowing",
            }[wd.state]
        name = self.get_name()
        hw = self.link.port if self.link is not None else f"i2c-{self.p['i2c.bus']}"
        self.pub_diag.publish(
            diag.array(
                self.get_clock().now().nanoseconds,
                [
                    diag.status(f"{name}: link", hw, level, msg, link_vals),
                    diag.status(f"{name}: fail-safe", hw, fs_level, fs_msg, fs_vals),
                    diag.status(f"{name}: timing", hw, diag.OK, "tables 4.1/4.2, N1/N2/N3", t),
                ],
            )
        )

    # --- shutdown ----------------------------------------------------------------------------
    def shutdown_failsafe(self) -> None:
        """Stop reading, send the fail-safe frame, close the device (SIGINT / SIGTERM / exit)."""
        self._running = False
        if self.link is not None and self.reader.is_alive():
            self.reader.join(timeout=1.0)
        with self.lock:
            self.esc.update(0.0, False)
            self._send(self.mapper.neutral())
        if self.link is not None:
            self.link.close()
        if self.i2c is not None:
            self.i2c.close()


def _failsafe_on_exit(node: InterfaceNode) -> None:
    node.shutdown_failsafe()
    print("interface_node: fail-safe sent, device closed", flush=True)


def main(args: list[str] | None = None) -> None:
    """Entry point: spin; on SIGINT/SIGTERM send the fail-safe before closing the device."""
    rc = executor.run(InterfaceNode, "interface_node", args, finalize=_failsafe_on_exit)
    if rc:
        raise SystemExit(rc)


if __name__ == "__main__":
    main()
