"""Firmware in the loop without ROS: the plant core and the rig's firmware in simavr, stepped
together (issue 22; hil_node is the thin ROS shell around this).

    core = HilCore(AvrBoard(elf), PlantCore(model, limits, dt), sensor, mapper)
    out = core.step()            # one chunk of AVR cycles (1 ms); the plant steps every dt (2 ms)
    core.uart_in(host_bytes)     # host -> board (UART0 RX at 115200 baud, as the AVR runs)
    core.samples                 # SampleRecord per sample line the board sent (its truth)

Per plant step (``dt``, fixed RK4 of heli_model_sim.model): the U inputs are the inverse of the
actuator map (heli_interface.actuators.ActuatorMapper.inverse; actuator_limits.yaml) of the
last complete pulse widths on the board's PWM pins; the rotor spins while the ESC pulse is at or
above ``rotor_on_throttle`` (the model's rotor speed is constant, thesis 3.6); the gimbal stays
held at the initial attitude until ``hold_s`` of physics time have passed *and* the rotor is on
(the operator lets go of the rig once it flies; never held again). After the step the simulated
SEN-10724 (heli_msgs_py.sen10724_sim, raw counts in board axes) fills the TWI slave registers,
and the gimbal's joint angles, through the simulated pots (heli_msgs_py.pot_sim: the same model,
seeded errors and noise as plant_node's and firmware_emulator's), the ADC inputs A0-A2 as wiper
voltages (the board converts them as an ATmega2560 does: heli_model_sim.avr_board.set_adc_volts).
Physics time is AVR time: cycle / 16 MHz.

The board reads the registers at its own 50 Hz tick; each sample line it sends is matched to
the register snapshot it holds (exact counts), so :attr:`HilCore.samples` gives the plant's truth
at the instant the board read the sensor. :class:`TruthMatcher` then finds, for an Imu sample
the host published (its stamp, its SI values), the line it came from: ground truth stamped
with the host's own stamp, as the review matches estimator and truth by stamp.

:class:`Pacer` paces AVR time to the wall clock and counts the lag. A lag up to ``max_lag_s``
(60 ms) is caught up by running faster, at most ``catch_up_rate`` (25 %) faster than the wall
clock (beyond a ``burst_s`` of 2 ms); a larger one (the process cannot keep up, or the machine
stalled) is slipped and counted. The loop is closed through the host: it answers each sample
line, so while this process stands still the host has nothing to answer. Caught up in one burst
(as before), a stall of Y ms ran the stall's samples at several times real time and the host's
answers, which come in wall time, reached the board only after it had run the whole lag: its
100 ms command watchdog saw Y ms more without a command (the period + Y), and a 50-60 ms stall
latched it. At 1.25x the longest gap across a stall is the period + 1.25 x the host's latency
(an answer that came during the stall counts from the AVR time the stall began), whatever the
stall's length, and the host's stamps still add up to physics time once the lag is caught up.
The bound is a token bucket ``burst_s`` deep, refilled at 1.25x the wall time between the
stepper's checks, so a stall (no check in it) leaves no credit: bounded from where the catch-up
began instead (68c751a), a second stall while a lag was caught up ran it ahead in a burst again
(a 79 ms command gap in bench/bench_hil_stall.py).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from heli_interface.actuators import DEFAULT_WIRE_ORDER, ActuatorMapper
from heli_interface.board import is_board_line
from heli_interface.protocol import LineFramer, ParseError, parse_sample_fields
from heli_model_sim.plant import PlantCore
from heli_msgs_py.channels import ROTOR_STATE_NAMES
from heli_msgs_py.joints import ADC_JOINTS
from heli_msgs_py.pot_sim import joint_truth
from heli_msgs_py.sen10724 import Sen10724Calibration

F_CPU = 16_000_000
UART_BYTE_CYCLES = F_CPU * 10 // 115200  # one 8N1 byte at 115200 baud, cycles


@dataclass(frozen=True)
class Truth:
    """The plant at one instant: FLU quaternion (w, x, y, z), body rates (rad/s), rotor state."""

    time_s: float
    q_wxyz: tuple[float, float, float, float]
    rates: tuple[float, float, float]
    rotor: tuple[float, ...]  # ROTOR_STATE_NAMES order


@dataclass
class SampleRecord:
    """One sample line the board sent: its counts, when its last byte left (AVR cycle) and the
    plant's truth when the board read the sensor (None if no register snapshot matched)."""

    raw: np.ndarray
    cycle: int
    truth: Truth | None
    exact: bool  # the counts equal one register snapshot (False: the nearest one was taken)


