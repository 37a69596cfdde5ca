"""plant_node: the helicopter-on-gimbal plant, simulated SEN-10724 and the sim-time /clock.

Thin ROS shell around :class:`heli_model_sim.plant.PlantCore` (HeliModel + actuator
saturation + the non-finite guard) and :class:`heli_msgs_py.sen10724_sim.SimulatedSen10724`
(docs/INTERFACES.md, DESIGN.md Time and "Health, stamps and fail-safe").

Per sample k (stamp t_k = k * sample_period, sim time starts at 0) it publishes, in this
order: imu/mag, imu/data_raw (same stamp: the loop starts on these), /clock = t_k,
ground_truth, ground_truth/rates, rotor_state (sample 0: /clock = 0 first). Pacing:

- lockstep: the step k -> k+1 is done inside the actuator_cmd callback as soon as a
  command stamped t_k arrives (event-driven). ``lockstep_timeout`` wall (steady) s after a
  sample without its command, a timer counts a miss and steps with the last good command
  (the deadline is kept per sample as a time; the timer is not reset per sample: an rcl timer
  reset wakes the node's wait once more, a whole wake-up per sample in a lockstep run). After
  ``stall_misses`` consecutive misses the commands count as stopped: level ERROR, and the
  plant no longer crawls at one sample per timeout but waits only one sample period per
  sample (real-time pace) until a command answers its sample again, which resumes lockstep.
- realtime: a steady timer steps every sample_period / real_time_factor wall s with the
  latest good command; ``stall_misses`` samples without any command -> ERROR. A tick late by
  up to ``realtime_max_catch_up`` samples catches up at once; a longer lag (the plant itself was
  not run) slips sim time instead (heli_model_sim.plant.RealtimeSchedule; counted, WARN).

Commands are saturated at the actuators' physical limits (heli_msgs_py.actuator_limits,
the same file interface_node uses) and counted. Restart and ``~/reset`` put sim time back
to 0: sample 0 (and /clock = 0) is published again, so every sim-time node sees the jump.

The node's own clock is never sim time: it is the clock owner.

/clock: every sample in realtime pacing; in lockstep on every ``lockstep_clock_every``-th
sample (and the last one before ``end_time``). In lockstep the loop is timed by the
samples' stamps and nothing can go stale (the plant waits), so /clock only has to tick
timers and diagnostics; every /clock message costs a DDS delivery to each sim-time node
and the recorder, which is what limits a lockstep run's speed. Values are exact t_k.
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
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState, MagneticField
from std_srvs.srv import Trigger

from heli_model_sim import zdown
from heli_model_sim.model import MAX_DT, HeliModel
from heli_model_sim.model_params import default_sensor_file, load_model_params
from heli_model_sim.plant import DEFAULT_MAX_CATCH_UP, PlantCore, RealtimeSchedule
from heli_msgs_py import actuator_limits, cdr, convert, diagnostics, executor, frames, topics
from heli_msgs_py.channels import ACTUATOR_CHANNELS, ROTOR_STATE_NAMES
from heli_msgs_py.joint_reader import SimulatedJoints, simulated_specs
from heli_msgs_py.params import Param, declare, in_range, length, one_of, text
from heli_msgs_py.qos import PUBLISHER_QOS, RELIABLE_SUB_QOS
from heli_msgs_py.sen10724 import Sen10724Calibration
from heli_msgs_py.sen10724_sim import SimulatedSen10724, load_sensor_config, si_covariances
from heli_msgs_py.timeutil import NS_PER_S

HOVER = load_model_params().hover_collective  # U_col of the default model (belt_cpx.yaml, thesis 4.5.2)
LIMITS = actuator_limits.load()  # the default limits (initial_command's published range); the node loads its file
_U_LO, _U_HI = min(LIMITS.lo), max(LIMITS.hi)
_PATH = text(max_len=4096, allow_empty=True)
_RESET_NOTE = " (applies at start and at the next ~/reset)"

SPECS = [
    Param("pacing", "lockstep", "lockstep | realtime (set at start-up: launch_rig starts the graph for one)",
          one_of("lockstep", "realtime"), read_only=True),
    Param("real_time_factor", 1.0, "realtime pacing: sim s per wall s", in_range(1e-3, 1000.0)),
    Param("realtime_max_catch_up", DEFAULT_MAX_CATCH_UP, "realtime pacing: samples (of sim time, whatever the "
          "real_time_factor: at 4, 2 samples are 10 wall ms) a late tick publishes at once; a longer lag (the plant process "
          "did not run) slips sim time instead of stepping the stall with one held command (counted realtime_slips, WARN). "
          "In samples because a catch-up puts /clock that far ahead of the estimator's answers and the controller's stale "
          "check is in samples of sim time (stale_samples, 3): keep it below that", in_range(1, 1000)),
    Param("lockstep_timeout", 0.5, "wall s to wait for the command answering a sample (then a miss)", in_range(1e-3, 60.0)),
    Param("stall_misses", 25, "consecutive misses (lockstep) or samples without a command (realtime) after which the "
          "commands count as stopped: ERROR, and lockstep waits one sample period instead of lockstep_timeout",
          in_range(1, 100000)),
    Param("initial_rpy", [0.0, 0.0, 0.0], "rad, FLU ZYX initial attitude" + _RESET_NOTE, length(3, in_range(-2 * math.pi, 2 * math.pi))),
    Param("hold_s", 0.0, "sim s the gimbal is held still at the initial attitude after start / reset" + _RESET_NOTE,
          in_range(0.0, 3600.0)),
    Param("noise_enabled", True, "sensor noise and gyro bias drift on"),
    Param("seed", 0, "RNG seed of the simulated SEN-10724 (a change restarts the noise sequence)", in_range(0, 2**31 - 1)),
    Param("model_file", "", "model parameter YAML ('' = share/heli_model_sim/config/belt_cpx.yaml)", _PATH, read_only=True),
    Param("sensor_file", "", "simulated board YAML ('' = share/heli_model_sim/config/sen10724_sim.yaml)", _PATH, read_only=True),
    Param("calibration_file", "", "calibration YAML for raw->SI ('' = the board truth)", _PATH, read_only=True),
    Param("actuator_limits_file", "", "actuator limits YAML ('' = share/heli_msgs_py/config/actuator_limits.yaml, "
          "the file interface_node uses)", _PATH, read_only=True),
    Param("rotors_on", True, "main + tail rotor spinning"),
    Param("dt", MAX_DT, "s, internal RK4 step", in_range(1e-5, MAX_DT), read_only=True),
    Param("sample_period", 0.02, "s, sensor/command period", in_range(1e-3, 1.0), read_only=True),
    Param("initial_command", [HOVER, 0.0, 0.0, 0.0], "U_col, U_lat, U_lon, U_ped until the first good command, saturated at "
          "the actuator limits" + _RESET_NOTE, length(4, in_range(_U_LO, _U_HI))),
    Param("diagnostics_period", 1.0, "wall s between /diagnostics messages", in_range(0.05, 60.0)),
    Param("start_subscribers", 0, "wait until imu/data_raw has this many matched readers and actuator_cmd a writer "
          "before sample 0 (0 = start at once)", in_range(0, 100), read_only=True),
    Param("start_clock_subscribers", 0, "also wait until /clock has this many matched readers before sample 0 (a restart "
          "under running sim-time nodes: they see /clock = 0 and the jump back before the data)", in_range(0, 100),
          read_only=True),
    Param("start_joint_subscribers", 0, "with joint_fields > 0, also wait until joint_states has this many matched readers "
          "before sample 0 (launch_rig: the recorder, and cekf with the joint aiding on: the bag has the pots from sample 0)",
          in_range(0, 100), read_only=True),
    Param("end_time", 0.0, "sim s at which the plant stops advancing (scenario end; 0 = run forever)", in_range(0.0, 1.0e6)),
    Param("lockstep_clock_every", 1, "lockstep: publish /clock on every n-th sample (1 = every sample)", in_range(1, 50)),
    *simulated_specs(),  # the gimbal pots (issue 23): joint_fields, pot_errors, pot_dropout, joints.*
]


def _cross_check(v: dict[str, Any]) -> str | None:
    n = v["sample_period"] / v["dt"]
    if abs(n - round(n)) > 1e-6:
        return f"sample_period ({v['sample_period']}) must be a multiple of dt ({v['dt']})"
    return None


class PlantNode(Node):
    """ROS wiring of the plant; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(topics.PLANT_NODE, namespace=topics.NAMESPACE)
        self.values = declare(self, SPECS, on_change=self._on_params, cross_check=_cross_check)
        v = self.values
        self.limits = actuator_limits.load(v["actuator_limits_file"] or None)
        model = HeliModel(load_model_params(v["model_file"] or None), dt=v["dt"], rotors_on=v["rotors_on"])
        self.period_ns = round(v["sample_period"] * NS_PER_S)
        self.period_s = self.period_ns / NS_PER_S
        self.core = PlantCore(model, self.limits, self.period_s, v["initial_rpy"], v["hold_s"], v["initial_command"])
        self.model = model
        board, noise = load_sensor_config(v["sensor_file"] or default_sensor_file())
        self.sensor = SimulatedSen10724(board, noise, seed=v["seed"], noise_enabled=v["noise_enabled"],
                                        imu_position=zdown.vec(model.params.imu_position))  # rotor vibration: sen10724_sim.yaml
        self.cal = Sen10724Calibration.load_yaml(v["calibration_file"]) if v["calibration_file"] else board
        self.gyro_cov, self.accel_cov, self.mag_cov = si_covariances(noise, self.cal)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)

        self.events = diagnostics.EventCounter()
        self.ended = False  # end_time reached: sim time stopped
        self.stalled = False  # commands stopped answering (stall_misses)
        self.consecutive_misses = 0  # lockstep: samples in a row that timed out
        self.since_command = 0  # samples published since the last good command
        # realtime pacing; its slip counters are the plant's (they run on across re-pacing and resets)
        self.schedule = RealtimeSchedule(self.period_s, v["real_time_factor"], v["realtime_max_catch_up"])

        self.pub_clock = self.create_publisher(ClockMsg, topics.CLOCK, PUBLISHER_QOS)
        self.pub_imu = self.create_publisher(Imu, topics.IMU_RAW, PUBLISHER_QOS)
        self.pub_mag = self.create_publisher(MagneticField, topics.MAG, PUBLISHER_QOS)
        self.pub_gt = self.create_publisher(QuaternionStamped, topics.GROUND_TRUTH, PUBLISHER_QOS)
        self.pub_gt_rates = self.create_publisher(Vector3Stamped, topics.GROUND_TRUTH_RATES, PUBLISHER_QOS)
        self.pub_rotor = self.create_publisher(JointState, topics.ROTOR_STATE, PUBLISHER_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, PUBLISHER_QOS)
        # serialized in and out (heli_msgs_py.cdr): the lockstep loop's per-message cost
        self.sub_cmd = self.create_subscription(JointState, topics.ACTUATOR_CMD, self._on_command, RELIABLE_SUB_QOS, raw=True)
        self.create_service(Trigger, topics.RESET, self._on_reset)
        self.joints = SimulatedJoints(v, v["seed"], v["noise_enabled"], self.period_s) if v["joint_fields"] else None
        self.pub_joints = self.create_publisher(JointState, topics.JOINT_STATES, PUBLISHER_QOS) if self.joints else None

        self._make_messages()
        self.pace_timer: Any = None
        self._pace_ns = 0  # lockstep: the timeout (ns) the pace timer's period stands for
        self._sample_wall_ns = time.monotonic_ns()  # steady time of the last published sample (lockstep deadline)
        self.started = False
        self._diag_wall = time.monotonic()
        self._diag_samples = 0
        self._diag_sim = 0.0
        self._diag_prev: dict[str, int] = {}
        self.diag_timer = self.create_timer(v["diagnostics_period"], self._publish_diagnostics, clock=self.steady)
        lim = ", ".join(f"U_{c} [{lo:g}, {hi:g}]" for c, (lo, hi) in self.limits.as_dict().items())
        self.get_logger().info(
            f"plant up: pacing={v['pacing']} rtf={v['real_time_factor']} timeout={v['lockstep_timeout']} s, "
            f"dt={v['dt']} s, sample={self.period_s} s, hold={v['hold_s']} s, rotors_on={v['rotors_on']}, limits {lim}"
        )
        if v["start_subscribers"] > 0 or v["start_clock_subscribers"] > 0 or (self.pub_joints and v["start_joint_subscribers"] > 0):
            # sample 0 only once the estimator (and recorder) will receive it and the controller
            # can answer: no sample is lost to DDS discovery, in either pacing mode
            self.start_timer = self.create_timer(0.01, self._start_when_matched, clock=self.steady)
        else:
            self._start()

    def _start_when_matched(self) -> None:
        v = self.values
        if (self.pub_imu.get_subscription_count() >= v["start_subscribers"] and self.sub_cmd.get_publisher_count() >= 1
                and self.pub_clock.get_subscription_count() >= v["start_clock_subscribers"]
                and (self.pub_joints is None or self.pub_joints.get_subscription_count() >= v["start_joint_subscribers"])):
            self.destroy_timer(self.start_timer)
            self._start()

    def _start(self) -> None:
        self.started = True
        self._make_pace_timer()
        self._publish_sample()

    # --- state -----------------------------------------------------------------
    def _on_reset(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        """Sim time back to 0: like a plant restart, without losing the DDS connections."""
        v = self.values
        c = self.core
        c.initial_rpy, c.hold_s = tuple(v["initial_rpy"]), float(v["hold_s"])
        c.initial_command = tuple(v["initial_command"])
        c.reset()
        self.sensor.reset()
        if self.joints is not None:
            self.joints.reset()
        self.model.rotors_on = v["rotors_on"]
        self.ended = False
        self._set_stalled(False)
        self.consecutive_misses = self.since_command = 0
        self.events.count("resets")
        res.success = True
        res.message = f"reset to initial_rpy={list(v['initial_rpy'])}: sim time back to 0 (sample 0 published again)"
        self.get_logger().info(res.message)
        if self.started:
            self._make_pace_timer()
            self._publish_sample()
        return res

    def _on_params(self, changed: dict[str, Any]) -> None:
        if "noise_enabled" in changed:
            self.sensor.noise_enabled = bool(changed["noise_enabled"])
        if "seed" in changed:
            self.sensor.seed = int(changed["seed"])
            self.sensor.reset()
        if "rotors_on" in changed:
            self.model.rotors_on = bool(changed["rotors_on"])
        if "diagnostics_period" in changed:
            self.destroy_timer(self.diag_timer)
            self.diag_timer = self.create_timer(changed["diagnostics_period"], self._publish_diagnostics, clock=self.steady)
        if "stall_misses" in changed:
            n = self.consecutive_misses if self.values["pacing"] == "lockstep" else self.since_command
            self._set_stalled(n >= changed["stall_misses"])
        if {"real_time_factor", "lockstep_timeout", "realtime_max_catch_up"} & set(changed) and self.started:
            self._make_pace_timer()
        if "end_time" in changed and self.ended and not self._at_end():
            # a later (or no) end: sim time runs on from the last sample, on a fresh schedule
            self.ended = False
            self.get_logger().info(f"end_time {changed['end_time']} s: sim time runs on from {self.model.time:.3f} s")
            self._make_pace_timer()
            self._advance()

    def _make_pace_timer(self) -> None:
        v = self.values
        if self.pace_timer is not None:
            self.destroy_timer(self.pace_timer)
        if v["pacing"] == "realtime":
            # the schedule is anchored at this moment and sample k is due at k * period / rtf
            self.schedule.retime(v["real_time_factor"], v["realtime_max_catch_up"])
            self.schedule.start(time.monotonic(), self.core.k)
            self.pace_timer = self.create_timer(self.period_s / v["real_time_factor"], self._on_realtime_tick, clock=self.steady)
        else:
            # stalled: no crawl at one sample per timeout, one sample period per sample instead
            wait = min(v["lockstep_timeout"], self.period_s) if self.stalled else v["lockstep_timeout"]
            self._pace_ns = round(wait * NS_PER_S)
            self._sample_wall_ns = time.monotonic_ns()
            self.pace_timer = self.create_timer(wait, self._on_pace_timer, clock=self.steady)

    def _set_stalled(self, stalled: bool) -> None:
        if stalled == self.stalled:
            return
        self.stalled = stalled
        if stalled:
            n, t = self.values["stall_misses"], self.model.time
            self.events.count("stalls", f"no command answered {n} samples in a row (sim t={t:.2f} s)")
            self.get_logger().error(f"commands stopped answering: {self.events.last_reason['stalls']}")
        else:
            self.events.count("recoveries")
            self.get_logger().info(f"commands answer again at sim t={self.model.time:.2f} s")
        if self.started and self.values["pacing"] == "lockstep":
            self._make_pace_timer()

    # --- pacing ----------------------------------------------------------------
    def _on_command(self, data: bytes) -> None:
        try:
            stamp_ns, u = cdr.command_to_numpy(data)
            self.core.set_command(u)
        except ValueError as e:  # convert.CommandError (bad channels / values) or cdr.CdrError
            self.events.count("rejected_commands", str(e))
            self.get_logger().warning(f"rejected actuator_cmd: {e}", throttle_duration_sec=1.0)
            return
        self.events.count("commands")
        self.since_command = 0
        awaited = self.core.k * self.period_ns
        if self.values["pacing"] != "lockstep":
            self._set_stalled(False)
            return
        if stamp_ns == awaited:
            self.events.count("answered")
            self.consecutive_misses = 0
            self._set_stalled(False)
            self._advance()
        elif stamp_ns < awaited:
            self.events.count("late_commands", f"stamp {stamp_ns} ns < awaited {awaited} ns")
        else:
            self.events.count("stamp_mismatch", f"stamp {stamp_ns} ns > awaited {awaited} ns")

    def _on_pace_timer(self) -> None:
        """Lockstep: the timer fires at most one timeout after the last sample; a sample published
        since moved the deadline, so the timer is set for what is left of it (one timer call per
        timeout of wall time while commands answer, not a reset per sample)."""
        t = self.pace_timer
        left = self._sample_wall_ns + self._pace_ns - time.monotonic_ns()
        if left > 0 and not self.ended:
            t.timer_period_ns = left
            t.reset()
            return
        if t.timer_period_ns != self._pace_ns:
            t.timer_period_ns = self._pace_ns
        self._on_timeout()
        if self.pace_timer is t:  # (a stall or a recovery made a new timer: that one starts afresh)
            t.reset()  # the next deadline: one timeout after the sample the miss published

    def _on_timeout(self) -> None:
        if self.ended:
            return  # nothing is awaited after the scenario's end
        self.events.count("misses", f"no command stamped {self.core.k * self.period_ns} ns within {self.values['lockstep_timeout']} s")
        self.consecutive_misses += 1
        if self.consecutive_misses >= self.values["stall_misses"]:
            self._set_stalled(True)
        self._advance()

    def _on_realtime_tick(self) -> None:
        """Advance to the sample due now: a tick late by up to ``realtime_max_catch_up`` samples
        (the OS woke us late; rcl then skips periods) publishes them at once, so sim time stays
        locked to wall time x real_time_factor; a longer lag slips sim time (RealtimeSchedule)."""
        sched = self.schedule
        slips = sched.slips
        owed = sched.owed(time.monotonic(), self.core.k)
        if sched.slips != slips:
            self.get_logger().warning(f"sim t={self.model.time:.2f} s: {sched.last_slip}", throttle_duration_sec=1.0)
            # the timer's phase to the new anchor (as at its creation): off by half a period, the ticks'
            # rounding would alternate 0 and 2 samples, each second command then late for its sample
            self.pace_timer.reset()
        for _ in range(owed):
            self._advance()
        if self.since_command >= self.values["stall_misses"]:
            self._set_stalled(True)

    def _at_end(self) -> bool:
        end = self.values["end_time"]
        return end > 0.0 and self.model.time >= end - 1e-9

    def _advance(self) -> None:
        end = self.values["end_time"]
        if self._at_end():
            if not self.ended:
                self.ended = True
                self.events.count("ended", f"scenario end_time {end} s reached: sim time stopped")
                self.get_logger().info(f"end_time {end} s reached: sim time stopped, waiting to be stopped")
            return
        if not self.core.advance():
            self.get_logger().error(
                f"non-finite model state: model reset to the initial attitude at sim t={self.model.time:.3f} s "
                f"({self.core.last_reason.get('nonfinite_resets', '')})", throttle_duration_sec=1.0)
        self.since_command += 1
        self._publish_sample()

    # --- output ----------------------------------------------------------------
    def _make_messages(self) -> None:
        """Serialized message templates (heli_msgs_py.cdr) built once from the contract
        helpers; per sample only stamps and values are written into them."""
        z3 = np.zeros(3)
        self.t_clock = cdr.clock_template()
        self.t_imu = cdr.imu_template_like(convert.imu_msg(0, z3, z3, frames.IMU_FRAME, self.gyro_cov, self.accel_cov))
        self.t_mag = cdr.mag_template_like(convert.mag_msg(0, z3, frames.IMU_FRAME, self.mag_cov))
        self.t_gt = cdr.quaternion_stamped_template(frames.REFERENCE_FRAME)
        self.t_rates = cdr.vector3_stamped_template(frames.BODY_FRAME)
        self.t_rotor = cdr.joint_state_template(ROTOR_STATE_NAMES)

    def _publish_sample(self) -> None:
        m = self.model
        k = self.core.k
        stamp_ns = k * self.period_ns
        rates = m.rates
        raw = self.sensor.sample(self.period_s, rates, m.specific_force, m.magnetic_field,
                                 rotor_speed=m.params.rotor_speed if m.rotors_on else 0.0)
        gyro, accel, mag = self.cal.raw_to_si(raw)
        if k == 0:  # (re)start: /clock = 0 first, so sim-time nodes see the jump back before data stamped 0
            self.pub_clock.publish(self.t_clock.message(0))
        if self.joints is not None:  # the pots read with this sample: raw counts -> calibration -> checks, as interface_node;
            # before the Imu sample: an aiding estimator takes them with it
            names, rad = self.joints.sample(m.time, m.rpy, gyro)
            msg = JointState(name=names, position=rad)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, NS_PER_S)
            self.pub_joints.publish(msg)
        self.pub_mag.publish(self.t_mag.message(stamp_ns, magnetic_field=mag.tolist()))
        self.pub_imu.publish(self.t_imu.message(stamp_ns, angular_velocity=gyro.tolist(), linear_acceleration=accel.tolist()))
        # clock, ground truth and rotor state after the sensor sample: the loop is already
        # running downstream (the sample's stamp, not /clock, times the estimator and controller)
        if k > 0 and self._clock_due():
            self.pub_clock.publish(self.t_clock.message(stamp_ns))
        self.pub_gt.publish(self.t_gt.message(stamp_ns, quaternion=cdr.xyzw(m.quaternion)))
        self.pub_gt_rates.publish(self.t_rates.message(stamp_ns, vector=np.asarray(rates, dtype=float).tolist()))
        rs = m.rotor_state
        self.pub_rotor.publish(self.t_rotor.message(stamp_ns, position=[float(rs[n]) for n in ROTOR_STATE_NAMES]))
        self.events.count("samples")
        self._sample_wall_ns = time.monotonic_ns()  # the lockstep deadline restarts at every published sample

    def _clock_due(self) -> bool:
        """/clock for sample k? (module docstring: every n-th in lockstep, and the last)."""
        v = self.values
        n = v["lockstep_clock_every"]
        if n <= 1 or v["pacing"] != "lockstep" or self.core.k % n == 0:
            return True
        return self._at_end()

    def _health(self, new: dict[str, int], n_samples: int) -> tuple[int, str]:
        """Level and message of the last diagnostics period (DESIGN.md: OK only while
        samples flow and commands answer)."""
        if not self.started:
            v = self.values
            joints = f", {v['start_joint_subscribers']} joint_states readers" if self.pub_joints and v["start_joint_subscribers"] else ""
            return diagnostics.WARN, (f"waiting for {v['start_subscribers']} imu/data_raw readers, {v['start_clock_subscribers']} "
                                      f"/clock readers{joints} and an actuator_cmd writer")
        if new["nonfinite_resets"]:
            why = self.core.last_reason["nonfinite_resets"]
            return diagnostics.ERROR, f"{new['nonfinite_resets']} non-finite model states: model reset ({why})"
        if self.stalled:
            what = "consecutive misses" if self.values["pacing"] == "lockstep" else "samples without a command"
            n = self.consecutive_misses if self.values["pacing"] == "lockstep" else self.since_command
            return diagnostics.ERROR, f"commands stopped answering: {n} {what}"
        if self.ended:
            return diagnostics.WARN, f"scenario ended at end_time {self.values['end_time']} s: sim time stopped, no samples"
        problems = [f"{v} {k}" for k, v in new.items() if v]
        if n_samples == 0:
            problems.insert(0, "no samples published")
        if problems:
            return diagnostics.WARN, "last period: " + ", ".join(problems)
        return diagnostics.OK, "running"

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        wall = max(now - self._diag_wall, 1e-9)
        n = self.events["samples"] - self._diag_samples
        sim = self.model.time - self._diag_sim
        self._diag_wall, self._diag_samples, self._diag_sim = now, self.events["samples"], self.model.time
        counts = {k: self.events[k] for k in ("misses", "rejected_commands", "late_commands", "stamp_mismatch")}
        counts["realtime_slips"] = self.schedule.slips
        counts.update({k: self.core.counts[k] for k in ("saturated_commands", "nonfinite_resets")})
        new = {k: c - self._diag_prev.get(k, 0) for k, c in counts.items()}
        self._diag_prev = counts
        level, message = self._health(new, n)
        values: dict[str, object] = {
            "pacing": self.values["pacing"],
            "sim_time": self.model.time,
            "samples": self.events["samples"],
            "answered": self.events["answered"],
            "misses": self.events["misses"],
            "consecutive_misses": self.consecutive_misses,
            "stalled": self.stalled,
            "stalls": self.events["stalls"],
            "recoveries": self.events["recoveries"],
            "commands": self.events["commands"],
            "rejected_commands": self.events["rejected_commands"],
            "late_commands": self.events["late_commands"],
            "stamp_mismatch": self.events["stamp_mismatch"],
            "realtime_slips": self.schedule.slips,
            "realtime_slipped_s": self.schedule.slipped_s,
            "saturated_commands": self.core.counts["saturated_commands"],
            **{f"saturated_{c}": self.core.counts[f"saturated_{c}"] for c in ACTUATOR_CHANNELS},
            "nonfinite_resets": self.core.counts["nonfinite_resets"],
            "resets": self.events["resets"],
            "sample_rate_hz": n / wall,
            "real_time_factor_measured": sim / wall,
            "holding": self.core.holding,
            "last_command": [round(float(x), 6) for x in self.core.u],
            "actuator_limits": {c: [lo, hi] for c, (lo, hi) in self.limits.as_dict().items()},
        }
        for k, reason in (self.events.last_reason | self.core.last_reason).items():
            values[f"last_{k}_reason"] = reason
        if self.schedule.last_slip:
            values["last_realtime_slips_reason"] = self.schedule.last_slip
        st = [diagnostics.status(f"{self.get_name()}: plant", "heli_model_sim/plant_node", level, message, values)]
        if self.joints is not None:
            j_level, j_msg, j_vals = self.joints.health()
            st.append(diagnostics.status(f"{self.get_name()}: joints", "heli_model_sim/plant_node", getattr(diagnostics, j_level),
                                         j_msg, j_vals))
        self.pub_diag.publish(diagnostics.array(self.core.k * self.period_ns, st))


def main(args: list[str] | None = None) -> None:
    """Entry point: spin until SIGINT / shutdown; exit 2 on bad parameters or files."""
    executor.run_or_exit(PlantNode, "plant_node", args)


if __name__ == "__main__":
    main()
