"""The rig backend role (heli_interface.backend): registry and backend.type, and one contract
run on every implementation (serial on a fake port, i2c on the register-level fake bus); the
serial link's error reports and reopen with backoff. No ROS."""

from __future__ import annotations

import time

import numpy as np
import pytest

from heli_interface import actuators as act
from heli_interface.backend import BackendTypeError, RigBackend, Sample, all_specs, backend_class, make_backend, types
from heli_interface.i2c import PCA9685_ADDR, PCA9685_LED0_ON_L, PiI2CBackend
from heli_interface.protocol import CommandFormat, format_sample
from heli_interface.serial_backend import SerialBackend, SerialLink
from heli_msgs_py import actuator_limits
from heli_msgs_py.sen10724 import Sen10724Calibration
from heli_msgs_py.spec import missing_ranges

MAPPER = act.from_params({}, actuator_limits.load())
RAW = np.array([-300, 5, 260, 1234, -2, -32768, 400, -7, 32767])
I2C_VALUES = {"rate_hz": 200.0, "i2c.bus": "fake", "i2c.block_read": True, "i2c.pca9685_address": PCA9685_ADDR,
              "i2c.pwm_hz": 50.0, "i2c.osc_hz": 25e6,
              **{f"{ch}.pca9685_channel": i for i, ch in enumerate(act.OUTPUT_CHANNELS)}}


class FakeSerial:
    """pyserial look-alike: queued sample lines in, written command lines kept; reads / writes fail on demand."""

    def __init__(self, data: bytes = b"") -> None:
        self.data = bytearray(data)
        self.fail_read = False
        self.fail_write = False
        self.written: list[bytes] = []
        self.closed = False

    def reset_input_buffer(self) -> None:
        pass

    @property
    def in_waiting(self) -> int:
        if self.fail_read:
            raise OSError(5, "Input/output error")
        return len(self.data)

    def read(self, n: int) -> bytes:
        out, self.data[:] = bytes(self.data[:n]), self.data[n:]
        return out

    def write(self, b: bytes) -> int:
        if self.fail_write:
            raise OSError(5, "write failed")
        self.written.append(bytes(b))
        return len(b)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True


def serial_rig() -> tuple[SerialBackend, FakeSerial]:
    port = FakeSerial()
    return SerialBackend(SerialLink("/dev/fake", factory=lambda *_: port), MAPPER.neutral), port


def i2c_rig() -> tuple[PiI2CBackend, object]:
    b = make_backend("i2c", I2C_VALUES, Sen10724Calibration(), MAPPER.neutral)
    b.dev.bus.source = lambda: RAW  # the fake board's next sample
    return b, b.dev.bus


def feed(kind: str, dev) -> None:
    """One raw sample available at the device."""
    if kind == "serial":
        dev.data += format_sample(RAW)


def sent(kind: str, dev) -> dict[str, float]:
    """The last frame the device got: wire percent (serial) or PCA9685 OFF ticks (i2c) per output channel."""
    if kind == "serial":
        return CommandFormat(tuple(act.DEFAULT_WIRE_ORDER)).parse(dev.written[-1])
    regs = dev.regs[PCA9685_ADDR]
    return {ch: (regs[PCA9685_LED0_ON_L + 4 * i + 2] | regs[PCA9685_LED0_ON_L + 4 * i + 3] << 8)
            for i, ch in enumerate(act.OUTPUT_CHANNELS)}


RIGS = {"serial": serial_rig, "i2c": i2c_rig}


def test_registry_and_backend_type():
    """backend.type names come from the entry-point group heli_rig.backends; each class has specs() of its own keys."""
    assert {"serial", "i2c"} <= set(types()) and types()[0] == "serial"
    assert set(RIGS) <= set(types())  # every in-repo implementation runs the contract below
    for kind in types():
        cls = backend_class(kind)
        names = [sp.name for sp in cls.specs()]
        assert names and all(n.startswith(kind + ".") for n in names), kind  # a backend declares only <type>.* keys
        assert not missing_ranges(cls.specs()), kind
    assert [sp.name for sp in all_specs()] == [n for k in types() for n in (sp.name for sp in backend_class(k).specs())]
    with pytest.raises(BackendTypeError, match=r"backend\.type must be one of .*'serial'.*got 'spi'"):
        make_backend("spi", {}, Sen10724Calibration(), MAPPER.neutral)


