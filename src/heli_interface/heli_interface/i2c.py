"""Raspberry Pi I2C backend: SEN-10724 (ADXL345, ITG-3200, HMC5843) and a PCA9685 PWM board.

Register sequence (DESIGN.md erratum 14, datasheets):

- ADXL345 @0x53: check DEVID 0x00 == 0xE5; DATA_FORMAT 0x31 = 0x00 (+-2 g, 10 bit,
  256 LSB/g); BW_RATE 0x2C = 0x0A (100 Hz ODR); POWER_CTL 0x2D = 0x08 (bit 3 Measure).
  Data: 6 bytes from DATAX0 0x32, LSB first (X0 X1 Y0 Y1 Z0 Z1).
- ITG-3200 @0x68: check WHO_AM_I 0x00 & 0x7E == 0x68; PWR_MGM 0x3E = 0x01 (PLL on X
  gyro); SMPLRT_DIV 0x15 = 0x00 (1 kHz); DLPF_FS 0x16 = 0x1B (FS_SEL 3, 14.375 LSB/(deg/s),
  DLPF 42 Hz). Data: 6 bytes from GYRO_XOUT_H 0x1D, MSB first.
- HMC5843 @0x1E: check ID 0x0A..0x0C == "H43"; CRA 0x00 = 0x18 (50 Hz output);
  CRB 0x01 = 0x20 (gain 1, 1300 LSB/Ga); MODE 0x02 = 0x00 (continuous). Data: 6 bytes
  from 0x03, MSB first (X, Y, Z).
- PCA9685 @0x40: MODE1 = 0x10 (sleep: PRE_SCALE is writable only asleep); PRE_SCALE 0xFE
  = round(osc / (4096 f)) - 1 (121 for 50 Hz at 25 MHz); MODE2 0x01 = 0x04 (totem pole);
  MODE1 = 0x20 (wake, auto-increment); after >= 500 us MODE1 = 0xA0 (restart). Channel n:
  LEDn_ON_L 0x06 + 4n, 4 bytes (ON_L, ON_H, OFF_L, OFF_H) with ON = 0, OFF = ticks.

``block_read=False`` reads the 18 data registers one byte at a time, like annex II
(``wiringPiI2CReadReg8``); the default uses 3 block reads (one per sensor, consistent
samples). The annex's per-axis register swaps are an axis map in the calibration YAML
(erratum 13), not a different read order. ``bus`` is any object with smbus2's
``read_byte_data``, ``write_byte_data``, ``read_i2c_block_data``, ``write_i2c_block_data``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from heli_interface.actuators import OUTPUT_CHANNELS, Outputs, pca9685_pulses
from heli_interface.backend import BackendStatus, Sample
from heli_msgs_py.diagnostics import EventCounter
from heli_msgs_py.sen10724 import Sen10724Calibration, to_signed16
from heli_msgs_py.spec import Spec, in_range

ADXL345_ADDR, ITG3200_ADDR, HMC5843_ADDR, PCA9685_ADDR = 0x53, 0x68, 0x1E, 0x40

ADXL345_DEVID, ADXL345_BW_RATE, ADXL345_POWER_CTL, ADXL345_DATA_FORMAT, ADXL345_DATAX0 = 0x00, 0x2C, 0x2D, 0x31, 0x32
ITG3200_WHO_AM_I, ITG3200_SMPLRT_DIV, ITG3200_DLPF_FS, ITG3200_XOUT_H, ITG3200_PWR_MGM = 0x00, 0x15, 0x16, 0x1D, 0x3E
HMC5843_CRA, HMC5843_CRB, HMC5843_MODE, HMC5843_XOUT_H, HMC5843_ID_A = 0x00, 0x01, 0x02, 0x03, 0x0A
PCA9685_MODE1, PCA9685_MODE2, PCA9685_LED0_ON_L, PCA9685_PRE_SCALE = 0x00, 0x01, 0x06, 0xFE

MODE1_RESTART, MODE1_AI, MODE1_SLEEP = 0x80, 0x20, 0x10

# The init writes, in order: (address, register, value)
SENSOR_INIT_WRITES: tuple[tuple[int, int, int], ...] = (
    (ADXL345_ADDR, ADXL345_DATA_FORMAT, 0x00),
    (ADXL345_ADDR, ADXL345_BW_RATE, 0x0A),
    (ADXL345_ADDR, ADXL345_POWER_CTL, 0x08),
    (ITG3200_ADDR, ITG3200_PWR_MGM, 0x01),
    (ITG3200_ADDR, ITG3200_SMPLRT_DIV, 0x00),
    (ITG3200_ADDR, ITG3200_DLPF_FS, 0x1B),
    (HMC5843_ADDR, HMC5843_CRA, 0x18),
    (HMC5843_ADDR, HMC5843_CRB, 0x20),
    (HMC5843_ADDR, HMC5843_MODE, 0x00),
)



def _bus_check(v: str) -> str | None:
    return None if v == "fake" or (v.isdigit() and 0 <= int(v) <= 255) else f"must be a bus number 0..255 or 'fake', got {v[:32]!r}"

class I2CDeviceError(RuntimeError):
    """A device is missing or answers with the wrong identity."""


def pca9685_prescale(pwm_hz: float, osc_hz: float = 25e6) -> int:
    """PRE_SCALE value for a PWM frequency (datasheet eq. 1)."""
    p = round(osc_hz / (4096.0 * pwm_hz)) - 1
    if not 3 <= p <= 255:
        raise ValueError(f"PWM frequency {pwm_hz} Hz out of the PCA9685 range")
    return p


class I2CBackend:
    """SEN-10724 reader and PCA9685 writer on one smbus2-like bus."""

    def __init__(
        self,
        bus: Any,
        block_read: bool = True,
        pca9685_address: int = PCA9685_ADDR,
        pwm_hz: float = 50.0,
        osc_hz: float = 25e6,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.bus = bus
        self.block_read = block_read
        self.pca = pca9685_address
        self.prescale = pca9685_prescale(pwm_hz, osc_hz)
        self.pwm_hz_actual = osc_hz / (4096.0 * (self.prescale + 1))
        self.sleep = sleep

    # --- init -------------------------------------------------------------------
    def init(self) -> None:
        """Check identities, configure the three sensors and the PCA9685."""
        self._check_ids()
        for addr, reg, val in SENSOR_INIT_WRITES:
            self.bus.write_byte_data(addr, reg, val)
        b = self.bus
        b.write_byte_data(self.pca, PCA9685_MODE1, MODE1_SLEEP)
        b.write_byte_data(self.pca, PCA9685_PRE_SCALE, self.prescale)
        b.write_byte_data(self.pca, PCA9685_MODE2, 0x04)
        b.write_byte_data(self.pca, PCA9685_MODE1, MODE1_AI)
        self.sleep(0.001)  # oscillator start-up >= 500 us
        b.write_byte_data(self.pca, PCA9685_MODE1, MODE1_RESTART | MODE1_AI)

    def _check_ids(self) -> None:
        b = self.bus
        dev = b.read_byte_data(ADXL345_ADDR, ADXL345_DEVID)
        if dev != 0xE5:
            raise I2CDeviceError(f"ADXL345 at 0x{ADXL345_ADDR:02x}: DEVID 0x{dev:02x} != 0xE5")
        who = b.read_byte_data(ITG3200_ADDR, ITG3200_WHO_AM_I)
        if who & 0x7E != 0x68:
            raise I2CDeviceError(f"ITG-3200 at 0x{ITG3200_ADDR:02x}: WHO_AM_I 0x{who:02x}")
        ident = bytes(b.read_i2c_block_data(HMC5843_ADDR, HMC5843_ID_A, 3))
        if ident != b"H43":
            raise I2CDeviceError(f"HMC5843 at 0x{HMC5843_ADDR:02x}: ID {ident!r} != b'H43'")

    # --- sensors ----------------------------------------------------------------
    def _read6(self, addr: int, reg: int) -> list[int]:
        if self.block_read:
            return list(self.bus.read_i2c_block_data(addr, reg, 6))
        return [self.bus.read_byte_data(addr, reg + i) for i in range(6)]

    def read(self) -> np.ndarray:
        """One raw sample (9,) signed counts, RAW_FIELDS order (board axes)."""
        a = self._read6(ADXL345_ADDR, ADXL345_DATAX0)
        g = self._read6(ITG3200_ADDR, ITG3200_XOUT_H)
        m = self._read6(HMC5843_ADDR, HMC5843_XOUT_H)
        acc = [a[2 * i] | (a[2 * i + 1] << 8) for i in range(3)]  # LSB first
        gyr = [(g[2 * i] << 8) | g[2 * i + 1] for i in range(3)]  # MSB first
        mag = [(m[2 * i] << 8) | m[2 * i + 1] for i in range(3)]  # MSB first
        return to_signed16(np.array(acc + gyr + mag, dtype=np.int64))

    # --- PWM ----------------------------------------------------------------------
    def ticks(self, pulse_us: float) -> int:
        """Pulse width (us) -> PCA9685 OFF count (0..4095) at the actual PWM frequency."""
        t = round(pulse_us * 1e-6 * self.pwm_hz_actual * 4096.0)
        return min(max(t, 0), 4095)

    def write_pulses(self, pulses: Mapping[int, float]) -> None:
        """{PCA9685 channel: pulse us} -> LEDn registers (ON = 0, OFF = ticks)."""
        for ch, us in sorted(pulses.items()):
            off = self.ticks(us)
            self.bus.write_i2c_block_data(self.pca, PCA9685_LED0_ON_L + 4 * int(ch), [0, 0, off & 0xFF, off >> 8])

    def close(self) -> None:
        """Close the bus if it can be closed."""
        close = getattr(self.bus, "close", None)
        if close:
            close()


class PiI2CBackend:
    """The ``i2c`` rig backend (heli_interface.backend.RigBackend): this host is the Raspberry
    Pi; :class:`I2CBackend` on /dev/i2c-N (or the register-level fake bus) reads the SEN-10724
    and drives the PCA9685. The host paces the reads at ``rate_hz`` (the sensors free-run).

    The devices are (re)initialised with backoff (50 ms doubling to 1 s) at start, after an
    init failure and after every 5th read error. Parameters: ``i2c.bus``, ``i2c.pca9685_address``,
    ``i2c.pwm_hz``, ``i2c.osc_hz`` (at start), ``i2c.block_read``, ``rate_hz``,
    ``<output>.pca9685_channel`` (live)."""

    type_name = "i2c"
    REINIT_EVERY = 5  # read errors between device re-inits
    BACKOFF_S = (0.05, 1.0)  # init retry backoff: first, max

    def __init__(self, dev: I2CBackend, bus_name: str, neutral_frame: Callable[[], Outputs], period_s: float = 0.02) -> None:
        self.dev = dev
        self.bus_name = bus_name
        self.neutral_frame = neutral_frame
        self.period_s = period_s
        self.channels: dict[str, int] = {}  # output channel -> PCA9685 output
        self.events = EventCounter()  # i2c_read_errors, i2c_init_failures, output_errors
        self.on_up: Callable[[], None] | None = None
        self.on_error: Callable[[str], None] | None = None
        self._lock = threading.Lock()  # one bus transaction at a time (reader and writers)
        self._closed = threading.Event()
        self._up = False
        self._next_init = 0.0  # monotonic s of the next init attempt
        self._backoff = self.BACKOFF_S[0]
        self._next_read = 0.0  # monotonic s of the next paced read

    @staticmethod
    def specs() -> list[Spec]:
        """Its ``i2c.*`` parameters of interface_node (the one spec format, heli_msgs_py.spec)."""
        return [
            Spec("i2c.bus", "1", "I2C bus number (/dev/i2c-N) or 'fake' (register-level simulation)", _bus_check, read_only=True),
            Spec("i2c.block_read", True, "3 block reads per sample (false: 18 byte reads as annex II)"),
            Spec("i2c.pca9685_address", 0x40, "PCA9685 7-bit address", in_range(0x03, 0x77), read_only=True),
            Spec("i2c.pwm_hz", 50.0, "servo PWM frequency, Hz", in_range(24.0, 1526.0), read_only=True),
            Spec("i2c.osc_hz", 25e6, "PCA9685 oscillator, Hz (calibrate against a scope)", in_range(1.0e6, 50.0e6), read_only=True),
        ]

    @classmethod
    def from_params(cls, values: Mapping[str, Any], cal: Sen10724Calibration, neutral_frame: Callable[[], Outputs]) -> PiI2CBackend:
        """From interface_node's parameter dict; ``i2c.bus: fake`` simulates the board
        (heli_msgs_py.sen10724_sim through the calibration ``cal``, the rig moving along
        heli_interface.trajectory)."""
        period = 1.0 / float(values["rate_hz"])
        name = str(values["i2c.bus"])
        if name == "fake":
            from heli_interface.i2c_fake import FakeSMBus
            from heli_interface.trajectory import Trajectory
            from heli_msgs_py.sen10724_sim import SimulatedSen10724

            sensor, traj, t0 = SimulatedSen10724(cal, noise_enabled=False), Trajectory(), time.monotonic()
            holder: list[PiI2CBackend] = []
            bus = FakeSMBus(lambda: sensor.sample(holder[0].period_s, *traj.truth(time.monotonic() - t0)))
        else:
            from smbus2 import SMBus

            bus = SMBus(int(name))
        dev = I2CBackend(bus, bool(values["i2c.block_read"]), int(values["i2c.pca9685_address"]), float(values["i2c.pwm_hz"]),
                         float(values["i2c.osc_hz"]))
        b = cls(dev, f"i2c-{name}", neutral_frame, period)
        if name == "fake":
            holder.append(b)
        return b

    @property
    def is_up(self) -> bool:
        """True once the devices are initialised (until the next re-init)."""
        return self._up

    def open(self) -> bool:
        """Initialise the devices if the backoff allows."""
        if self._up:
            return True
        now = time.monotonic()
        if now < self._next_init or self._closed.is_set():
            return False
        try:
            with self._lock:
                self.dev.init()
        except (OSError, RuntimeError) as e:  # I2CDeviceError is a RuntimeError
            self.events.count("i2c_init_failures", str(e))
            self._next_init = now + self._backoff
            self._backoff = min(self._backoff * 2.0, self.BACKOFF_S[1])
            return False
        self._up, self._backoff, self._next_read = True, self.BACKOFF_S[0], time.monotonic()
        if self.on_up:
            self.on_up()
        return True

    def configure(self, values: Mapping[str, Any]) -> None:
        """Live: sample period (``rate_hz``), block or byte reads, PCA9685 outputs."""
        if "rate_hz" in values:
            self.period_s = 1.0 / float(values["rate_hz"])
        if "i2c.block_read" in values:
            self.dev.block_read = bool(values["i2c.block_read"])
        for ch in OUTPUT_CHANNELS:
            if f"{ch}.pca9685_channel" in values:
                self.channels[ch] = int(values[f"{ch}.pca9685_channel"])

    def read(self) -> Sample | None:
        """Wait for the next sample period, then read the three sensors (None on an error)."""
        if not self._up and not self.open():
            self._closed.wait(min(self.period_s, max(0.001, self._next_init - time.monotonic())))
            return None
        wait = self._next_read - time.monotonic()
        if wait > 0 and self._closed.wait(wait):
            return None
        now = time.monotonic()
        self._next_read = max(self._next_read + self.period_s, now)  # periodic; no burst after a late wake-up
        t0 = time.monotonic_ns()
        try:
            with self._lock:
                raw = self.dev.read()
        except OSError as e:
            self.events.count("i2c_read_errors", str(e))
            if self.on_error:
                self.on_error(f"I2C read failed: {e}")
            if self.events["i2c_read_errors"] % self.REINIT_EVERY == 0:
                self._up, self._next_init = False, now  # several errors: re-init the devices
            return None
        return Sample(raw, time.monotonic_ns() - t0)

    def write(self, out: Outputs) -> bool:
        """Pulse widths of the frame to the PCA9685 outputs; False if not initialised or failed."""
        if not self._up:
            return False
        try:
            pulses = pca9685_pulses(out, self.channels)
            with self._lock:
                self.dev.write_pulses(pulses)
            return True
        except (OSError, ValueError, KeyError) as e:
            self.events.count("output_errors", str(e))
            if self.on_error:
                self.on_error(f"PCA9685 write failed: {e}")
            return False

    def neutral(self) -> bool:
        """The fail-safe frame."""
        return self.write(self.neutral_frame())

    def diagnostics(self) -> BackendStatus:
        """Init / read / write error counts."""
        ev = self.events
        vals: dict[str, Any] = {k: v for k, v in ev.items() if k.startswith("i2c_")}
        vals["output_errors"] = ev["output_errors"]
        drops = ev["i2c_read_errors"] + ev["i2c_init_failures"] + ev["output_errors"]
        return BackendStatus(self.bus_name, self._up, "I2C devices not initialised (retrying)", drops, ev["i2c_read_errors"], vals)

    def close(self) -> None:
        """Stop reading, close the bus."""
        self._closed.set()
        self._up = False
        with self._lock:
            self.dev.close()