@dataclass
class HilCounters:
    """What the core counted (for /diagnostics)."""

    chunks: int = 0
    plant_steps: int = 0
    sample_lines: int = 0
    board_lines: int = 0
    bad_lines: int = 0
    inexact_truth: int = 0
    rotor_on: bool = False
    released: bool = False  # the gimbal was let go
    host_bytes: int = 0
    last_board_lines: deque = field(default_factory=lambda: deque(maxlen=4))


class HilCore:
    """The plant and the AVR board stepped in chunks (module docstring)."""

    def __init__(
        self,
        board: Any,  # heli_model_sim.avr_board.AvrBoard (or anything with its methods)
        plant: PlantCore,
        sensor: Any,  # heli_msgs_py.sen10724_sim.SimulatedSen10724
        mapper: ActuatorMapper,
        chunk_cycles: int = 16_000,
        rotor_on_throttle: float = 0.4,
        hold_s: float = 2.0,
        pots: Any = None,  # heli_msgs_py.pot_sim.SimulatedPots of the gimbal (None: nominal pots, noise-free)
    ) -> None:
        dt_cycles = plant.period_s * F_CPU
        if abs(dt_cycles / chunk_cycles - round(dt_cycles / chunk_cycles)) > 1e-9 or dt_cycles < chunk_cycles:
            raise ValueError(f"the plant step ({plant.period_s} s) must be a whole number of chunks ({chunk_cycles} cycles)")
        self.board, self.plant, self.sensor, self.mapper = board, plant, sensor, mapper
        self.chunk_cycles = int(chunk_cycles)
        self.chunks_per_step = round(dt_cycles / chunk_cycles)
        self.rotor_on_throttle = float(rotor_on_throttle)
        self.hold_s = float(hold_s)
        if pots is None:
            from heli_msgs_py.pot_sim import PotTruth, SimulatedPots

            pots = SimulatedPots({n: PotTruth() for n in ADC_JOINTS}, noise_enabled=False)
        self.pots = pots
        self.counts = HilCounters()
        self.framer = LineFramer(192)
        self.samples: deque[SampleRecord] = deque(maxlen=256)
        self.new_samples: list[SampleRecord] = []  # since the caller last took them (:meth:`take`)
        self.new_board_lines: list[tuple[int, str]] = []  # (cycle, line) since the caller last took them
        self._snapshots: deque[tuple[np.ndarray, Truth]] = deque(maxlen=32)  # register contents and the truth then
        self.u = np.zeros(4)
        self.throttle = 0.0
        self.pulses = np.full(len(DEFAULT_WIRE_ORDER), np.nan)
        self._chunk_in_step = 0
        self._line_cycles: deque[int] = deque()
        plant.hold_until = math.inf  # held until released (module docstring)
        plant.model.held = True
        plant.model.rotors_on = False
        self._write_sensors()

    # --- time ---------------------------------------------------------------------------
    @property
    def cycle(self) -> int:
        """AVR cycles run (physics time = cycle / F_CPU)."""
        return int(self.board.cycle)

    @property
    def time_s(self) -> float:
        return self.cycle / F_CPU

    def uart_in(self, data: bytes) -> None:
        """Host -> board bytes (queued; the AVR receives them at the baud rate)."""
        if data:
            self.counts.host_bytes += len(data)
            self.board.uart_write(data)

    def step(self) -> bytes:
        """One chunk: run the AVR, then (every ``chunks_per_step``) the plant; return the bytes
        the board sent in it (for the host)."""
        self.board.run_cycles(self.chunk_cycles)
        self.counts.chunks += 1
        data, stamps = self.board.uart_read_stamped()
        if data:
            self._scan(data, stamps)
        self._chunk_in_step += 1
        if self._chunk_in_step >= self.chunks_per_step:
            self._chunk_in_step = 0
            self._plant_step()
        return data

    # --- plant ----------------------------------------------------------------------------
    def inputs_from_pins(self) -> tuple[np.ndarray, float]:
        """U (4,) and ESC throttle from the last complete pulses (a channel without a pulse yet
        keeps its previous value)."""
        p = np.asarray(self.board.pulse_us(), dtype=float)
        ok = np.isfinite(p)
        self.pulses = np.where(ok, p, self.pulses)
        if np.all(np.isfinite(self.pulses)):
            u, thr = self.mapper.inverse({c: float(self.pulses[i]) for i, c in enumerate(DEFAULT_WIRE_ORDER)})
            self.u, self.throttle = u, thr
        return self.u, self.throttle

    def _plant_step(self) -> None:
        u, thr = self.inputs_from_pins()
        pc = self.plant
        m = pc.model
        m.rotors_on = thr >= self.rotor_on_throttle
        self.counts.rotor_on = m.rotors_on
        if not self.counts.released and m.rotors_on and m.time >= self.hold_s:
            self.counts.released = True
            pc.hold_until = m.time  # let go now; PlantCore.holding is False from here on
        pc.set_command(u)
        pc.advance()
        self.counts.plant_steps += 1
        self._write_sensors()

    def truth(self) -> Truth:
        m = self.plant.model
        rs = m.rotor_state
        q = m.quaternion
        w = m.rates
        return Truth(float(m.time), (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
                     (float(w[0]), float(w[1]), float(w[2])), tuple(float(rs[n]) for n in ROTOR_STATE_NAMES))

    def _write_sensors(self) -> None:
        m = self.plant.model
        raw = np.asarray(self.sensor.sample(self.plant.period_s, m.rates, m.specific_force, m.magnetic_field,
                                            rotor_speed=m.params.rotor_speed if m.rotors_on else 0.0), dtype=np.int64)
        self.board.set_imu_raw(raw)
        self._snapshots.append((raw, self.truth()))
        volts = self.pots.volts(float(m.time), joint_truth(m.rpy))  # the joint angles of the gimbal (default chain)
        for name, v in zip(self.pots.joints, volts, strict=True):
            self.board.set_adc_volts(ADC_JOINTS.index(name), v)  # A0 pitch, A1 roll, A2 yaw

    # --- board -> host ----------------------------------------------------------------------
    def _scan(self, data: bytes, stamps: np.ndarray) -> None:
        """Frame the board's bytes; each sample line gets the truth of its register snapshot."""
        lines = self.framer.feed(data)
        if not lines:
            return
        # the cycle at which each newline left the board
        nl = [int(stamps[i]) for i in range(len(data)) if data[i] == 0x0A]
        self._line_cycles.extend(nl)
        for ln in lines:
            cyc = self._line_cycles.popleft() if self._line_cycles else self.cycle
            if is_board_line(ln):
                text = ln.decode("ascii", "replace")
                self.counts.board_lines += 1
                self.counts.last_board_lines.append(text)
                self.new_board_lines.append((cyc, text))
                continue
            try:
                raw = parse_sample_fields(ln, 3)[0]  # the firmware's trailing pot fields after '#JOINTS n' (issue 23)
            except ParseError:
                self.counts.bad_lines += 1
                continue
            self.counts.sample_lines += 1
            truth, exact = self._truth_of(raw)
            if not exact:
                self.counts.inexact_truth += 1
            rec = SampleRecord(raw, cyc, truth, exact)
            self.samples.append(rec)
            self.new_samples.append(rec)

    def take(self) -> tuple[list[SampleRecord], list[tuple[int, str]]]:
        """The sample records and board lines since the last call."""
        out = (self.new_samples, self.new_board_lines)
        self.new_samples, self.new_board_lines = [], []
        return out

    def _truth_of(self, raw: np.ndarray) -> tuple[Truth | None, bool]:
        """The newest register snapshot equal to ``raw`` (else the one with most equal fields)."""
        best, best_n = None, -1
        for snap, tr in reversed(self._snapshots):
            n = int(np.count_nonzero(snap == raw))
            if n == raw.size:
                return tr, True
            if n > best_n:
                best, best_n = tr, n
        return best, False


@dataclass
class _Forwarded:
    wall_ns: int
    si: np.ndarray  # (9,) gyro, accel, mag the host computes from the line (its calibration)
    truth: Truth | None


class TruthMatcher:
    """Host stamps -> truth: the sample lines forwarded to the host (wall time, counts) against
    the Imu samples it published (stamp, SI values) (module docstring)."""

    def __init__(self, cal: Sen10724Calibration, window_s: float = 1.0) -> None:
        self.cal = cal
        self.window_ns = int(window_s * 1e9)
        self._fwd: deque[_Forwarded] = deque(maxlen=512)
        self._scale = None
        self.matched = 0
        self.unmatched = 0

    def forwarded(self, wall_ns: int, rec: SampleRecord) -> None:
        """A sample line reached the host's pty at ``wall_ns`` (time.time_ns, the ROS clock)."""
        g, a, m = self.cal.raw_to_si(rec.raw)
        self._fwd.append(_Forwarded(wall_ns, np.concatenate([g, a, m]), rec.truth))

    def match(self, stamp_ns: int, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray | None = None) -> Truth | None:
        """The truth of the forwarded line an Imu sample (stamp ns, SI) came from, or None. Its
        line reached the host before the stamp (within ``window_s``); of those the one with the
        same values (normalised per sensor) wins, the latest on a tie."""
        got = np.concatenate([np.asarray(gyro, float), np.asarray(accel, float),
                              np.asarray(mag, float) if mag is not None else np.full(3, np.nan)])
        best, best_d = None, math.inf
        for f in reversed(self._fwd):
            if f.wall_ns > stamp_ns + 2_000_000:  # forwarded after the host stamped: not this one (2 ms clock slack)
                continue
            if stamp_ns - f.wall_ns > self.window_ns:
                break
            d = _distance(f.si, got)
            if d < best_d - 1e-12:
                best, best_d = f, d
        if best is None or best.truth is None:
            self.unmatched += 1
            return None
        self.matched += 1
        return best.truth


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """Relative difference of two (9,) SI triples (gyro, accel, mag), NaN parts skipped."""
    d = 0.0
    for s in (slice(0, 3), slice(3, 6), slice(6, 9)):
        x, y = a[s], b[s]
        if np.any(np.isnan(y)):
            continue
        d += float(np.linalg.norm(x - y)) / (float(np.linalg.norm(x)) + 1e-9)
    return d


class Pacer:
    """AVR time paced to the wall clock (module docstring); ``clock`` in ns (time.monotonic_ns).

    Due now: the lesser of the wall clock's cycle (anchor + the wall time since) and a token
    bucket's: AVR time may run ``burst_s`` (2 ms) ahead of the cycle of the last :meth:`check`,
    refilled at (1 + ``catch_up_rate``) x the wall time and never above ``burst_s``, so a stall
    of the stepper (in which nothing is stepped) leaves no credit for a burst after it."""

    def __init__(self, clock: Callable[[], int], max_lag_s: float = 0.06, catch_up_rate: float = 0.25,
                 burst_s: float = 0.002) -> None:
        if catch_up_rate <= 0:
            raise ValueError(f"catch_up_rate must be > 0 (got {catch_up_rate}): a lag would never be caught up")
        self.clock = clock
        self.max_lag_ns = int(max_lag_s * 1e9)
        self.catch_up_rate = float(catch_up_rate)
        self.burst_cycles = max(1, round(burst_s * F_CPU))
        self.anchor_wall_ns = clock()
        self.anchor_cycle = 0
        self._tokens = (self.anchor_wall_ns, 0, self.burst_cycles)  # (wall ns, cycle, tokens) at the last check
        self.catching_up = False  # a lag above burst_s is being caught up (until it is down to half of it)
        self.slips = 0
        self.slipped_s = 0.0  # wall s of physics time not run (the lag dropped at the slips)
        self.catch_ups = 0  # lags above burst_s caught up at the bounded rate (begun)
        self.max_lag_s = 0.0  # largest lag seen (s)
        self._lag_sum, self._lag_n, self._lag_max = 0.0, 0, 0.0  # since :meth:`period_lag`

    def start(self, cycle: int) -> None:
        self.anchor_wall_ns, self.anchor_cycle = self.clock(), int(cycle)
        self._tokens = (self.anchor_wall_ns, int(cycle), self.burst_cycles)
        self.catching_up = False

    def _wall_due(self, now: int) -> int:
        return self.anchor_cycle + (now - self.anchor_wall_ns) * F_CPU // 1_000_000_000

    def _refill(self, now: int) -> tuple[int, int]:
        """(cycle of the last check, tokens now)."""
        wall0, cyc0, tok = self._tokens
        return cyc0, min(self.burst_cycles, tok + int((now - wall0) * (1.0 + self.catch_up_rate) * F_CPU) // 1_000_000_000)

    def due_cycle(self) -> int:
        """The AVR cycle to run up to now: the wall clock's, bounded by the catch-up rate."""
        now = self.clock()
        cyc0, tok = self._refill(now)
        return min(self._wall_due(now), cyc0 + tok)

    def lag_s(self, cycle: int) -> float:
        """How far AVR time is behind the wall clock (s; <= 0: on time)."""
        return (self._wall_due(self.clock()) - int(cycle)) / F_CPU

    def check(self, cycle: int) -> float:
        """Record the lag and take the cycles run since the last check from the bucket; slip
        (re-anchor) when the lag exceeds ``max_lag_s``. Returns the lag (s)."""
        now = self.clock()
        cyc0, tok = self._refill(now)
        tok -= int(cycle) - cyc0  # a chunk begun on a few tokens overdraws them: the next waits
        self._tokens = (now, int(cycle), tok)
        behind = self._wall_due(now) - int(cycle)  # cycles
        lag = behind / F_CPU
        self.max_lag_s = max(self.max_lag_s, lag)
        self._lag_sum += max(lag, 0.0)
        self._lag_n += 1
        self._lag_max = max(self._lag_max, lag)
        if lag * 1e9 > self.max_lag_ns:
            self.slips += 1
            self.slipped_s += lag
            self.start(cycle)
            return 0.0
        if not self.catching_up and behind > self.burst_cycles:  # beyond the burst: the bucket holds it back
            self.catching_up = True
            self.catch_ups += 1
        elif self.catching_up and behind <= self.burst_cycles // 2:
            self.catching_up = False
        return lag

    def period_lag(self) -> tuple[float, float]:
        """(mean, max) lag (s, negative = ahead counts 0 in the mean) since the last call."""
        out = (self._lag_sum / self._lag_n if self._lag_n else 0.0, self._lag_max)
        self._lag_sum, self._lag_n, self._lag_max = 0.0, 0, 0.0
        return out

    def wait_ns(self, cycle: int) -> int:
        """ns until ``cycle`` is due (<= 0: due now), by the wall clock and the bucket (whose
        tokens reach at most ``burst_s`` past the last check's cycle)."""
        now = self.clock()
        wait = (int(cycle) - self.anchor_cycle) * 1_000_000_000 // F_CPU - (now - self.anchor_wall_ns)
        wall0, cyc0, tok = self._tokens
        need = min(int(cycle) - cyc0, self.burst_cycles) - tok
        if need > 0:
            wait = max(wait, int(need * 1e9 / ((1.0 + self.catch_up_rate) * F_CPU)) - (now - wall0))
        return wait
