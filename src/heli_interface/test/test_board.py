"""The rig firmware's '#' lines (heli_interface.board) through the serial backend, the re-arm
line, and the actuator map's inverse (firmware in the loop reads pulses back as U). No ROS."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from heli_interface import actuators as act
from heli_interface.board import BOARD_LINE_MAX, BoardState, board_health, is_board_line, key_values
from heli_interface.protocol import REARM_LINE, CommandFormat, format_sample, parse_sample
from heli_interface.serial_backend import SerialBackend, SerialLink
from heli_msgs_py import actuator_limits
from heli_msgs_py.channels import ACTUATOR_CHANNELS

MAPPER = act.from_params({}, actuator_limits.load())
BOOT = b"#HELI_RIG fw=1.2.3 mcu=atmega2560 f_cpu=16000000 proto=1 reset=wdt"
LATCHED = b"#STATUS t=120 state=latched since=7 good=40 bad=3 rearms=1 wdt=1 esc_us=1000 cause=timeout"
ARMED = b"#STATUS t=150 state=armed since=0 good=70 bad=3 rearms=2 wdt=0 esc_us=1230 cause=none future=1"


RAW = np.array([-300, 5, 260, 1234, -2, -32768, 400, -7, 32767])


class FakeSerial:
    """Bytes in (``data``), lines written kept (``written``): the part of pyserial the link uses."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.written: list[bytes] = []

    in_waiting = property(lambda self: len(self.data))

    def read(self, n: int) -> bytes:
        out, self.data[:] = bytes(self.data[:n]), self.data[n:]
        return out

    def write(self, b: bytes) -> int:
        self.written.append(bytes(b))
        return len(b)

    def reset_input_buffer(self) -> None: ...
    def flush(self) -> None: ...
    def close(self) -> None: ...


def rig() -> tuple[SerialBackend, FakeSerial]:
    port = FakeSerial()
    return SerialBackend(SerialLink("/dev/fake", factory=lambda *_: port), MAPPER.neutral), port


def drain(b: SerialBackend, n: int = 6) -> list:
    return [s for s in (b.read() for _ in range(n)) if s is not None]


def test_rearm_line_and_board_prefix_cannot_be_a_sample():
    assert REARM_LINE == b"#ARM" and not REARM_LINE.endswith(b"\n")
    assert is_board_line(REARM_LINE) and is_board_line(BOOT) and not is_board_line(format_sample(RAW))
    for line in (BOOT, LATCHED, REARM_LINE):
        with pytest.raises(ValueError):
            parse_sample(line)  # no '#' line is a valid sample (so no sample line starts with '#')
    assert key_values("a=1 junk b= =3 c=x=y") == {"a": "1", "b": "", "c": "x=y"}
    assert len(b"#STATUS t=4294967295 state=latched since=4294967295 good=4294967295 bad=4294967295 "
               b"rearms=4294967295 wdt=1 esc_us=2000 cause=timeout") < BOARD_LINE_MAX


def test_board_lines_are_state_not_parse_errors():
    b, port = rig()
    b.open()
    port.data += BOOT + b"\n" + format_sample(RAW) + LATCHED + b"\r\n" + b"#OK JOINTS 2\n#ERR bad joints\n#WHAT 1\n"
    port.data += format_sample(RAW, unsigned=True)
    samples = drain(b)
    assert len(samples) == 2 and all(np.array_equal(s.raw, RAW) for s in samples)
    st = b.diagnostics()
    assert st.values["parse_errors"] == 0 and st.dropped_inputs == 0 and st.drops == 0
    bd = st.board
    assert bd is not None and bd.known and bd.version == "1.2.3" and bd.reset_cause == "wdt"
    assert (bd.state, bd.cause, bd.good, bd.bad, bd.rearms, bd.wdt, bd.esc_us) == ("latched", "timeout", 40, 3, 1, True, 1000)
    assert bd.errors == 1 and bd.unknown == 1 and bd.replies[-1] == "#ERR bad joints"
    assert st.values["board.state"] == "latched" and st.values["board.bad"] == 3
    assert board_health(bd, arm_sent=False) == ("WARN", "board latched: waiting for arm (cause=timeout)")
    port.data += ARMED + b"\n"  # an unknown key (future=1) is ignored
    drain(b, 2)
    assert bd.state == "armed" and bd.armed_seen and bd.good == 70 and board_health(bd, False)[0] == "OK"
    port.data += LATCHED + b"\n"  # latched again after it had been armed: the board tripped itself
    drain(b, 2)
    level, msg = board_health(bd, False)
    assert level == "ERROR" and "after it was armed" in msg


def test_board_without_hash_lines_reports_nothing():
    b, port = rig()
    b.open()
    port.data += format_sample(RAW) * 3
    assert len(drain(b)) == 3
    st = b.diagnostics()
    assert st.board is None and not any(k.startswith("board") for k in st.values)
    assert board_health(BoardState(), False) is None


def test_arm_writes_the_rearm_line_only_when_asked_and_reconnect_forgets_armed_seen():
    b, port = rig()
    b.open()
    port.data += BOOT + b"\n" + ARMED + b"\n"
    drain(b, 2)
    assert port.written == []  # opening and reading never arm the board
    assert b.arm() and port.written == [REARM_LINE + b"\n"] and b.diagnostics().values["board.arms_sent"] == 1
    assert b.board.armed_seen
    b.board.reset_link()  # the link came up again: what the board says counts afresh
    assert not b.board.known and not b.board.armed_seen
    port.data += LATCHED + b"\n"
    drain(b, 2)
    assert board_health(b.board, False)[0] == "WARN"  # latched, not armed since this connect


def test_inverse_is_the_exact_inverse_of_map_inside_the_travel():
    lo, hi = np.array(actuator_limits.load().lo), np.array(actuator_limits.load().hi)
    grid = [np.linspace(lo[i], hi[i], 7) for i in range(len(ACTUATOR_CHANNELS))]
    for u in itertools.islice(itertools.product(*grid), 0, None, 13):
        for thr in (0.0, 0.37, 1.0):
            out = MAPPER.map(u, thr)
            assert not out.clamped
            got_u, got_thr = MAPPER.inverse(out.pulse_us)
            assert got_u == pytest.approx(np.array(u), abs=1e-12) and got_thr == pytest.approx(thr, abs=1e-12)
    # through the wire: dd.dd percent -> pulse_us = 1000 + 10 * percent (the firmware's rule)
    out = MAPPER.map([0.3, -0.7, 0.55, -0.1], 0.5)
    line = CommandFormat(tuple(act.DEFAULT_WIRE_ORDER)).format(out.percent)
    pct = CommandFormat(tuple(act.DEFAULT_WIRE_ORDER)).parse(line)
    u, thr = MAPPER.inverse({c: 1000.0 + 10.0 * p for c, p in pct.items()})
    step_u = 0.005 * 180.0 / 100.0 / 40.0  # half a wire quantum (0.01 %) in U
    assert u == pytest.approx([0.3, -0.7, 0.55, -0.1], abs=step_u) and thr == pytest.approx(0.5, abs=5e-5)


def test_inverse_beyond_the_end_stops_and_non_finite():
    u, thr = MAPPER.inverse({**MAPPER.neutral().pulse_us, "collective_servo": 2000.0, "esc": 2500.0})
    assert u[0] == pytest.approx(actuator_limits.load().hi[0]) and thr == 1.0
    u, _ = MAPPER.inverse(MAPPER.neutral().pulse_us)
    assert np.all(u == 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        MAPPER.inverse({**MAPPER.neutral().pulse_us, "tail_servo": float("nan")})
