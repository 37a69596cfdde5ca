"""review on a synthetic bag written with bagio (no ROS processes): known steps, a known
estimator error, known latencies and misses; also a bag cut short like after a SIGKILL."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from heli_bringup import bagio, review
from heli_msgs_py.channels import ACTUATOR_CHANNELS, pid_state_names
from heli_msgs_py.quaternion import from_euler_zyx

NS = 1_000_000_000
RATE = 50
DT_NS = NS // RATE
TS = bagio.typestore()
Ty = TS.types
QOS = [bagio.QosSpec()]


def _hdr(stamp_ns: int, frame: str = ""):
    return Ty["std_msgs/msg/Header"](stamp=Ty["builtin_interfaces/msg/Time"](sec=stamp_ns // NS, nanosec=stamp_ns % NS), frame_id=frame)


def _v3(v):
    return Ty["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _quat_st(stamp, q):
    Q = Ty["geometry_msgs/msg/Quaternion"](x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0]))
    return Ty["geometry_msgs/msg/QuaternionStamped"](header=_hdr(stamp), quaternion=Q)


def _js(stamp, names, vals):
    e = np.zeros(0)
    return Ty["sensor_msgs/msg/JointState"](header=_hdr(stamp), name=list(names), position=np.asarray(vals, float), velocity=e, effort=e)


def _imu(stamp):
    z9 = np.zeros(9)
    q0 = Ty["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    return Ty["sensor_msgs/msg/Imu"](header=_hdr(stamp, "imu_link"), orientation=q0,
                                     orientation_covariance=z9, angular_velocity=_v3([0, 0, 0]), angular_velocity_covariance=z9,
                                     linear_acceleration=_v3([0, 0, 9.81]), linear_acceleration_covariance=z9)


def _diag(stamp, missed):
    KV = Ty["diagnostic_msgs/msg/KeyValue"]
    st = Ty["diagnostic_msgs/msg/DiagnosticStatus"](level=0, name="plant: loop", message="", hardware_id="plant",
                                                    values=[KV(key="missed samples", value=str(missed)), KV(key="rate", value="50")])
    est = Ty["diagnostic_msgs/msg/DiagnosticStatus"](level=0, name="cekf: attitude estimator", message="", hardware_id="heli_estimator",
                                                     values=[KV(key="estimator.type", value=ESTIMATOR_TYPE)])
    return Ty["diagnostic_msgs/msg/DiagnosticArray"](header=_hdr(stamp), status=[st, est])


ESTIMATOR_TYPE = "eskf"  # what the estimator node reports in /diagnostics

# scenario: 20 s; pitch reference 0 -> 10 deg at 4 s, -> 0 at 12 s; roll 0 -> -5 deg at 8 s;
# responses are first-order (tau 0.4 s) with a known steady-state offset
TAU = 0.4
ESS = {"roll": 0.3, "pitch": -0.5, "yaw": 0.0}  # deg, ref - y_ss
EST_ERR_DEG = 1.5  # CEKF attitude = truth rotated 1.5 deg about x
LAT_MS = (np.arange(10) + 1) * 0.2  # cycling command latencies 0.2 .. 2.0 ms
DROPPED = {333, 334}  # sample indices never published
MISSED_DIAG = 2


def _ref(axis, t):
    if axis == "pitch":
        return np.where((t >= 4) & (t < 12), 10.0, 0.0)
    if axis == "roll":
        return np.where(t >= 8, -5.0, 0.0)
    return np.zeros_like(t)


def _resp(axis, t):
    """First-order tracking of each reference segment, converging to ref - ESS (0 for the initial 0 segment)."""
    r = _ref(axis, t)
    y = np.zeros_like(t)
    level = 0.0
    seg_start, target = 0.0, 0.0
    for i in range(t.size):
        if i > 0 and r[i] != r[i - 1]:
            level = y[i - 1]
            seg_start = t[i]
            target = r[i] - ESS[axis]
        y[i] = target + (level - target) * math.exp(-(t[i] - seg_start) / TAU) if t[i] > 0 else 0.0
    return y


def write_bag(path):
    n = 20 * RATE
    t = np.arange(n) / RATE
    rpy = {a: _resp(a, t) for a in ("roll", "pitch", "yaw")}
    bw = bagio.BagWriter(path)
    topics = {"/heli/imu/data_raw": "sensor_msgs/msg/Imu", "/heli/actuator_cmd": "sensor_msgs/msg/JointState",
              "/heli/pid_state": "sensor_msgs/msg/JointState", "/heli/ground_truth": "geometry_msgs/msg/QuaternionStamped",
              "/heli/attitude": "geometry_msgs/msg/QuaternionStamped", "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
    for tp, ty in topics.items():
        bw.add_topic(tp, ty, QOS)
    wall0 = 1_700_000_000 * NS
    names = pid_state_names()
    q_err = from_euler_zyx(math.radians(EST_ERR_DEG), 0.0, 0.0)
    from heli_msgs_py.quaternion import multiply

    for k in range(n):
        if k in DROPPED:
            continue
        st = k * DT_NS
        log = wall0 + k * 20_000_000
        ang = np.radians([rpy["roll"][k], rpy["pitch"][k], rpy["yaw"][k]])
        q = from_euler_zyx(*ang)
        bw.write("/heli/imu/data_raw", log, bagio.serialize(_imu(st), topics["/heli/imu/data_raw"]))
        bw.write("/heli/ground_truth", log + 1000, bagio.serialize(_quat_st(st, q), topics["/heli/ground_truth"]))
        bw.write("/heli/attitude", log + 2000, bagio.serialize(_quat_st(st, multiply(q, q_err)), topics["/heli/attitude"]))
        vals = []
        for a in ("roll", "pitch", "yaw"):
            f = {"reference": math.radians(_ref(a, t[k:k + 1])[0]), "measurement": math.radians(rpy[a][k])}
            vals += [f.get(fld.split(".")[1], 0.0) for fld in names if fld.startswith(a + ".")]
        bw.write("/heli/pid_state", log + 3000, bagio.serialize(_js(st, names, vals), topics["/heli/pid_state"]))
        lat = int(LAT_MS[k % LAT_MS.size] * 1e6)
        cmd = _js(st, ACTUATOR_CHANNELS, [0.018315, 0, 0, 0])
        bw.write("/heli/actuator_cmd", log + lat, bagio.serialize(cmd, topics["/heli/actuator_cmd"]))
        if k % RATE == 0:
            bw.write("/diagnostics", log + 5000, bagio.serialize(_diag(st, min(MISSED_DIAG, k // (5 * RATE))), topics["/diagnostics"]))
        if k % 100 == 0:
            bw.flush()
    return bw, n


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("rev")
    bw, n = write_bag(d / "bag")
    bw.close()
    res = review.review(d / "bag", d / "report", ss_window=1.0, progress=False)
    return d, res, n


def test_step_criteria_match_the_synthetic_responses(report):
    _d, res, _n = report
    assert res["response_source"] == "ground_truth"
    by = {(s["axis"], round(s["t_start"], 2)): s for s in res["steps"]}
    p1 = by[("pitch", 4.0)]
    assert p1["step"] == pytest.approx(10.0, abs=1e-6)
    assert p1["ess"] == pytest.approx(ESS["pitch"], abs=0.01)
    assert p1["overshoot"] == pytest.approx(0.0, abs=1e-6)
    # first order to 10.5 deg: within 0.05 * 10 deg of y_ss after tau * ln(10.5 / 0.5)
    assert p1["settling_time"] == pytest.approx(TAU * math.log(10.5 / 0.5), abs=0.03)
    r1 = by[("roll", 8.0)]
    assert r1["ess"] == pytest.approx(ESS["roll"], abs=0.01) and r1["step"] == pytest.approx(-5.0, abs=1e-6)
    assert by[("pitch", 12.0)]["ess"] == pytest.approx(ESS["pitch"], abs=0.01)
    assert set(by) >= {("pitch", 0.0), ("roll", 0.0), ("yaw", 0.0)}


def test_estimator_latency_and_misses(report):
    d, res, n = report
    cekf = res["estimator"]["cekf"]
    assert cekf["angle"]["rms"] == pytest.approx(EST_ERR_DEG, abs=1e-6)
    assert cekf["angle"]["max"] == pytest.approx(EST_ERR_DEG, abs=1e-6)
    assert cekf["angle"]["n"] == n - len(DROPPED)
    lat = res["loop"]["latency_ms"]
    ks = np.array([k for k in range(n) if k not in DROPPED])
    expected = LAT_MS[ks % LAT_MS.size]
    assert lat["p50"] == pytest.approx(np.percentile(expected, 50), abs=1e-6)
    assert lat["p99"] == pytest.approx(np.percentile(expected, 99), abs=1e-6)
    assert res["loop"]["sample_gaps"] == len(DROPPED)
    assert res["loop"]["reported_misses"] == {"plant: loop: missed samples": MISSED_DIAG}
    assert res["loop"]["unanswered_samples"] == 0 and res["loop"]["late_commands"] == 0
    assert res["loop"]["missed_samples"] == len(DROPPED)
    assert res["checks"]["zero missed samples"] is False
    # the reason names the longest step of the stamps: 332 -> 335, 3 periods, ending 335 periods after sample 0
    assert res["loop"]["longest_stamp_gap"] == pytest.approx({"s": 3 / RATE, "at_s": 335 / RATE})
    assert "2 stamp gaps (longest 0.06 s of sample stamps, ending 6.7 s after the first)" in res["reasons"]["zero missed samples"]
    assert res["checks"]["every step: abs(e_ss) < 1.0 deg"] is True
    # report files
    for f in ["summary.md", "metrics.json", "fig_4_13_references.png", "fig_4_14_response.png", "fig_4_16_commands.png", "latency.png"]:
        assert (d / "report" / f).stat().st_size > 0, f
    assert json.loads((d / "report" / "metrics.json").read_text())["loop"]["sample_gaps"] == len(DROPPED)
    assert "| pitch |" in (d / "report" / "summary.md").read_text()


def test_summary_gives_units_the_estimator_type_and_readable_misses(report):
    d, res, _n = report
    text = (d / "report" / "summary.md").read_text()
    assert res["estimator_type"] == ESTIMATOR_TYPE
    assert f"| estimator ({ESTIMATOR_TYPE}) | angle |" in text and f"estimator ({ESTIMATOR_TYPE}): the estimator node's attitude" in text
    assert "| effort RMS (U) | effort TV (U) |" in text and "| RMS (deg) | max (deg) |" in text
    assert f"missed samples {MISSED_DIAG} (plant: loop)" in text
    assert "{'" not in text  # no Python dict repr
    assert review.format_misses({}) == "none reported"
    assert review.format_misses({"a: b: misses": 3, "misses": 1}) == "misses 3 (a: b), misses 1"


def test_review_reads_a_bag_without_metadata_cut_mid_record(tmp_path):
    bw, n = write_bag(tmp_path / "bag")
    bw.flush()
    # what a SIGKILL leaves: no metadata.yaml, no summary, possibly a torn last record
    src = bw.mcap_path
    cut = tmp_path / "cut"
    cut.mkdir()
    data = src.read_bytes()
    (cut / "cut.mcap").write_bytes(data[: len(data) - 37])
    shutil.rmtree(tmp_path / "bag", ignore_errors=True)
    rc = review.main([str(cut), "--out", str(tmp_path / "rep"), "--no-progress"])
    assert rc == 0
    res = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert res["bag_closed"] is False
    # all chunks but the torn last one are read
    assert 0.8 * n < res["message_counts"]["/heli/imu/data_raw"] < n
    assert (tmp_path / "rep" / "summary.md").stat().st_size > 0


def test_a_failed_step_check_names_the_steps_and_the_excitation():
    step = {"axis": "pitch", "index": 2, "t_start": 40.0, "ess": -1.25, "steady": True}
    ok_step = {"axis": "roll", "index": 1, "t_start": 30.0, "ess": 0.2, "steady": True}
    res = {"steps": [ok_step, step], "estimator": {}, "loop": {}, "integrity": {"messages": 1}, "samples": 1}
    name = "every step: abs(e_ss) < 1.0 deg"
    ok, why = review.checks(res, 1.0, 2.0)
    assert ok[name] is False and why[name] == "pitch #2 at 40.0 s: e_ss -1.250 deg"
    ok, why = review.checks({**res, "excitation": "multisine"}, 1.0, 2.0)
    assert why[name].endswith("(excitation 'multisine' was on: the input is disturbed by design)")
    ok, _ = review.checks({**res, "steps": [ok_step]}, 1.0, 2.0)
    assert ok[name] is True


def test_an_empty_bag_passes_no_check_about_its_data():
    res = {"steps": [], "estimator": {}, "loop": {"missed_samples": 0}, "samples": 0,
           "integrity": {"messages": 0, "recorder": {"closed": True, "lost_total": 0}}}
    ok, _ = review.checks(res, 1.0, 2.0)
    assert ok["sensor samples recorded"] is False and ok["bag readable"] is False
    assert not {"all values finite", "no node ERROR in /diagnostics", "one sensor source", "zero missed samples"} & set(ok)
