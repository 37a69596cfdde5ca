"""plant_node: the helicopter-on-gimbal plant, simulated SEN-10724 and the sim-time /clock.

Thin ROS shell around :class:`heli_model_sim.model.HeliModel` and
:class:`heli_model_sim.sensor.SimulatedSen10724` (docs/INTERFACES.md, DESIGN.md Time).

Per sample k (stamp t_k = k * sample_period, sim time starts at 0) it publishes, in this
order: imu/mag, imu/data_raw (same stamp: the loop starts on these), /clock = t_k,
ground_truth, ground_truth/rates, rotor_state. Pacing:

- lockstep: the step k -> k+1 is done inside the actuator_cmd callback as soon as a
  command stamped t_k arrives (event-driven). A one-shot wall-clock (steady) timer of
  ``lockstep_timeout`` s counts a miss and steps with the last good command.
- realtime: a steady timer steps every sample_period / real_time_factor wall s with the
  latest good command.

The node's own clock is never sim time: it is the clock owner.

/clock: every sample in realtime pacing; in lockstep on every ``lockstep_clock_every``-th
sample (and the last one before ``end_time``). In lockstep the loop is timed by the
samples' stamps and nothing can go stale (the plant waits), so /clock only has to tick
timers and diagnostics; every /clock message costs a DDS delivery to each sim-time node
and the recorder, which is what limits a lockstep run's speed. Values are exact t_k.
"""

from __future__ import annotations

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

from heli_model_sim.model import MAX_DT, HeliModel
from heli_model_sim.model_params import load_model_params
from heli_model_sim.sensor import SimulatedSen10724, load_sensor_config, si_covariances
from heli_msgs_py import cdr, convert, diagnostics, executor, frames, topics
from heli_msgs_py.channels import ROTOR_STATE_NAMES
from heli_msgs_py.params import Param, declare, in_range, length, nonneg, one_of, positive
from heli_msgs_py.qos import PUBLISHER_QOS, RELIABLE_SUB_QOS
from heli_msgs_py.sen10724 import Sen10724Calibration
from heli_msgs_py.timeutil import NS_PER_S

HOVER = 0.018315  # thesis 4.5.2


def _seed_ok(v: Any) -> str | None:
    return None if isinstance(v, int) and v >= 0 else f"must be an integer >= 0, got {v!r}"


MAX_CATCH_UP = 25  # samples (0.5 s at 50 Hz) a late real-time tick may publish at once

