"""Wire format of tables 3.1 / 3.2 (no ROS)."""

import numpy as np
import pytest

from heli_interface.actuators import DEFAULT_WIRE_ORDER
from heli_interface.firmware_emulator import CORRUPTIONS, corrupt
from heli_interface.protocol import CommandFormat, LineFramer, ParseError, format_field, format_sample, parse_sample


def test_signed_and_unsigned_lines_give_the_same_counts():
    raw = np.array([-5, 300, -32768, 32767, -1, 0, 120, -450, 7])
    signed = format_sample(raw)
    unsigned = format_sample(raw, unsigned=True)
    assert signed == b"-5,300,-32768,32767,-1,0,120,-450,7\n"
    assert unsigned == b"65531,300,32768,32767,65535,0,120,65086,7\n"
    assert np.array_equal(parse_sample(signed), raw)
    assert np.array_equal(parse_sample(unsigned), raw)
    assert np.array_equal(parse_sample(b" 1, 2,3 ,4,5,6,7,8,9\r\n"), np.arange(1, 10))


@pytest.mark.parametrize(
    ("line", "kind"),
    [
        (b"", "empty"),
        (b"1,2,3,4,5,6,7,8\n", "field_count"),
        (b"1,2,3,4,5,6,7,8,9,10\n", "field_count"),
        (b"1,2,3,4,x5,6,7,8,9\n", "non_numeric"),
        (b"1,2,3,4,5.5,6,7,8,9\n", "non_numeric"),
        (b"1,2,3,4,,6,7,8,9\n", "non_numeric"),
        (b"1,2,3,4,70000,6,7,8,9\n", "out_of_range"),
        (b"1,2,3,4,-40000,6,7,8,9\n", "out_of_range"),
        (b"1,2,\xff3,4,5,6,7,8,9\n", "garbage"),
        (b"1,2,\x013,4,5,6,7,8,9\n", "garbage"),
        (b"1," * 100 + b"1\n", "overlong"),
    ],
)
def test_malformed_lines_are_rejected_with_a_kind(line, kind):
    with pytest.raises(ParseError) as e:
        parse_sample(line)
    assert e.value.kind == kind
    assert e.value.reason


def test_emulator_corruptions_are_always_invalid():
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(600):
        raw = rng.integers(-32768, 32768, 9)
        bad, kind = corrupt(format_sample(raw, unsigned=bool(rng.integers(2))), rng)
        seen.add(kind)
        framer = LineFramer()
        lines = framer.feed(bad)
        assert len(lines) + framer.overlong == 1  # one framed line (or one overlong drop) per corrupted line
        for ln in lines:
            with pytest.raises(ParseError):
                parse_sample(ln)
    assert seen == set(CORRUPTIONS)


def test_framer_handles_partial_and_overlong_runs():
    f = LineFramer(max_len=20)
    assert f.feed(b"1,2,3") == []
    assert f.feed(b",4\n5,6") == [b"1,2,3,4"]
    assert f.feed(b"x" * 30) == []  # > max_len without newline: dropped
    assert f.overlong == 1
    assert f.feed(b"yy\n7,8\n") == [b"7,8"]  # the tail of the overlong run is discarded too
    assert f.overlong == 1


def test_command_fields_fixed_width_and_order():
    fmt = CommandFormat(DEFAULT_WIRE_ORDER)
    vals = {"esc": 0.0, "collective_servo": 50.0, "lateral_servo": 7.256, "longitudinal_servo": 123.0, "tail_servo": -3.0}
    line = fmt.format(vals)
    assert line == b"00.0050.0007.2699.9900.00\n"
    back = fmt.parse(line)
    assert back["lateral_servo"] == pytest.approx(7.26)
    assert back["longitudinal_servo"] == 99.99  # clamped to the dd.dd range
    other = CommandFormat(tuple(reversed(DEFAULT_WIRE_ORDER)), separator=",")
    assert other.format(vals) == b"00.00,99.99,07.26,50.00,00.00\n"
    with pytest.raises(ValueError):
        fmt.parse(b"00.0050.0007.2699.99\n")
    with pytest.raises(ValueError):
        format_field(float("nan"))
    with pytest.raises(KeyError):
        fmt.format({"esc": 1.0})
