"""I2C backend against a register-level fake of smbus2 (ADXL345, ITG-3200, HMC5843, PCA9685)."""

import numpy as np
import pytest

from heli_interface import i2c as r
from heli_interface.i2c import I2CBackend, I2CDeviceError
from heli_interface.i2c_fake import FakeSMBus

SAMPLE = np.array([-300, 5, 260, 1234, -2, -32768, 400, -7, 32767])


def backend(block_read=True, source=lambda: SAMPLE):
    bus = FakeSMBus(source)
    return bus, I2CBackend(bus, block_read=block_read, sleep=lambda s: None)


def test_init_writes_match_the_datasheets():
    bus, b = backend()
    b.init()
    writes = [(a, reg, v[0]) for op, a, reg, v in bus.log if op == "write_byte"]
    assert writes == [
        (0x53, 0x31, 0x00),
        (0x53, 0x2C, 0x0A),
        (0x53, 0x2D, 0x08),  # ADXL345: +-2 g, 100 Hz, Measure (bit 3)
        (0x68, 0x3E, 0x01),
        (0x68, 0x15, 0x00),
        (0x68, 0x16, 0x1B),  # ITG-3200: PLL, 1 kHz, FS_SEL 3 + DLPF 42 Hz
        (0x1E, 0x00, 0x18),
        (0x1E, 0x01, 0x20),
        (0x1E, 0x02, 0x00),  # HMC5843: 50 Hz, gain 1, continuous
        (0x40, 0x00, 0x10),
        (0x40, 0xFE, 121),
        (0x40, 0x01, 0x04),
        (0x40, 0x00, 0x20),
        (0x40, 0x00, 0xA0),  # PCA9685
    ]
    reads = [(a, reg) for op, a, reg, _ in bus.log if op.startswith("read")]
    assert reads == [(0x53, 0x00), (0x68, 0x00), (0x1E, 0x0A)]  # identities checked first
    assert bus.regs[0x40][0xFE] == 121  # prescale accepted because SLEEP was set


def test_read_sequence_and_byte_order():
    for block in (True, False):
        bus, b = backend(block_read=block)
        b.init()
        n0 = len(bus.log)
        got = b.read()
        assert np.array_equal(got, SAMPLE)
        reads = [(op, a, reg) for op, a, reg, _ in bus.log[n0:]]
        if block:
            assert reads == [("read_block", 0x53, 0x32), ("read_block", 0x68, 0x1D), ("read_block", 0x1E, 0x03)]
        else:
            assert len(reads) == 18 and reads[0] == ("read_byte", 0x53, 0x32) and reads[6] == ("read_byte", 0x68, 0x1D)
            assert bus.samples_latched == 1  # one consistent sample for all 18 byte reads
    a = bus.regs[0x53]
    assert (a[0x32], a[0x33]) == (-300 & 0xFF, (-300 & 0xFFFF) >> 8)  # ADXL345 LSB first
    g = bus.regs[0x68]
    assert (g[0x1D], g[0x1E]) == (1234 >> 8, 1234 & 0xFF)  # ITG-3200 MSB first


def test_without_init_the_devices_do_not_measure():
    _, b = backend()
    got = b.read()
    assert np.all(got[0:3] == 0)  # ADXL345 in standby
    assert np.all(got[3:6] == 0)  # ITG-3200 FS_SEL != 3 -> not the 14.375 LSB scale
    assert np.all(got[6:9] == 0)  # HMC5843 in sleep mode


def test_missing_or_wrong_device_raises():
    bus, b = backend()
    bus.regs[0x53][0x00] = 0x00
    with pytest.raises(I2CDeviceError, match="ADXL345"):
        b.init()
    bus2, b2 = backend()
    del bus2.regs[0x1E]
    with pytest.raises(OSError):
        b2.init()


def test_pulse_widths_land_in_pca9685_registers():
    bus, b = backend()
    b.init()
    b.write_pulses({0: 1500.0, 4: 1000.0, 15: 2000.0})
    for ch, us in ((0, 1500.0), (4, 1000.0), (15, 2000.0)):
        assert bus.pca9685_pulse_us(ch) == pytest.approx(us, abs=20000 / 4096)  # one tick = 4.9 us at 50 Hz
        base = r.PCA9685_LED0_ON_L + 4 * ch
        assert bus.regs[0x40][base : base + 2] == [0, 0]
    assert bus.pca9685_off_ticks(0) == b.ticks(1500.0) == 307


def test_pca9685_needs_auto_increment_for_block_writes():
    bus = FakeSMBus()
    b = I2CBackend(bus, sleep=lambda s: None)
    b.write_pulses({0: 1500.0})  # not initialised: MODE1 reset value has AI off
    assert bus.pca9685_off_ticks(0) == 0
