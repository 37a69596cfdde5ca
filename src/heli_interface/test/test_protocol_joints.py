"""Trailing ADC fields of the sample line (issue 23) and the joint reader behind them."""

from __future__ import annotations

import math

import pytest

from heli_interface.protocol import ParseError, format_sample, parse_sample, parse_sample_fields
from heli_msgs_py import joints
from heli_msgs_py.joint_reader import JointReader

RAW = [1, -2, 3, 4, 5, 6, 7, 8, 9]


def test_round_trip_with_adc_fields() -> None:
    line = format_sample(RAW, adc=[512, 100, 1023])
    raw, adc = parse_sample_fields(line, 3)
    assert list(raw) == RAW and adc == (512, 100, 1023)


def test_nine_fields_accepted_while_configured_and_old_parser_unchanged() -> None:
    raw, adc = parse_sample_fields(format_sample(RAW), 2)
    assert list(raw) == RAW and adc == ()
    with pytest.raises(ParseError) as e:
        parse_sample(format_sample(RAW, adc=[5]))  # joint_fields 0: a trailing field is a bad line, as before
    assert e.value.kind == "field_count"


@pytest.mark.parametrize(("adc", "n", "kind"), [([1024], 1, "out_of_range"), ([-1], 1, "out_of_range"), ([5, 6], 1, "field_count"),
                                                 (["x1"], 1, "non_numeric")])
def test_bad_adc_fields(adc, n, kind) -> None:
    line = (",".join([*map(str, RAW), *map(str, adc)]) + "\n").encode()
    with pytest.raises(ParseError) as e:
        parse_sample_fields(line, n)
    assert e.value.kind == kind


def test_reader_leaves_faults_out_and_warns() -> None:
    vals = {s.name: s.default for s in joints.specs()}
    r = JointReader(joints.config_from_values(vals, 3))
    names, rad = r.read([512, 512, 512])
    assert names == ["gimbal_pitch", "gimbal_roll", "gimbal_yaw"] and all(abs(a) < math.radians(0.3) for a in rad)
    level, _, _ = r.health()
    assert level == "OK"
    names, _ = r.read([512, 0, 512])
    assert names == ["gimbal_pitch", "gimbal_yaw"]
    level, msg, values = r.health()
    assert level == "WARN" and "gimbal_roll.rail" in msg and values["faults.gimbal_roll.rail"] == 1
    assert r.read([512]) == ([], []) and r.counts["missing"] == 1


def test_no_joints_configured_reads_nothing() -> None:
    r = JointReader(joints.JointConfig())
    assert r.read([1, 2, 3]) == ([], []) and not r.counts
