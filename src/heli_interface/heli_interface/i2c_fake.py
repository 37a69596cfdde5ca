"""Register-level fake of smbus2's ``SMBus`` with ADXL345, ITG-3200, HMC5843 and PCA9685.

For tests and for running interface_node without hardware (``i2c.bus: fake``). Each
device has a 256-byte register map with its datasheet reset values and behaviour:

- ADXL345: data registers read 0 until POWER_CTL bit 3 (Measure) is set; counts scale
  with DATA_FORMAT range (+-2 g: 256 LSB/g, FULL_RES off); LSB first.
- ITG-3200: counts valid only with DLPF_FS FS_SEL = 3; MSB first.
- HMC5843: data update only in continuous mode (MODE = 0x00; reset value 0x02 = sleep);
  counts scale with the CRB gain (1300 LSB/Ga at gain 1); MSB first.
- PCA9685: PRE_SCALE writable only while MODE1.SLEEP is set; block writes advance the
  register pointer only with MODE1.AI set (otherwise every byte lands in one register).

A new sample (from ``sample_source()``, signed counts in RAW_FIELDS order at the
nominal configuration) is latched whenever the accelerometer's DATAX0 is read, so a
block read or the 18 byte reads of annex II see one consistent sample. Every
transaction is appended to :attr:`log` as (op, address, register, data).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from heli_interface import i2c as r

HMC5843_GAIN_LSB_PER_GA = (1620, 1300, 970, 780, 530, 460, 390, 280)


def _u16(x: int) -> int:
    return int(np.clip(x, -32768, 32767)) & 0xFFFF


class FakeSMBus:
    """smbus2.SMBus look-alike holding four devices."""

    def __init__(self, sample_source: Callable[[], np.ndarray] | None = None, bus: int | str = 1) -> None:
        self.bus = bus
        self.source = sample_source or (lambda: np.zeros(9, dtype=np.int64))
        self.regs: dict[int, list[int]] = {a: [0] * 256 for a in (r.ADXL345_ADDR, r.ITG3200_ADDR, r.HMC5843_ADDR, r.PCA9685_ADDR)}
        a, g, m, p = (self.regs[x] for x in (r.ADXL345_ADDR, r.ITG3200_ADDR, r.HMC5843_ADDR, r.PCA9685_ADDR))
        a[r.ADXL345_DEVID], a[r.ADXL345_BW_RATE] = 0xE5, 0x0A
        g[r.ITG3200_WHO_AM_I] = 0x68
        m[r.HMC5843_CRA], m[r.HMC5843_CRB], m[r.HMC5843_MODE] = 0x10, 0x20, 0x02
        m[0x0A:0x0D] = list(b"H43")
        p[r.PCA9685_MODE1], p[r.PCA9685_MODE2], p[r.PCA9685_PRE_SCALE] = 0x11, 0x04, 0x1E
        self.log: list[tuple[str, int, int, tuple[int, ...]]] = []
        self.samples_latched = 0
        self.fail_reads = 0  # next N transactions raise OSError (fault injection)
        self.closed = False

    # --- smbus2 API ---------------------------------------------------------------
    def _dev(self, addr: int) -> list[int]:
        if self.closed:
            raise OSError(9, "Bad file descriptor")
        if self.fail_reads > 0:
            self.fail_reads -= 1
            raise OSError(121, "Remote I/O error")
        if addr not in self.regs:
            raise OSError(121, f"Remote I/O error (no device at 0x{addr:02x})")
        return self.regs[addr]

    def read_byte_data(self, addr: int, reg: int, force: bool | None = None) -> int:
        d = self._dev(addr)
        self._before_read(addr, reg)
        v = d[reg & 0xFF]
        self.log.append(("read_byte", addr, reg, (v,)))
        return v

    def read_i2c_block_data(self, addr: int, reg: int, length: int, force: bool | None = None) -> list[int]:
        d = self._dev(addr)
        self._before_read(addr, reg)
        v = [d[(reg + i) & 0xFF] for i in range(length)]
        self.log.append(("read_block", addr, reg, tuple(v)))
        return v

    def write_byte_data(self, addr: int, reg: int, value: int, force: bool | None = None) -> None:
        d = self._dev(addr)
        self.log.append(("write_byte", addr, reg, (value,)))
        self._write(addr, d, reg, value)

    def write_i2c_block_data(self, addr: int, reg: int, data: list[int], force: bool | None = None) -> None:
        d = self._dev(addr)
        self.log.append(("write_block", addr, reg, tuple(data)))
        auto_inc = addr != r.PCA9685_ADDR or bool(d[r.PCA9685_MODE1] & r.MODE1_AI)
        for i, v in enumerate(data):
            self._write(addr, d, reg + (i if auto_inc else 0), v)

    def close(self) -> None:
        self.closed = True

    # --- device behaviour -----------------------------------------------------------
    def _write(self, addr: int, d: list[int], reg: int, value: int) -> None:
        reg &= 0xFF
        if addr == r.PCA9685_ADDR and reg == r.PCA9685_PRE_SCALE and not d[r.PCA9685_MODE1] & r.MODE1_SLEEP:
            return  # datasheet: PRE_SCALE writes are blocked unless SLEEP is set
        d[reg] = int(value) & 0xFF

    def _before_read(self, addr: int, reg: int) -> None:
        if addr == r.ADXL345_ADDR and reg == r.ADXL345_DATAX0:
            self._latch(np.asarray(self.source(), dtype=np.int64))

    def _latch(self, raw: np.ndarray) -> None:
        self.samples_latched += 1
        a, g, m = (self.regs[x] for x in (r.ADXL345_ADDR, r.ITG3200_ADDR, r.HMC5843_ADDR))
        if a[r.ADXL345_POWER_CTL] & 0x08:
            shift = a[r.ADXL345_DATA_FORMAT] & 0x03  # +-2/4/8/16 g: 256/128/64/32 LSB/g
            for i in range(3):
                v = _u16(int(raw[i]) >> shift)
                a[r.ADXL345_DATAX0 + 2 * i], a[r.ADXL345_DATAX0 + 2 * i + 1] = v & 0xFF, v >> 8
        else:
            a[r.ADXL345_DATAX0 : r.ADXL345_DATAX0 + 6] = [0] * 6
        fs_ok = (g[r.ITG3200_DLPF_FS] >> 3) & 0x03 == 3
        for i in range(3):
            v = _u16(int(raw[3 + i])) if fs_ok else 0
            g[r.ITG3200_XOUT_H + 2 * i], g[r.ITG3200_XOUT_H + 2 * i + 1] = v >> 8, v & 0xFF
        if m[r.HMC5843_MODE] & 0x03 == 0x00:
            k = HMC5843_GAIN_LSB_PER_GA[(m[r.HMC5843_CRB] >> 5) & 0x07] / 1300.0
            for i in range(3):
                v = _u16(round(int(raw[6 + i]) * k))
                m[r.HMC5843_XOUT_H + 2 * i], m[r.HMC5843_XOUT_H + 2 * i + 1] = v >> 8, v & 0xFF

    # --- inspection -------------------------------------------------------------------
    def pca9685_off_ticks(self, channel: int) -> int:
        """OFF count of a PCA9685 channel (ON assumed 0)."""
        p = self.regs[r.PCA9685_ADDR]
        base = r.PCA9685_LED0_ON_L + 4 * channel
        return p[base + 2] | ((p[base + 3] & 0x0F) << 8)

    def pca9685_pulse_us(self, channel: int, osc_hz: float = 25e6) -> float:
        """Pulse width of a channel from the register state (prescale included)."""
        p = self.regs[r.PCA9685_ADDR]
        f = osc_hz / (4096.0 * (p[r.PCA9685_PRE_SCALE] + 1))
        return self.pca9685_off_ticks(channel) / 4096.0 / f * 1e6
