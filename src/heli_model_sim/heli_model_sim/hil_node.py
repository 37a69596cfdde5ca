"""hil_node: the rig's firmware in the loop: the plant and the ATmega2560 firmware (simavr) in
one process, the board's UART0 on a pty for interface_node (issue 22, DESIGN.md "The rig's
firmware").

Thin ROS shell around :class:`heli_model_sim.hil.HilCore` (plant core + AvrBoard). A stepping
thread runs the AVR in chunks of ``chunk_s`` (1 ms) paced to the wall clock (physics time =
AVR cycles / 16 MHz; a lag caught up at most ``catch_up_rate`` faster: heli_model_sim.hil.Pacer),
the plant every ``dt`` (RK4), and bridges UART0 to a pty (raw mode) published at ``link``:
interface_node opens it as its ``serial.port``; the board's bytes are dropped (counted) while no
host has the port open, as a board without USB host.

Ground truth: interface_node stamps each sample on arrival with the ROS clock; this node
subscribes imu/data_raw and publishes ground_truth, ground_truth/rates and rotor_state stamped
with that same stamp, the plant's state when the board read the sensor for that sample
(hil.TruthMatcher), so the review scores the run as a simulated one. No /clock: the graph runs
on wall time, as on the rig.

Health (/diagnostics ``hil``): ERROR if the AVR core stopped; WARN while no host has the port,
while AVR time lags the wall clock by more than one chunk or slipped in the last period
(``max_lag_s``: the process could not keep up), never OK while behind; OK otherwise. Values: the
real-time factor achieved, lag, slips, catch-ups, the board's lines.

``log_dir`` (benches, tests): rx.csv (host -> board lines: the firmware emulator's
--log-commands columns plus the AVR cycle they were queued at and the bytes pending), pulses.csv
(every completed PWM pulse: channel, rising-edge cycle, width us), board.csv (the board's '#'
lines with their cycle), stats.json (rewritten every diagnostics period). SIGUSR1 closes the pty for
``reopen_gap_s`` and opens it again (the USB cable drops).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from heli_interface import actuators as act
from heli_interface.protocol import REARM_LINE, CommandFormat, LineFramer
from heli_interface.pty_device import Pty
from heli_model_sim import zdown
from heli_model_sim.hil import F_CPU, HilCore, Pacer, TruthMatcher
from heli_model_sim.model import MAX_DT, HeliModel
from heli_model_sim.model_params import default_sensor_file, load_model_params
from heli_model_sim.plant import PlantCore
from heli_msgs_py import actuator_limits, cdr, diagnostics, executor, frames, topics
from heli_msgs_py.channels import ROTOR_STATE_NAMES
from heli_msgs_py.convert import imu_to_numpy
from heli_msgs_py.joints import ADC_JOINTS
from heli_msgs_py.params import Param, declare, in_range, length, text
from heli_msgs_py.pot_sim import rig_pots
from heli_msgs_py.qos import PUBLISHER_QOS, RELIABLE_SUB_QOS
from heli_msgs_py.sen10724 import Sen10724Calibration
from heli_msgs_py.sen10724_sim import SimulatedSen10724, load_sensor_config
from heli_msgs_py.shell_kit import ReaderWait

_PATH = text(max_len=4096, allow_empty=True)
BEHIND_S = 0.005  # s: a mean lag over a diagnostics period above this is "behind" (WARN)

SPECS = [
    Param("link", "/tmp/heli_hil_tty", "path of the pty symlink (interface_node's serial.port)", text(4096), read_only=True),
    Param("elf", "", "firmware .elf ('' = firmware/build/heli_rig.elf, env HELI_FIRMWARE_ELF)", _PATH, read_only=True),
    Param("model_file", "", "model parameter YAML ('' = share/heli_model_sim/config/belt_cpx.yaml)", _PATH, read_only=True),
    Param("sensor_file", "", "simulated board YAML ('' = share/heli_model_sim/config/sen10724_sim.yaml)", _PATH, read_only=True),
    Param("calibration_file", "", "the host's calibration YAML (interface_node's calibration_file; '' = the board truth): "
          "matches its samples to the board's lines", _PATH, read_only=True),
    Param("actuator_limits_file", "", "actuator limits YAML ('' = share/heli_msgs_py/config/actuator_limits.yaml, "
          "interface_node's): pulses -> U", _PATH, read_only=True),
    Param("dt", MAX_DT, "s, plant RK4 step (a whole number of chunks)", in_range(1e-3, MAX_DT), read_only=True),
    Param("chunk_s", 0.001, "s of AVR time per chunk", in_range(1e-4, 0.01), read_only=True),
    Param("max_lag_s", 0.06, "s: AVR time behind the wall clock by up to this is caught up, by more slipped (counted)",
          in_range(0.005, 5.0)),
    Param("catch_up_rate", 0.25, "a lag is caught up at most this much faster than the wall clock (0.25: 1.25x), so the "
          "board sees the host's latency at most this share longer (heli_model_sim.hil.Pacer; 100: in one burst)",
          in_range(0.01, 100.0), read_only=True),
    Param("rt_priority", 10, "SCHED_RR priority of the stepping thread (a board does not wait for the host's CPU; "
          "0 = none; refused = a warning and nice -10 instead)", in_range(0, 99), read_only=True),
    Param("initial_rpy", [0.0, 0.0, 0.0], "rad, FLU ZYX initial attitude", length(3, in_range(-3.2, 3.2)), read_only=True),
    Param("hold_s", 2.0, "s of physics time the gimbal is held at least (and until the rotor is on)", in_range(0.0, 3600.0),
          read_only=True),
    Param("rotor_on_throttle", 0.4, "ESC throttle (from its pulse, esc.* of the actuator map) at which the rotor spins",
          in_range(0.0, 1.0)),
    Param("pot_errors", False, "gimbal pots (A0-A2) with the seeded gain/offset/nonlinearity errors of "
          "heli_msgs_py.pot_sim.draw_truths(seed), as plant_node's (else nominal: the default joints.* calibration fits them)",
          read_only=True),
    Param("pot_dropout", 0.0, "per-sample probability of a pot wiper dropout to a rail", in_range(0.0, 1.0), read_only=True),
    Param("noise_enabled", True, "sensor noise and gyro bias drift on", read_only=True),
    Param("seed", 0, "RNG seed of the simulated SEN-10724", in_range(0, 2**31 - 1), read_only=True),
    Param("diagnostics_period", 1.0, "wall s between /diagnostics messages", in_range(0.05, 60.0), read_only=True),
    Param("log_dir", "", "write rx.csv, pulses.csv, board.csv here (benches; '' = none)", _PATH, read_only=True),
    Param("reopen_gap_s", 0.5, "s without a pty after SIGUSR1", in_range(0.0, 60.0)),
    Param("start_truth_subscribers", 0, "subscribe imu/data_raw (the samples the truth is published for) only once "
          "ground_truth, ground_truth/rates and rotor_state each have this many matched readers (launch_rig --hil: the "
          "recorder; with the interface's start_subscribers counting this node, the bag has truth from the first "
          "sample; 0 = at once)", in_range(0, 100), read_only=True),
    Param("start_timeout_s", 10.0, "wall s of that wait after which it is an ERROR in /diagnostics (it goes on waiting)",
          in_range(0.1, 3600.0)),
]


class HilNode(Node):
    """ROS wiring of the firmware in the loop; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(topics.HIL_NODE, namespace=topics.NAMESPACE)
        try:  # the shim: FirmwareMissingError (an OSError) = one line, exit 2
            from heli_model_sim.avr_board import AvrBoard
        except ImportError as e:
            raise FileNotFoundError(f"the firmware harness (heli_model_sim.avr_board, make -C firmware) is missing: {e}") from None

        self.p = declare(self, SPECS)
        v = self.p
        limits = actuator_limits.load(v["actuator_limits_file"] or None)
        model = HeliModel(load_model_params(v["model_file"] or None), dt=v["dt"])
        plant = PlantCore(model, limits, float(v["dt"]), v["initial_rpy"], 0.0, (0.0, 0.0, 0.0, 0.0))
        board_cal, noise = load_sensor_config(v["sensor_file"] or default_sensor_file())
        sensor = SimulatedSen10724(board_cal, noise, seed=v["seed"], noise_enabled=v["noise_enabled"],
                                   imu_position=zdown.vec(model.params.imu_position))
        host_cal = Sen10724Calibration.load_yaml(v["calibration_file"]) if v["calibration_file"] else board_cal
        self.board = AvrBoard(v["elf"] or None)
        chunk = round(float(v["chunk_s"]) * F_CPU)
        self.core = HilCore(self.board, plant, sensor, act.from_params({}, limits), chunk, float(v["rotor_on_throttle"]),
                            float(v["hold_s"]),
                            rig_pots(ADC_JOINTS, int(v["seed"]), bool(v["pot_errors"]), float(v["pot_dropout"]),
                                     bool(v["noise_enabled"])))
        self.matcher = TruthMatcher(host_cal)
        self.pacer = Pacer(time.monotonic_ns, float(v["max_lag_s"]), float(v["catch_up_rate"]),
                           burst_s=2.0 * float(v["chunk_s"]))
        self.lock = threading.Lock()  # core + matcher + pty
        self.pty = Pty(Path(v["link"]))
        self.host_connected = False
        self.host_connects = 0
        self.dropped_bytes = 0
        self._reopen = False
        self.reopens = 0
        self.close_wall_times: list[float] = []
        self.reopen_wall_times: list[float] = []
        self._logs = self._open_logs(v["log_dir"])
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)

        self.pub_gt = self.create_publisher(QuaternionStamped, topics.GROUND_TRUTH, PUBLISHER_QOS)
        self.pub_rates = self.create_publisher(Vector3Stamped, topics.GROUND_TRUTH_RATES, PUBLISHER_QOS)
        self.pub_rotor = self.create_publisher(JointState, topics.ROTOR_STATE, PUBLISHER_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, PUBLISHER_QOS)
        self.sub_imu: Any = None
        n = int(v["start_truth_subscribers"])
        self.truth_wait = ReaderWait([(t, pub, n) for t, pub in ((topics.GROUND_TRUTH, self.pub_gt),
                                      (topics.GROUND_TRUTH_RATES, self.pub_rates), (topics.ROTOR_STATE, self.pub_rotor))])
        if self.truth_wait.waiting:
            self.start_timer = self.create_timer(0.01, self._subscribe_when_matched, clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._subscribe_samples()
        self.t_gt = cdr.quaternion_stamped_template(frames.REFERENCE_FRAME)
        self.t_rates = cdr.vector3_stamped_template(frames.BODY_FRAME)
        self.t_rotor = cdr.joint_state_template(ROTOR_STATE_NAMES)
        self._diag_prev = (time.monotonic(), 0, 0)
        self.rtf_last = 0.0
        self.create_timer(float(v["diagnostics_period"]), self._publish_diagnostics, clock=self.steady)
        signal.signal(signal.SIGUSR1, lambda *_: setattr(self, "_reopen", True))
        self._running = True
        sys.setswitchinterval(0.0005)  # the stepping thread waits less for the GIL between its simavr chunks
        self.thread = threading.Thread(target=self._run, name="hil_stepper", daemon=True)
        self.thread.start()
        self.get_logger().info(f"hil up: {self.board.elf_path} in simavr, UART0 on {self.pty.slave_name} -> {v['link']}, "
                               f"chunk {chunk} cycles, plant dt {v['dt']} s")

    # --- logs -----------------------------------------------------------------------------
    def _open_logs(self, d: str) -> dict[str, Any]:
        if not d:
            return {}
        Path(d).mkdir(parents=True, exist_ok=True)
        logs = {k: open(Path(d) / f"{k}.csv", "w", buffering=1 if k == "rx" else 1 << 16)  # noqa: SIM115
                for k in ("rx", "pulses", "board")}
        self._rx_csv = csv.writer(logs["rx"], lineterminator="\n")
        self._rx_csv.writerow(["wall_time", "last_sample_index", "status", "line", "cycle", "pending_bytes"])
        logs["pulses"].write("channel,rise_cycle,width_us\n")
        logs["board"].write("cycle,line\n")
        self._rise = [None] * len(act.DEFAULT_WIRE_ORDER)
        self._rx_framer = LineFramer(192)
        self._fmt = CommandFormat(tuple(act.DEFAULT_WIRE_ORDER))
        self.rx_counts = {"ok": 0, "bad": 0, "arm": 0, "other": 0}
        return logs

    def _log_rx(self, host: bytes) -> None:
        """Host lines as queued for the board (before the chunk that delivers them), in the
        firmware emulator's --log-commands columns (wall_time, last_sample_index = sample lines
        the board sent before it - 1, status ok / bad / arm / other '#' line, line) plus the AVR
        cycle it was queued at and the bytes queued, not yet delivered, once its read was queued:
        its last byte reaches the AVR before cycle + pending_bytes * UART_BYTE_CYCLES."""
        pend = self.board.uart_pending + len(host)
        now = time.time()
        k = self.core.counts.sample_lines - 1
        for ln in self._rx_framer.feed(host):
            if ln.rstrip(b"\r") == REARM_LINE:
                status = "arm"
            elif ln.startswith(b"#"):
                status = "other"
            else:
                try:
                    self._fmt.parse(ln)
                    status = "ok"
                except ValueError:
                    status = "bad"
            self.rx_counts[status] += 1
            text = ln.decode("ascii", "replace")
            self._rx_csv.writerow([f"{now:.6f}", k, status, text, self.core.cycle, pend])

    def _write_stats(self) -> None:
        """log_dir/stats.json (benches, tests): what the board got and sent."""
        if not self._logs:
            return
        c = self.core.counts
        st = {"samples_sent": c.sample_lines, "commands_ok": self.rx_counts["ok"], "commands_bad": self.rx_counts["bad"],
              "arms": self.rx_counts["arm"], "reopens": self.reopens, "close_wall_times": self.close_wall_times,
              "reopen_wall_times": self.reopen_wall_times, "avr_time_s": self.core.time_s, "slips": self.pacer.slips,
              "catch_ups": self.pacer.catch_ups,
              "host_connects": self.host_connects}
        for f in self._logs.values():
            f.flush()
        tmp = Path(self.p["log_dir"]) / "stats.json.tmp"
        tmp.write_text(json.dumps(st))
        os.replace(tmp, tmp.with_suffix(""))

    def _log_io(self, board_lines: list[tuple[int, str]]) -> None:
        lg = self._logs
        for cyc, ln in board_lines:
            lg["board"].write(f"{cyc},{ln!r}\n")
        e = self.board.edges()
        for cyc, ch, lvl in zip(e["cycle"].tolist(), e["channel"].tolist(), e["level"].tolist(), strict=True):
            if lvl:
                self._rise[ch] = cyc
            elif self._rise[ch] is not None:
                lg["pulses"].write(f"{ch},{self._rise[ch]},{(cyc - self._rise[ch]) * 1e6 / F_CPU:.4f}\n")
                self._rise[ch] = None

    # --- stepping thread ----------------------------------------------------------------------
    def _run(self) -> None:
        core = self.core
        self.priority = _raise_priority(int(self.p["rt_priority"]))
        self.get_logger().info(f"stepping thread: {self.priority}")
        self.pacer.start(core.cycle)
        while self._running and not executor.STOP:
            if self._reopen:
                self._reopen_pty()
            host = self._read_host()
            with self.lock:
                if host and self._logs:
                    self._log_rx(host)
                core.uart_in(host)
                out = b""
                due = self.pacer.due_cycle()
                # run what the wall clock asks for (at the bounded rate while catching up), a few chunks at most
                # before looking at the host again
                for _ in range(4):
                    if core.cycle >= due:
                        break
                    out += core.step()
                new_recs, board_lines = core.take()
                self.pacer.check(core.cycle)  # slips a lag beyond max_lag_s
                if self._logs:
                    self._log_io(board_lines)
            if out:
                self._write_host(out, new_recs)
            wait = self.pacer.wait_ns(core.cycle + core.chunk_cycles)  # > 0 also while catching up at the bounded rate
            if wait > 0:
                ms = min(wait // 1_000_000, 2)
                if ms and self.host_connected:
                    self.pty.poller.poll(ms)  # wakes early on host bytes
                else:  # under 1 ms, or no host: the master's POLLHUP ends poll() at once (this RR thread spun a CPU)
                    time.sleep(min(wait, 2_000_000) / 1e9)

    def _read_host(self) -> bytes:
        try:
            return os.read(self.pty.master, 4096)
        except (BlockingIOError, OSError):
            return b""

    def _write_host(self, data: bytes, recs: list) -> None:
        connected = self.pty.host_connected()
        if connected and not self.host_connected:
            self.host_connects += 1
        self.host_connected = connected
        if not connected:
            self.dropped_bytes += len(data)
            return
        try:
            os.write(self.pty.master, data)
        except (BlockingIOError, OSError):
            self.dropped_bytes += len(data)
            return
        now = time.time_ns()
        with self.lock:
            for r in recs:
                self.matcher.forwarded(now, r)

    def _reopen_pty(self) -> None:
        self._reopen = False
        self.pty.close()
        self.close_wall_times.append(time.time())
        self.get_logger().warning(f"pty closed (SIGUSR1) for {self.p['reopen_gap_s']} s")
        t_end = time.monotonic() + float(self.p["reopen_gap_s"])
        while time.monotonic() < t_end and self._running:  # the board runs on, its bytes go nowhere
            with self.lock:
                due = self.pacer.due_cycle()
                while self.core.cycle < due:
                    self.dropped_bytes += len(self.core.step())
                _, board_lines = self.core.take()
                if self._logs:
                    self._log_io(board_lines)
                self.pacer.check(self.core.cycle)
            time.sleep(0.001)
        self.pty = Pty(Path(self.p["link"]))
        self.host_connected = False
        self.reopens += 1
        self.reopen_wall_times.append(time.time())
        if self._logs:
            self._rx_framer.reset()
        self.get_logger().info(f"pty reopened: {self.pty.slave_name} -> {self.p['link']}")

    # --- ground truth -------------------------------------------------------------------------
    def _subscribe_when_matched(self) -> None:
        """start_truth_subscribers: the samples are taken (and truth published for them) once the
        truth topics' readers are matched (steady timer, executor thread)."""
        w = self.truth_wait
        if not w.waiting:
            return
        held_s = w.held_s()
        event = w.poll(float(self.p["start_timeout_s"]))
        if event == "matched":
            self.destroy_timer(self.start_timer)
            self.get_logger().info(f"truth readers matched after {held_s:.2f} s ({w.text()}): subscribing imu/data_raw")
            self._subscribe_samples()
        elif event == "timeout":
            self.get_logger().error(f"truth readers not matched after {self.p['start_timeout_s']:g} s ({w.text()}): "
                                    "imu/data_raw not subscribed yet (is the recorder up?)")

    def _subscribe_samples(self) -> None:
        self.sub_imu = self.create_subscription(Imu, topics.IMU_RAW, self._on_imu, RELIABLE_SUB_QOS)

    def _on_imu(self, msg: Imu) -> None:
        stamp, gyro, accel = imu_to_numpy(msg)
        with self.lock:
            tr = self.matcher.match(stamp, gyro, accel)
        if tr is None:
            return
        self.pub_gt.publish(self.t_gt.message(stamp, quaternion=cdr.xyzw(tr.q_wxyz)))
        self.pub_rates.publish(self.t_rates.message(stamp, vector=list(tr.rates)))
        self.pub_rotor.publish(self.t_rotor.message(stamp, position=list(tr.rotor)))

    # --- diagnostics --------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        with self.lock:
            c = self.core.counts
            now = time.monotonic()
            t_prev, cyc_prev, slips_prev = self._diag_prev
            cyc = self.core.cycle
            rtf = (cyc - cyc_prev) / F_CPU / max(now - t_prev, 1e-9)
            self._diag_prev = (now, cyc, self.pacer.slips)
            lag = self.pacer.lag_s(cyc)
            lag_mean, lag_max = self.pacer.period_lag()
            new_slips = self.pacer.slips - slips_prev
            cpu_state = self.board.cpu_state
            vals: dict[str, object] = {
                "avr_time_s": cyc / F_CPU,
                "real_time_factor": rtf,
                "lag_ms": lag * 1e3,
                "lag_mean_ms": lag_mean * 1e3,
                "lag_max_period_ms": lag_max * 1e3,
                "max_lag_ms": self.pacer.max_lag_s * 1e3,
                "slips": self.pacer.slips,
                "slipped_s": self.pacer.slipped_s,
                "catch_ups": self.pacer.catch_ups,
                "host_connected": self.host_connected,
                "host_connects": self.host_connects,
                "host_bytes": c.host_bytes,
                "dropped_board_bytes": self.dropped_bytes,
                "sample_lines": c.sample_lines,
                "board_lines": c.board_lines,
                "bad_board_lines": c.bad_lines,
                "inexact_truth": c.inexact_truth,
                "truth_matched": self.matcher.matched,
                "truth_unmatched": self.matcher.unmatched,
                "rotor_on": c.rotor_on,
                "gimbal_released": c.released,
                "u": [round(float(x), 6) for x in self.core.u],
                "esc_throttle": self.core.throttle,
                "pulses_us": [round(float(x), 2) for x in self.core.pulses],
                "cpu_state": cpu_state,
                "resets": self.board.reset_count,
                "last_board_line": c.last_board_lines[-1] if c.last_board_lines else "",
                "nonfinite_resets": self.core.plant.counts["nonfinite_resets"],
            }
        self.rtf_last = rtf
        with self.lock:
            self._write_stats()
        waited = self.truth_wait.held_s() if self.truth_wait.waiting else None
        vals["truth_readers_wait"] = waited is not None
        if cpu_state in (7, 8):
            level, msg = diagnostics.ERROR, f"AVR core stopped (simavr state {cpu_state})"
        elif waited is not None:
            level = diagnostics.ERROR if waited > float(self.p["start_timeout_s"]) else diagnostics.WARN
            msg = (f"waiting {waited:.1f} s (start_timeout_s {self.p['start_timeout_s']:g}) for {self.truth_wait.text()} "
                   "matched: imu/data_raw not subscribed, no ground truth yet")
        elif new_slips or lag_mean > BEHIND_S:
            level, msg = diagnostics.WARN, (f"behind the wall clock: real-time factor {rtf:.2f}, mean lag {lag_mean * 1e3:.1f} ms, "
                                            f"{new_slips} slips in the last period ({self.pacer.slipped_s:.2f} s slipped in all)")
        elif not self.host_connected:
            level, msg = diagnostics.WARN, f"waiting for a host on {self.p['link']}"
        else:
            level, msg = diagnostics.OK, f"running, real-time factor {rtf:.2f}"
        st = diagnostics.status(f"{self.get_name()}: hil", "heli_model_sim/hil_node", level, msg, vals)
        self.pub_diag.publish(diagnostics.array(self.get_clock().now().nanoseconds, [st]))

    def close(self) -> None:
        self._running = False
        if self.thread.is_alive():
            self.thread.join(timeout=2.0)
        with contextlib.suppress(Exception):
            for f in self._logs.values():
                f.close()
        self.pty.close()
        self.board.close()


def _raise_priority(rt: int) -> str:
    """Real-time (SCHED_RR ``rt``) or else nice -10 for the calling thread (Linux: a thread id is a
    pid for these calls); returns what it got."""
    tid = threading.get_native_id()
    if rt > 0:
        try:
            os.sched_setscheduler(tid, os.SCHED_RR, os.sched_param(rt))
            return f"SCHED_RR {rt}"
        except (OSError, AttributeError) as e:
            why = f"SCHED_RR {rt} refused ({e})"
    else:
        why = "no real-time priority asked"
    try:
        os.setpriority(os.PRIO_PROCESS, tid, -10)
        return f"{why}; nice -10"
    except OSError as e:
        return f"{why}; nice -10 refused ({e}): default priority"


def main(args: list[str] | None = None) -> None:
    """Entry point: spin until SIGINT / shutdown; exit 2 on bad parameters, files or a missing firmware build."""
    executor.run_or_exit(HilNode, "hil_node", args, finalize=HilNode.close)


if __name__ == "__main__":
    main()