SPECS = [
    Param("pacing", "lockstep", "lockstep | realtime", one_of("lockstep", "realtime")),
    Param("real_time_factor", 1.0, "realtime pacing: sim s per wall s", in_range(1e-3, 1000.0)),
    Param("lockstep_timeout", 0.5, "wall s to wait for the command answering a sample (then a miss)", in_range(1e-3, 60.0)),
    Param("initial_rpy", [0.0, 0.0, 0.0], "rad, FLU ZYX initial attitude", length(3)),
    Param("hold_s", 0.0, "sim s the gimbal is held still at the initial attitude after start / reset", nonneg),
    Param("noise_enabled", True, "sensor noise and gyro bias drift on"),
    Param("seed", 0, "RNG seed of the simulated SEN-10724", _seed_ok),
    Param("model_file", "", "model parameter YAML ('' = share/heli_model_sim/config/belt_cpx.yaml)", read_only=True),
    Param("sensor_file", "", "simulated board YAML ('' = share/heli_model_sim/config/sen10724_sim.yaml)", read_only=True),
    Param("calibration_file", "", "calibration YAML for raw->SI ('' = the board truth)", read_only=True),
    Param("rotors_on", True, "main + tail rotor spinning"),
    Param("dt", MAX_DT, "s, internal RK4 step", in_range(1e-5, MAX_DT), read_only=True),
    Param("sample_period", 0.02, "s, sensor/command period", in_range(1e-3, 1.0), read_only=True),
    Param("initial_command", [HOVER, 0.0, 0.0, 0.0], "U_col, U_lat, U_lon, U_ped until the first good command", length(4)),
    Param("diagnostics_period", 1.0, "wall s between /diagnostics messages", positive, read_only=True),
    Param("start_subscribers", 0, "wait until imu/data_raw has this many matched readers and actuator_cmd a writer "
          "before sample 0 (0 = start at once)", lambda v: None if int(v) >= 0 else "must be >= 0", read_only=True),
    Param("end_time", 0.0, "sim s at which the plant stops advancing (scenario end; 0 = run forever)", nonneg),
    Param("lockstep_clock_every", 1, "lockstep: publish /clock on every n-th sample (1 = every sample)",
          lambda v: None if isinstance(v, int) and 1 <= v <= 50 else "must be an integer in [1, 50]"),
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
        self.model = HeliModel(load_model_params(v["model_file"] or None), dt=v["dt"], rotors_on=v["rotors_on"])
        board, noise = load_sensor_config(v["sensor_file"] or None)
        self.sensor = SimulatedSen10724(board, noise, seed=v["seed"], noise_enabled=v["noise_enabled"])
        self.cal = Sen10724Calibration.load_yaml(v["calibration_file"]) if v["calibration_file"] else board
        self.gyro_cov, self.accel_cov, self.mag_cov = si_covariances(noise, self.cal)
        self.period_ns = round(v["sample_period"] * NS_PER_S)
        self.period_s = self.period_ns / NS_PER_S
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)

        self.events = diagnostics.EventCounter()
        self.k = 0  # index of the last published sample
        self.u = np.array(v["initial_command"], dtype=float)
        self._reset_state()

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

        self._make_messages()
        self.pace_timer: Any = None
        self.started = False
        self._diag_wall = time.monotonic()
        self._diag_samples = 0
        self._diag_sim = 0.0
        self._diag_prev: dict[str, int] = {}
        self.create_timer(v["diagnostics_period"], self._publish_diagnostics, clock=self.steady)
        self.get_logger().info(
            f"plant up: pacing={v['pacing']} rtf={v['real_time_factor']} timeout={v['lockstep_timeout']} s, "
            f"dt={v['dt']} s, sample={self.period_s} s, hold={v['hold_s']} s, rotors_on={v['rotors_on']}"
        )
        if v["start_subscribers"] > 0:
            # sample 0 only once the estimator (and recorder) will receive it and the controller
            # can answer: no sample is lost to DDS discovery, in either pacing mode
            self.start_timer = self.create_timer(0.01, self._start_when_matched, clock=self.steady)
        else:
            self._start()

    def _start_when_matched(self) -> None:
        if self.pub_imu.get_subscription_count() >= self.values["start_subscribers"] and self.sub_cmd.get_publisher_count() >= 1:
            self.destroy_timer(self.start_timer)
            self._start()

    def _start(self) -> None:
        self.started = True
        self._make_pace_timer()
        self._publish_sample()

    # --- state -----------------------------------------------------------------
    def _reset_state(self) -> None:
        v = self.values
        self.model.reset(rpy=v["initial_rpy"], time=self.k * self.period_s)
        self.sensor.reset()
        self.hold_until = self.model.time + v["hold_s"]
        self.model.held = v["hold_s"] > 0.0
        self.model.rotors_on = v["rotors_on"]
        self.u = np.array(v["initial_command"], dtype=float)

    def _on_reset(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        self._reset_state()
        self.events.count("resets")
        res.success = True
        res.message = f"reset to initial_rpy={list(self.values['initial_rpy'])} at sim t={self.model.time:.3f} s (time keeps running)"
        self.get_logger().info(res.message)
        return res

    def _on_params(self, changed: dict[str, Any]) -> None:
        if "noise_enabled" in changed:
            self.sensor.noise_enabled = bool(changed["noise_enabled"])
        if "seed" in changed:
            self.sensor.seed = int(changed["seed"])
            self.sensor.reset()
        if "rotors_on" in changed:
            self.model.rotors_on = bool(changed["rotors_on"])
        if {"pacing", "real_time_factor", "lockstep_timeout"} & set(changed) and self.started:
            self._make_pace_timer(dict(self.values, **changed))

    def _make_pace_timer(self, v: dict[str, Any] | None = None) -> None:
        v = v or self.values
        if self.pace_timer is not None:
            self.destroy_timer(self.pace_timer)
        if v["pacing"] == "realtime":
            # the schedule is anchored at this moment and sample k is due at k * period / rtf
            self.rt_anchor = (time.monotonic(), self.k)
            self.pace_timer = self.create_timer(self.period_s / v["real_time_factor"], self._on_realtime_tick, clock=self.steady)
        else:
            self.pace_timer = self.create_timer(v["lockstep_timeout"], self._on_timeout, clock=self.steady)

    # --- pacing ----------------------------------------------------------------
    def _on_command(self, data: bytes) -> None:
        try:
            stamp_ns, u = cdr.command_to_numpy(data)
        except ValueError as e:  # convert.CommandError (bad channels / values) or cdr.CdrError
            self.events.count("rejected_commands", str(e))
            self.get_logger().warning(f"rejected actuator_cmd: {e}", throttle_duration_sec=1.0)
            return
        self.u = u
        self.events.count("commands")
        awaited = self.k * self.period_ns
        if self.values["pacing"] != "lockstep":
            return
        if stamp_ns == awaited:
            self.events.count("answered")
            self._advance()
        elif stamp_ns < awaited:
            self.events.count("late_commands", f"stamp {stamp_ns} ns < awaited {awaited} ns")
        else:
            self.events.count("stamp_mismatch", f"stamp {stamp_ns} ns > awaited {awaited} ns")

    def _on_timeout(self) -> None:
        if self.events["ended"]:
            return  # nothing is awaited after the scenario's end
        self.events.count("misses", f"no command stamped {self.k * self.period_ns} ns within {self.values['lockstep_timeout']} s")
        self._advance()

    def _on_realtime_tick(self) -> None:
        """Advance to the sample due now. A late tick (the OS woke us late; rcl then skips
        periods) publishes the samples it owes at once, so sim time stays locked to wall
        time x real_time_factor; more than MAX_CATCH_UP owed re-anchors the schedule instead."""
        t0, k0 = self.rt_anchor
        due = k0 + int((time.monotonic() - t0) * self.values["real_time_factor"] / self.period_s + 0.5)
        owed = due - self.k
        if owed > MAX_CATCH_UP:
            self.events.count("realtime_overruns", f"{owed} samples late: schedule re-anchored")
            self.rt_anchor = (time.monotonic(), self.k + 1)
            owed = 1
        for _ in range(owed):
            self._advance()

    def _advance(self) -> None:
        m = self.model
        end = self.values["end_time"]
        if end > 0.0 and m.time >= end - 1e-9:
            if not self.events["ended"]:
                self.events.count("ended", f"scenario end_time {end} s reached: sim time stopped")
                self.get_logger().info(f"end_time {end} s reached: sim time stopped, waiting to be stopped")
            return
        m.held = m.time < self.hold_until - 1e-9
        m.step(self.u, self.period_s)
        self.k += 1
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
        stamp_ns = self.k * self.period_ns
        rates = m.rates
        raw = self.sensor.sample(self.period_s, rates, m.specific_force, m.magnetic_field)
        gyro, accel, mag = self.cal.raw_to_si(raw)
        self.pub_mag.publish(self.t_mag.message(stamp_ns, magnetic_field=mag.tolist()))
        self.pub_imu.publish(self.t_imu.message(stamp_ns, angular_velocity=gyro.tolist(), linear_acceleration=accel.tolist()))
        # clock, ground truth and rotor state after the sensor sample: the loop is already
        # running downstream (the sample's stamp, not /clock, times the estimator and controller)
        if self._clock_due():
            self.pub_clock.publish(self.t_clock.message(stamp_ns))
        self.pub_gt.publish(self.t_gt.message(stamp_ns, quaternion=cdr.xyzw(m.quaternion)))
        self.pub_gt_rates.publish(self.t_rates.message(stamp_ns, vector=np.asarray(rates, dtype=float).tolist()))
        rs = m.rotor_state
        self.pub_rotor.publish(self.t_rotor.message(stamp_ns, position=[float(rs[n]) for n in ROTOR_STATE_NAMES]))
        self.events.count("samples")
        if self.values["pacing"] == "lockstep" and self.pace_timer is not None:
            self.pace_timer.reset()  # one-shot timeout restarts at every published sample

    def _clock_due(self) -> bool:
        """/clock for sample k? (module docstring: every n-th in lockstep, and the last)."""
        v = self.values
        n = v["lockstep_clock_every"]
        if n <= 1 or v["pacing"] != "lockstep" or self.k % n == 0:
            return True
        end = v["end_time"]
        return end > 0.0 and self.model.time >= end - 1e-9

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        wall = max(now - self._diag_wall, 1e-9)
        n = self.events["samples"] - self._diag_samples
        sim = self.model.time - self._diag_sim
        self._diag_wall, self._diag_samples, self._diag_sim = now, self.events["samples"], self.model.time
        new = {k: self.events[k] - self._diag_prev.get(k, 0) for k in ("misses", "rejected_commands", "late_commands", "stamp_mismatch")}
        self._diag_prev = {k: self.events[k] for k in new}
        problems = [f"{v} {k}" for k, v in new.items() if v]
        level = diagnostics.WARN if problems else diagnostics.OK
        message = ("last period: " + ", ".join(problems)) if problems else "running"
        values: dict[str, object] = {
            "pacing": self.values["pacing"],
            "sim_time": self.model.time,
            "samples": self.events["samples"],
            "answered": self.events["answered"],
            "misses": self.events["misses"],
            "commands": self.events["commands"],
            "rejected_commands": self.events["rejected_commands"],
            "late_commands": self.events["late_commands"],
            "stamp_mismatch": self.events["stamp_mismatch"],
            "resets": self.events["resets"],
            "sample_rate_hz": n / wall,
            "real_time_factor_measured": sim / wall,
            "holding": self.model.time < self.hold_until - 1e-9,
            "last_command": [round(float(x), 6) for x in self.u],
        }
        for k, reason in self.events.last_reason.items():
            values[f"last_{k}_reason"] = reason
        st = diagnostics.status(f"{self.get_name()}: plant", "heli_model_sim/plant_node", level, message, values)
        self.pub_diag.publish(diagnostics.array(self.k * self.period_ns, [st]))


def main(args: list[str] | None = None) -> None:
    """Entry point: spin until SIGINT / shutdown; exit 2 on bad parameters or files."""
    rc = executor.run(PlantNode, "plant_node", args)
    if rc:
        raise SystemExit(rc)


if __name__ == "__main__":
    main()

