"""perf_spec: the spec file's schema and the judgement of steps against it (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from heli_bringup import metrics as M
from heli_bringup import perf_spec as P

AXIS = {"overshoot_pct": 10.0, "settling_s": 2.5, "settling_band_pct": 5.0, "ess_deg": 0.3}


def _doc(**over) -> dict:
    d = {"roll": dict(AXIS), "pitch": dict(AXIS), "yaw": dict(AXIS), "gain_margin_db": 6.0, "phase_margin_deg": 45.0}
    d.update(over)
    return d


def _write(tmp_path, doc, name="spec.yaml"):
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc))
    return p


def test_default_file_is_the_issue_spec_on_every_axis():
    s = P.load_default_spec()
    assert P.default_spec_path().name == "spec_default.yaml"
    assert set(s.axes) == {"roll", "pitch", "yaw"}
    for a in s.axes.values():
        assert (a.overshoot_pct, a.settling_s, a.settling_band_pct, a.ess_deg) == (10.0, 2.5, 5.0, 0.3)
        assert a.band == pytest.approx(0.05)
    assert (s.gain_margin_db, s.phase_margin_deg) == (6.0, 45.0)


def test_round_trip_through_to_dict(tmp_path):
    s = P.load_spec(_write(tmp_path, _doc(description="x")))
    assert P.spec_from_dict(s.to_dict()) == P.PerfSpec(s.axes, 6.0, 45.0, "x")


def test_an_axis_left_out_is_not_judged(tmp_path):
    d = _doc()
    del d["roll"]
    s = P.load_spec(_write(tmp_path, d))
    assert set(s.axes) == {"pitch", "yaw"}


@pytest.mark.parametrize(("doc", "key"), [
    (_doc(rol=AXIS), "rol: unknown key"),
    (_doc(pitch={**AXIS, "overshoot": 5.0}), "pitch.overshoot: unknown key"),
    (_doc(yaw={k: v for k, v in AXIS.items() if k != "ess_deg"}), "yaw.ess_deg: missing"),
    (_doc(roll={**AXIS, "settling_s": "fast"}), "roll.settling_s: expected a number"),
    (_doc(roll={**AXIS, "ess_deg": True}), "roll.ess_deg: expected a number"),
    (_doc(roll={**AXIS, "overshoot_pct": -1.0}), "roll.overshoot_pct: must be >= 0"),
    (_doc(pitch={**AXIS, "settling_band_pct": 0.0}), "pitch.settling_band_pct: must be > 0"),
    (_doc(pitch={**AXIS, "settling_band_pct": 150.0}), "pitch.settling_band_pct: must be <= 100"),
    (_doc(gain_margin_db=float("nan")), "gain_margin_db: must be finite"),
    (_doc(phase_margin_deg=float("inf")), "phase_margin_deg: must be finite"),
    (_doc(phase_margin_deg=-3), "phase_margin_deg: must be >= 0"),
    (_doc(roll=[1, 2]), "roll: expected a mapping"),
    (_doc(description=3), "description: expected a string"),
    ({"roll": AXIS, "phase_margin_deg": 45.0}, "gain_margin_db: missing"),
    ({"gain_margin_db": 6.0, "phase_margin_deg": 45.0}, "no axis"),
])
def test_bad_specs_are_refused_naming_the_key(tmp_path, doc, key):
    p = _write(tmp_path, doc)
    with pytest.raises(ValueError) as e:
        P.load_spec(p)
    msg = str(e.value)
    assert key in msg and str(p) in msg and "\n" not in msg


@pytest.mark.parametrize("text", ["", "- 1\n- 2\n", "roll: {overshoot_pct: [\n", "a: &x 1\nb: *x\n"])
def test_not_a_spec_mapping_is_one_line(tmp_path, text):
    with pytest.raises(ValueError) as e:
        P.load_spec(_write(tmp_path, text))
    assert "\n" not in str(e.value)


def test_missing_file_is_one_line_naming_it(tmp_path):
    with pytest.raises(ValueError, match=r"missing\.yaml: no such file"):
        P.load_spec(tmp_path / "missing.yaml")


def _response(t, t0, A, zeta, wn, offset=0.0):
    """Second-order step response from 0 to A at t0 (+ a constant output offset after t0)."""
    tt = np.clip(t - t0, 0.0, None)
    wd = wn * math.sqrt(1 - zeta**2)
    y = A * (1 - np.exp(-zeta * wn * tt) * (np.cos(wd * tt) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tt)))
    return np.where(t >= t0, y + offset, 0.0)


def _steps(spec, zeta, wn, offset_deg=0.0, axis="pitch"):
    t = np.arange(0.0, 12.0, 0.02)
    A = math.radians(10.0)
    r = np.where(t >= 2.0, A, 0.0)
    y = _response(t, 2.0, A, zeta, wn, math.radians(offset_deg))
    return P.axis_steps(axis, t, r, y, spec)


def test_a_well_damped_fast_step_meets_the_default_spec():
    spec = P.load_default_spec()
    steps = _steps(spec, zeta=0.8, wn=4.0)  # overshoot 1.5 %, 5 % settling ~0.9 s
    assert [s.index for s in steps if P.judged(s)] == [1]
    assert P.evaluate(steps, spec) == []


def test_misses_name_axis_step_and_criterion():
    spec = P.load_default_spec()
    steps = _steps(spec, zeta=0.3, wn=2.0, offset_deg=-0.5)  # overshoot 37 %, slow, 0.5 deg offset
    misses = P.evaluate(steps, spec)
    assert [m.criterion for m in misses] == ["overshoot_pct", "settling_s", "ess_deg"]
    ov, st, ess = misses
    assert ov.axis == "pitch" and ov.t_step == pytest.approx(2.0) and ov.limit == 10.0
    assert ov.value == pytest.approx(100 * math.exp(-0.3 * math.pi / math.sqrt(1 - 0.09)), rel=0.01)  # the offset moves y_ss too
    assert st.value > 2.5 and st.band_pct == 5.0
    assert ess.value == pytest.approx(0.5, abs=0.03)  # the ringing has not quite died out in the last second
    assert str(ov).startswith("pitch step at 2.0 s: overshoot ") and str(ov).endswith("> 10 %")
    assert "settling into +-5 % " in str(st) and "> 2.5 s" in str(st)
    assert str(ess) == f"pitch step at 2.0 s: |e_ss| {ess.value:.3f} deg > 0.3 deg"


def test_value_equal_to_the_limit_meets_it():
    spec = P.load_default_spec()
    (s,) = [s for s in _steps(spec, zeta=0.3, wn=2.0) if P.judged(s)]
    exact = P.PerfSpec({"pitch": P.AxisSpec(s.overshoot_pct, s.settling_time, 5.0, abs(s.ess))}, 6.0, 45.0)
    assert P.evaluate([s], exact) == []
    tighter = P.PerfSpec({"pitch": P.AxisSpec(s.overshoot_pct * 0.999, s.settling_time, 5.0, abs(s.ess))}, 6.0, 45.0)
    assert [m.criterion for m in P.evaluate([s], tighter)] == ["overshoot_pct"]


def test_settling_is_measured_into_the_specs_band():
    doc = _doc(pitch={**AXIS, "settling_band_pct": 20.0, "overshoot_pct": 100.0})
    wide = P.spec_from_dict(doc)
    narrow = P.load_default_spec()
    sw = next(s for s in _steps(wide, zeta=0.3, wn=2.0) if P.judged(s))
    sn = next(s for s in _steps(narrow, zeta=0.3, wn=2.0) if P.judged(s))
    assert sw.band == pytest.approx(0.2) and sn.band == pytest.approx(0.05)
    assert sw.settling_time < sn.settling_time  # a wider band is entered for good earlier
    with pytest.raises(ValueError, match=r"measured into \+-5 %, the spec's band is \+-20 %"):
        P.evaluate([sn], wide)


def test_a_step_that_never_settles_misses_settling_with_nan():
    spec = P.load_default_spec()
    t = np.arange(0.0, 12.0, 0.02)
    A = math.radians(10.0)
    r = np.where(t >= 2.0, A, 0.0)
    y = np.where(t >= 2.0, A + math.radians(2.0) * np.sin(2 * math.pi * 1.0 * t), 0.0)  # rings for good
    misses = P.evaluate(P.axis_steps("roll", t, r, y, spec), spec)
    st = [m for m in misses if m.criterion == "settling_s"]
    assert len(st) == 1 and math.isnan(st[0].value)
    assert str(st[0]) == "roll step at 2.0 s: did not settle into +-5 % (limit 2.5 s)"


def test_holds_and_axes_outside_the_spec_are_not_judged():
    spec = P.spec_from_dict({"yaw": AXIS, "gain_margin_db": 6.0, "phase_margin_deg": 45.0})
    steps = _steps(spec, zeta=0.3, wn=2.0, axis="pitch")
    assert P.evaluate(steps, spec) == []
    hold = M.StepMetrics("yaw", 0, 0.0, 2.0, 0.0, 0.0, 0.0, 3.0, -3.0, float("nan"), float("nan"), float("nan"), True)
    assert P.evaluate([hold], spec) == []


def test_margins():
    spec = P.load_default_spec()
    misses = P.evaluate_margins({"roll": (8.0, 50.0), "pitch": (4.5, 60.0), "yaw": (float("inf"), float("nan"))}, spec)
    assert [(m.axis, m.criterion) for m in misses] == [("pitch", "gain_margin_db"), ("yaw", "phase_margin_deg")]
    assert str(misses[0]) == "pitch loop: gain margin 4.5 dB < 6 dB"
    assert str(misses[1]) == "yaw loop: phase margin nan deg < 45 deg"


def test_excess_is_how_far_past_the_limit_in_the_criterions_unit():
    assert P.Miss("pitch", 40.0, "ess_deg", -0.39, 0.3).excess == pytest.approx(0.09)
    assert P.Miss("roll", 30.0, "overshoot_pct", 13.0, 10.0).excess == pytest.approx(3.0)
    assert P.Miss("roll", 30.0, "settling_s", 3.2, 2.5, 5.0).excess == pytest.approx(0.7)
    assert P.Miss("roll", 30.0, "settling_s", float("nan"), 2.5, 5.0).excess == math.inf  # never settled
    assert P.Miss("roll", float("nan"), "phase_margin_deg", 17.0, 45.0).excess == pytest.approx(28.0)
    assert P.Miss("yaw", float("nan"), "gain_margin_db", 4.5, 6.0).excess == pytest.approx(1.5)


def test_coupling_deg_is_optional_and_judged_when_given(tmp_path):
    s = P.load_spec(_write(tmp_path, _doc(roll={**AXIS, "coupling_deg": 1.0})))
    assert s.axes["roll"].coupling_deg == 1.0 and s.axes["pitch"].coupling_deg is None
    assert P.spec_from_dict(s.to_dict()).axes == s.axes
    cs = [M.Coupling("roll", "yaw", 10.0, 20.0, 0.0, 1.5, 11.0), M.Coupling("roll", "pitch", 20.0, 30.0, 0.0, 1.0, 21.0),
          M.Coupling("pitch", "roll", 30.0, 40.0, -10.0, 9.0, 31.0)]
    (m,) = P.evaluate_coupling(cs, s)  # 1.0 meets its limit; pitch has none
    assert str(m) == "roll held while yaw stepped at 10.0 s: peak deviation 1.50 deg > 1 deg"
    with pytest.raises(ValueError, match=r"roll.coupling_deg: must be >= 0"):
        P.load_spec(_write(tmp_path, _doc(roll={**AXIS, "coupling_deg": -1.0})))
