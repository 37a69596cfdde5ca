"""review --spec on a synthetic bag (bagio, no ROS processes): the steps are judged on the
estimate the controller saw (pid_state measurement), e_ss against ground truth is given beside it,
and a failed spec check names the axis, the step and the criterion."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from heli_bringup import bagio, perf_spec, review
from heli_msgs_py.channels import pid_state_names
from heli_msgs_py.quaternion import from_euler_zyx

NS = 1_000_000_000
RATE = 50
TS = bagio.typestore()
Ty = TS.types
QOS = [bagio.QosSpec()]
T_END = 12.0
T_STEP = 2.0
BIAS_DEG = 0.5  # ground truth = estimate + 0.5 deg in pitch: the estimator's bias
AXIS = {"overshoot_pct": 10.0, "settling_s": 2.5, "settling_band_pct": 5.0, "ess_deg": 0.3}


def _hdr(stamp_ns: int):
    return Ty["std_msgs/msg/Header"](stamp=Ty["builtin_interfaces/msg/Time"](sec=stamp_ns // NS, nanosec=stamp_ns % NS), frame_id="")


def _second_order(t, A, zeta, wn):
    tt = np.clip(t - T_STEP, 0.0, None)
    wd = wn * math.sqrt(1 - zeta**2)
    y = A * (1 - np.exp(-zeta * wn * tt) * (np.cos(wd * tt) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tt)))
    return np.where(t >= T_STEP, y, 0.0)


def write_bag(path):
    """roll: 0 -> 8 deg at 2 s, underdamped (overshoot ~37 %); pitch: 0 -> 10 deg at 2 s, well damped,
    estimate exactly on the reference, ground truth 0.5 deg above it; yaw held at 0."""
    n = int(T_END * RATE)
    t = np.arange(n) / RATE
    ref = np.zeros((n, 3))
    ref[t >= T_STEP, 0] = math.radians(8.0)
    ref[t >= T_STEP, 1] = math.radians(10.0)
    est = np.stack([_second_order(t, math.radians(8.0), 0.3, 2.0), _second_order(t, math.radians(10.0), 0.8, 4.0), np.zeros(n)], axis=1)
    truth = est + np.array([0.0, math.radians(BIAS_DEG), 0.0])
    bw = bagio.BagWriter(path)
    topics = {"/heli/imu/data_raw": "sensor_msgs/msg/Imu", "/heli/pid_state": "sensor_msgs/msg/JointState",
              "/heli/ground_truth": "geometry_msgs/msg/QuaternionStamped"}
    for tp, ty in topics.items():
        bw.add_topic(tp, ty, QOS)
    names = pid_state_names()
    z9 = np.zeros(9)
    v0 = Ty["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    for k in range(n):
        st = k * NS // RATE
        log = 1_700_000_000 * NS + st
        imu = Ty["sensor_msgs/msg/Imu"](header=_hdr(st), orientation=Ty["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                                        orientation_covariance=z9, angular_velocity=v0, angular_velocity_covariance=z9,
                                        linear_acceleration=v0, linear_acceleration_covariance=z9)
        bw.write("/heli/imu/data_raw", log, bagio.serialize(imu, topics["/heli/imu/data_raw"]))
        q = from_euler_zyx(*truth[k])
        Q = Ty["geometry_msgs/msg/Quaternion"](x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0]))
        gt = Ty["geometry_msgs/msg/QuaternionStamped"](header=_hdr(st), quaternion=Q)
        bw.write("/heli/ground_truth", log + 1000, bagio.serialize(gt, topics["/heli/ground_truth"]))
        vals = []
        for i, a in enumerate(("roll", "pitch", "yaw")):
            f = {"reference": ref[k, i], "measurement": est[k, i]}
            vals += [f.get(fld.split(".")[1], 0.0) for fld in names if fld.startswith(a + ".")]
        js = Ty["sensor_msgs/msg/JointState"](header=_hdr(st), name=list(names), position=np.asarray(vals, float),
                                              velocity=np.zeros(0), effort=np.zeros(0))
        bw.write("/heli/pid_state", log + 2000, bagio.serialize(js, topics["/heli/pid_state"]))
    bw.close()


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    d = tmp_path_factory.mktemp("specrev")
    write_bag(d / "bag")
    return d / "bag"


def _spec(tmp_path, **axes):
    doc = {**{a: dict(v) for a, v in axes.items()}, "gain_margin_db": 6.0, "phase_margin_deg": 45.0}  # no YAML aliases
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(doc))
    return perf_spec.load_spec(p)


def test_strict_spec_fails_naming_axis_step_and_criterion(bag, tmp_path):
    spec = _spec(tmp_path, roll=AXIS, pitch=AXIS)
    res = review.review(bag, tmp_path / "rep", progress=False, spec=spec)
    roll = [k for k in res["checks"] if k.startswith("spec roll:")]
    pitch = [k for k in res["checks"] if k.startswith("spec pitch:")]
    assert len(roll) == len(pitch) == 1
    assert res["checks"][roll[0]] is False and res["checks"][pitch[0]] is True
    why = res["reasons"][roll[0]]
    assert "roll step at 2.0 s: overshoot " in why and "> 10 %" in why
    assert "roll step at 2.0 s: settling into +-5 % " in why
    lines = review.verdict_lines(res)
    assert any(ln.startswith("[review] FAIL  spec roll:") and "overshoot" in ln for ln in lines)
    assert lines[-1].startswith("[review] FAIL")
    # pitch: the estimate sits on the reference (e_ss 0), the truth 0.5 deg beyond it, printed beside
    (p,) = [s for s in res["spec"]["steps"] if s["axis"] == "pitch"]
    assert p["ess"] == pytest.approx(0.0, abs=1e-3) and p["ess_truth"] == pytest.approx(-BIAS_DEG, abs=0.01)
    md = (tmp_path / "rep" / "summary.md").read_text()
    assert "## Spec" in md and "-0.500" in md
    saved = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert saved["spec"]["misses"] == res["spec"]["misses"]


def test_ess_is_judged_on_the_estimate_and_truth_shown_in_the_reason(bag, tmp_path):
    tight = {**AXIS, "ess_deg": 0.0, "overshoot_pct": 100.0, "settling_s": 10.0}
    res = review.review(bag, tmp_path / "rep", progress=False, spec=_spec(tmp_path, pitch=tight))
    (name,) = [k for k in res["checks"] if k.startswith("spec pitch:")]
    assert res["checks"][name] is False
    assert "pitch step at 2.0 s: |e_ss| 0.000 deg > 0 deg (estimate; vs ground truth -0.500 deg)" in res["reasons"][name]


def test_lenient_spec_passes_and_a_step_less_axis_fails(bag, tmp_path):
    lenient = {"overshoot_pct": 60.0, "settling_s": 8.0, "settling_band_pct": 5.0, "ess_deg": 0.3}
    res = review.review(bag, tmp_path / "rep", progress=False, spec=_spec(tmp_path, roll=lenient, pitch=lenient, yaw=lenient))
    spec_checks = {k: v for k, v in res["checks"].items() if k.startswith("spec ")}
    assert len(spec_checks) == 3
    assert [k.split(":")[0] for k, v in spec_checks.items() if v] == ["spec roll", "spec pitch"]
    (yaw,) = [k for k in spec_checks if k.startswith("spec yaw")]
    assert "no yaw reference step recorded" in res["reasons"][yaw]
    assert any("gain_margin_db / phase_margin_deg are not judged" in n for n in res["notes"])


def test_without_spec_the_review_is_unchanged(bag, tmp_path):
    res = review.review(bag, tmp_path / "rep", progress=False)
    assert "spec" not in res and not any(k.startswith("spec ") for k in res["checks"])


def test_cli_bad_spec_is_one_line_exit_2_nothing_written(bag, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"pitch": {**AXIS, "ess_deg": -1.0}, "gain_margin_db": 6.0, "phase_margin_deg": 45.0}))
    out = tmp_path / "rep"
    assert review.main([str(bag), "--out", str(out), "--spec", str(bad), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--spec" in err[0] and "pitch.ess_deg: must be >= 0" in err[0]
    assert not out.exists()


def test_cli_spec_check_exit_code(bag, tmp_path, capsys):
    rc = review.main([str(bag), "--out", str(tmp_path / "rep"), "--spec", str(perf_spec.default_spec_path()), "--check",
                      "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 1 and "[review] FAIL  spec roll:" in text and "roll step at 2.0 s: overshoot" in text


def test_coupling_of_a_held_axis_is_listed_and_judged_only_with_coupling_deg(bag, tmp_path):
    """yaw holds 0 while roll and pitch step at 2 s: one coupling row (peak deviation 0, the estimate
    sits on it); roll and pitch step themselves, so they have none. ``coupling_deg`` 0 on yaw is met."""
    res = review.review(bag, tmp_path / "rep", progress=False,
                        spec=_spec(tmp_path, yaw={**AXIS, "coupling_deg": 0.0}, pitch=AXIS))
    (c,) = res["spec"]["coupling"]
    assert (c["axis"], c["cause"], c["ref"]) == ("yaw", "roll+pitch", 0.0)
    assert c["t_profile"] == pytest.approx(T_STEP, abs=1e-6) and c["peak_dev"] == pytest.approx(0.0, abs=1e-9)
    assert c["misses"] == []
    md = (tmp_path / "rep" / "summary.md").read_text()
    assert "| yaw | roll+pitch | 2.0 | +0.0 | 0.00 | 0 |" in md