@pytest.mark.parametrize("kind", sorted(RIGS))
def test_backend_contract(kind):
    b, dev = RIGS[kind]()
    assert isinstance(b, RigBackend) and b.type_name == kind
    ups: list[bool] = []
    errors: list[str] = []
    b.on_up, b.on_error = lambda: ups.append(True), errors.append
    assert not b.is_up and b.diagnostics().up is False
    assert b.open() and b.is_up and ups == [True]  # on_up once, before the first sample
    feed(kind, dev)
    s = None
    deadline = time.monotonic() + 5.0
    while s is None and time.monotonic() < deadline:
        s = b.read()
    assert isinstance(s, Sample) and np.array_equal(s.raw, RAW) and s.read_ns >= 0
    frame = MAPPER.map([0.01, 0.3, -0.2, 0.1], 0.5)
    for send, want in ((lambda: b.write(frame), frame), (b.neutral, MAPPER.neutral())):
        assert send()
        got = sent(kind, dev)
        if kind == "serial":
            assert got == pytest.approx(want.percent, abs=0.006)  # dd.dd fields
        else:
            tick_us = 1e6 / (b.dev.pwm_hz_actual * 4096.0)
            assert all(abs(got[ch] * tick_us - want.pulse_us[ch]) <= tick_us for ch in act.OUTPUT_CHANNELS)
    st = b.diagnostics()
    assert st.up and st.hardware_id in ("/dev/fake", "i2c-fake") and st.drops == 0 and errors == []
    b.close()
    assert not b.is_up and b.read() is None


def test_serial_bad_lines_are_counted_and_skipped():
    b, port = serial_rig()
    b.open()
    port.data += b"garbage\n" + format_sample(RAW)
    got = [b.read() for _ in range(3)]
    samples = [s for s in got if s is not None]
    assert len(samples) == 1 and np.array_equal(samples[0].raw, RAW)
    st = b.diagnostics()
    assert st.dropped_inputs == 1 and st.values["parse_errors"] == 1 and st.drops == 1 and "last_parse_error" in st.values


def test_serial_channel_order_acts_live():
    b, port = serial_rig()
    b.open()
    order = list(reversed(act.DEFAULT_WIRE_ORDER))
    b.configure({"serial.channel_order": order, "serial.separator": ";"})
    frame = MAPPER.map([0.0, 0.3, 0.0, 0.0], 0.25)
    assert b.write(frame)
    assert CommandFormat(tuple(order), ";").parse(port.written[-1]) == pytest.approx(frame.percent, abs=0.006)


def test_i2c_paces_reads_at_rate_hz_and_reinits_after_read_errors():
    b, bus = i2c_rig()
    errors: list[str] = []
    ups: list[bool] = []
    b.on_error, b.on_up = errors.append, lambda: ups.append(True)
    b.configure({"rate_hz": 100.0})
    assert b.open()
    t0 = time.monotonic()
    n = sum(b.read() is not None for _ in range(6))
    assert n == 6 and time.monotonic() - t0 >= 5 * 0.01 * 0.9  # host-paced: one read per 10 ms period

    def broken(*_a):
        raise OSError(121, "Remote I/O error")

    bus.read_i2c_block_data = broken
    for _ in range(b.REINIT_EVERY):
        assert b.read() is None
    assert len(errors) == b.REINIT_EVERY and "I2C read failed" in errors[0]
    assert not b.is_up and b.diagnostics().values["i2c_read_errors"] == b.REINIT_EVERY
    assert "not initialised" in b.diagnostics().down_message
    del bus.read_i2c_block_data  # the bus answers again: the next read re-inits (on_up again) and reads
    s = None
    deadline = time.monotonic() + 5.0
    while s is None and time.monotonic() < deadline:
        s = b.read()
    assert s is not None and b.is_up and len(ups) == 2


# SerialLink: read and write errors reach on_error (the fail-safe's link-error trigger), reopen with backoff
def make(ports: list[FakeSerial], t: list[int]) -> tuple[SerialLink, list[str]]:
    errors: list[str] = []
    link = SerialLink("/dev/fake", factory=lambda *_: ports.pop(0), clock=lambda: t[0])
    link.on_error = errors.append
    return link, errors


def test_read_error_reports_once_then_reopens_after_backoff():
    p1, p2 = FakeSerial(b"1,2,3,4,5,6,7,8,9\n"), FakeSerial(b"9,8,7,6,5,4,3,2,1\n")
    t = [0]
    link, errors = make([p1, p2], t)
    reopened: list[bool] = []
    link.on_reopen = lambda: reopened.append(True)
    assert [ln.data for ln in link.poll()] == [b"1,2,3,4,5,6,7,8,9"]
    p1.fail_read = True
    assert link.poll() == [] and not link.is_open and p1.closed
    assert len(errors) == 1 and "lost" in errors[0] and link.events["disconnects"] == 1
    assert link.poll() == [] and not link.is_open  # backoff not over: no reopen, no second error
    t[0] += int(0.06e9)
    assert [ln.data for ln in link.poll()] == [b"9,8,7,6,5,4,3,2,1"] and reopened == [True]
    assert len(errors) == 1


def test_write_error_is_reported_and_a_closed_port_drops_the_line():
    p = FakeSerial()
    t = [0]
    link, errors = make([p], t)
    assert link.try_open()
    assert link.write_line(b"00.0050.0050.0050.0050.00\n") and p.written
    p.fail_write = True
    assert not link.write_line(b"x\n")
    assert link.events["tx_errors"] == 1 and len(errors) == 1 and "write failed" in errors[0]
    link.close()
    assert not link.write_line(b"y\n") and link.events["tx_dropped"] == 1 and len(errors) == 1
