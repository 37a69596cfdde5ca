"""Actuator limits: one source of truth for interface and plant (heli_msgs_py.actuator_limits)."""

import math
from pathlib import Path

import pytest
import yaml

from heli_msgs_py import actuator_limits as al
from heli_msgs_py.channels import ACTUATOR_CHANNELS

SOURCE_FILE = Path(__file__).resolve().parents[1] / "config" / al.FILE_NAME


def _section() -> dict:
    return yaml.safe_load(SOURCE_FILE.read_text())["actuator_limits"]


def test_installed_file_is_found_and_equals_the_source_copy():
    f = al.default_file()
    assert f.exists()
    assert "share" in f.parts, f"expected the installed share/heli_msgs_py/config copy, got {f}"
    assert yaml.safe_load(f.read_text()) == yaml.safe_load(SOURCE_FILE.read_text())


def test_limits_follow_from_the_servo_travel():
    lim = al.load()
    sec = _section()
    for i, c in enumerate(ACTUATOR_CHANNELS):
        e = sec[c]
        ends = sorted(((e["min_deg"] - e["centre_deg"]) / e["gain_deg"], (e["max_deg"] - e["centre_deg"]) / e["gain_deg"]))
        assert lim.lo[i] == pytest.approx(ends[0])
        assert lim.hi[i] == pytest.approx(ends[1])
        assert lim.lo[i] < 0.0 < lim.hi[i], "U = 0 (servo centre) must be inside the travel"
        t = lim.travel[c]
        assert t.angle_deg(lim.hi[i]) in (pytest.approx(e["min_deg"]), pytest.approx(e["max_deg"]))
        assert t.angle_deg(1e300) in (e["min_deg"], e["max_deg"])
    assert lim.as_dict()["collective"] == (lim.lo[0], lim.hi[0])


def test_saturate_clamps_and_names_the_channels():
    lim = al.load()
    u, hit = lim.saturate([0.0, 0.0, 0.0, 0.0])
    assert u == (0.0, 0.0, 0.0, 0.0) and hit == ()
    u, hit = lim.saturate([1e300, -1e300, 0.5 * lim.hi[2], 1e3])
    assert u == (lim.hi[0], lim.lo[1], 0.5 * lim.hi[2], lim.hi[3])
    assert hit == ("collective", "lateral", "pedal")
    for bad in ([math.nan, 0, 0, 0], [0, math.inf, 0, 0], [0, 0, 0]):
        with pytest.raises(ValueError):
            lim.saturate(bad)


def test_negative_gain_flips_the_range():
    sec = _section()
    sec["pedal"] = dict(sec["pedal"], gain_deg=-20.0, min_deg=70.0, max_deg=130.0, centre_deg=90.0)
    lim = al.from_mapping(sec)
    assert lim.lo[3] == pytest.approx(-2.0) and lim.hi[3] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "change, reason",
    [
        ({"min_deg": 100.0}, "min_deg <= centre_deg"),
        ({"max_deg": 200.0}, "max_deg <= 180"),
        ({"gain_deg": 0.0}, "gain_deg"),
        ({"gain_deg": math.inf}, "finite"),
        ({"centre_deg": "90"}, "number"),
        ({"extra": 1.0}, "keys"),
    ],
)
def test_bad_travel_is_rejected_with_a_reason(change, reason):
    sec = _section()
    sec["lateral"] = dict(sec["lateral"], **change)
    with pytest.raises(al.LimitsError, match=reason):
        al.from_mapping(sec)


def test_bad_files_name_the_file(tmp_path):
    sec = _section()
    del sec["pedal"]
    p = tmp_path / "lim.yaml"
    p.write_text(yaml.safe_dump({"actuator_limits": sec}))
    with pytest.raises(al.LimitsError, match=r"lim\.yaml.*missing \['pedal'\]"):
        al.load(p)
    p.write_text("other: 1\n")
    with pytest.raises(al.LimitsError, match="missing section"):
        al.load(p)
    sec = _section()
    sec["lateral"]["servo"] = sec["collective"]["servo"]
    p.write_text(yaml.safe_dump({"actuator_limits": sec}))
    with pytest.raises(al.LimitsError, match="own servo"):
        al.load(p)
