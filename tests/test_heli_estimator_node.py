"""Node test: the real cekf_node fed by a publisher process; attitude == batch output.

Run as a script (``python tests/test_heli_estimator_node.py --feed N``) it is the
publisher: it sends N imu/mag samples in lockstep (next sample after the attitude of
the previous one), with some mags missing, some NaN, some sent after their imu sample, and
the sim-time /clock (cekf_node runs with use_sim_time and rejects stamps outside its window).
The board rests (the alignment), rolls and comes to rest tilted with a vibrating accelerometer: the eskf
corrects the heading with the magnetometer while moving and, at that rest, adds its window dip row, so the
node's pairing of imu/mag by stamp reaches the eskf's magnetometer path too (counted in the test).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from heli_estimator import registry

N = 330
ALIGN = 60
REST0 = 70  # samples at rest (the alignment window inside them: quiet, tilted by PITCH0)
MOVE = 150  # samples of the roll, then at rest at ROLL with the accelerometer vibrating (VIB)
PITCH0, ROLL, VIB = 0.05, 0.5, 0.35  # rad, rad, m/s^2 per axis


def samples(n: int = N) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Deterministic noisy samples (t s, gyro, accel, mag; NaN rows = mag not sent / NaN).

    Attitude R = R_y(PITCH0) R_x(ang): at rest, a roll (rate 0 at both ends) to ROLL, at rest there
    with accelerometer vibration. The eskf's window dip row acts only after a quiet window, while its
    adaptive accel noise is high and after 1 s at rest (eskf.mag_dip_*): the last ~1.2 s of the run.
    """
    rng = np.random.default_rng(11)
    k = np.arange(n)
    t = 100.0 + k * 0.02
    tau = np.clip((k - REST0) / MOVE, 0.0, 1.0)
    ang = ROLL * (0.5 - 0.5 * np.cos(np.pi * tau)) + 0.25 * np.sin(2 * np.pi * tau)
    w = np.zeros((n, 3))
    w[1:, 0] = np.diff(ang) / 0.02  # body rate of R_y(PITCH0) R_x(ang): ang' about x
    cp, sp = np.cos(PITCH0), np.sin(PITCH0)
    c, s = np.cos(ang), np.sin(ang)
    o, z = np.ones(n), np.zeros(n)
    rx = np.stack([np.stack([o, z, z], 1), np.stack([z, c, -s], 1), np.stack([z, s, c], 1)], 1)
    r = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]) @ rx  # body -> reference
    g = np.array([0, 0, 9.80665])
    m = np.array([0, 2.1e-5, -0.8e-5])
    vib = np.where(k >= REST0 + MOVE, VIB, 0.04)[:, None]
    acc = np.einsum("nji,j->ni", r, g) + rng.normal(0, 1, (n, 3)) * vib  # R^T g
    mag = np.einsum("nji,j->ni", r, m) + rng.normal(0, 3e-7, (n, 3))
    gyro = w + 0.003 + rng.normal(0, 0.0066, (n, 3))
    return t, gyro, acc, mag


def missing(k: int) -> bool:
    return k % 17 == 5 or k % 29 == 3


def feed(n: int) -> None:
    import threading

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import QuaternionStamped
    from rosgraph_msgs.msg import Clock

    from heli_msgs_py import convert, qos, topics
    from heli_msgs_py.timeutil import ns_to_stamp, stamp_to_ns

    rclpy.init()
    node = rclpy.create_node("estimator_feed", namespace=topics.NAMESPACE)
    pub_i = node.create_publisher(__import__("sensor_msgs.msg", fromlist=["Imu"]).Imu, topics.IMU_RAW, qos.PUBLISHER_QOS)
    pub_m = node.create_publisher(__import__("sensor_msgs.msg", fromlist=["MagneticField"]).MagneticField, topics.MAG, qos.PUBLISHER_QOS)
    pub_c = node.create_publisher(Clock, topics.CLOCK, qos.PUBLISHER_QOS)
    got = threading.Event()
    node.create_subscription(QuaternionStamped, topics.ATTITUDE, lambda _m: got.set(), qos.RELIABLE_SUB_QOS)
    clock_seen: list[int] = []  # cekf's /diagnostics header stamp = its clock
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: clock_seen.append(stamp_to_ns(m.header.stamp)),
                             qos.RELIABLE_SUB_QOS)
    t, gyro, acc, mag = samples(n)
    import time

    deadline = time.monotonic() + 30
    while (pub_i.get_subscription_count() == 0 or pub_m.get_subscription_count() == 0 or node.count_publishers(topics.ATTITUDE) == 0):
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise SystemExit("no cekf_node")
    # sim time first: cekf_node's clock must read the first stamp before sample 0 is sent
    t0 = round(t[0] * 1e9)
    while not clock_seen or clock_seen[-1] < t0:
        pub_c.publish(Clock(clock=ns_to_stamp(t0)))
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() > deadline + 30:
            raise SystemExit("cekf_node never took /clock")
    t_start = time.monotonic()
    for k in range(n):
        ns = round(t[k] * 1e9)
        pub_c.publish(Clock(clock=ns_to_stamp(ns)))
        mm = None if missing(k) else mag[k]
        if k % 13 == 7:
            mm = np.array([np.nan, 0.0, 0.0])
        got.clear()
        if mm is not None and k % 2 == 0:
            pub_m.publish(convert.mag_msg(ns, mm, "imu_link"))  # mag first
        pub_i.publish(convert.imu_msg(ns, gyro[k], acc[k], "imu_link"))
        if mm is not None and k % 2 == 1:
            pub_m.publish(convert.mag_msg(ns, mm, "imu_link"))  # mag right after its imu sample
        end = time.monotonic() + 5
        while not got.is_set() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
        # and at most at the sensor's 50 Hz, like the real source: a reliable keep-last-10
        # writer drops samples for a reader that lags 10 behind, and the probe reading
        # attitude in the test process must not be outrun by a feeder faster than any IMU
        while (left := t_start + (k + 1) * 0.02 - time.monotonic()) > 0:
            rclpy.spin_once(node, timeout_sec=left)
    node.destroy_node()
    rclpy.shutdown()


# every registered estimator.type (heli_rig.estimators) with its defaults, and the eskf as the simulated
# scenario runs it (sim_cekf.yaml: issue 27's level_reference changes the rig frame's alignment;
# accel_noise_from_window, the adaptive R's start, given explicitly): node and batch must agree there too
CASES = [(name, {}) for name in registry.types()] + [
    ("eskf", {"eskf.level_reference": True, "eskf.accel_noise_from_window": True}),
]


@pytest.mark.parametrize(("est_type", "options"), CASES,
                         ids=[name + "".join("-" + k.split(".")[-1] for k in opts) for name, opts in CASES])
def test_cekf_node_matches_batch(procs, probe, monkeypatch, est_type, options) -> None:
    """Every estimator.type: the node publishes what heli_estimator.batch.estimate computes, with the same
    counters; the eskf with magnetometer corrections (heading, the window dip row) on most samples."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import QuaternionStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    from harness import wait_for
    from heli_estimator.base import orientation_covariance
    from heli_estimator.batch import estimate
    from heli_estimator.eskf import ESKF
    from heli_msgs_py import convert, diagnostics

    # every message of the run: a reader deeper than the run, so a probe that lags on a loaded machine
    # loses none from its own history (the writers keep PUBLISHER_DEPTH for the resends)
    deep = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=2 * N)
    att = probe.collect(QuaternionStamped, "attitude", deep)
    imu = probe.collect(Imu, "imu/data", deep)
    diag = probe.collect(DiagnosticArray, "/diagnostics")
    procs.node("heli_estimator", "cekf_node", "-p", "use_sim_time:=true", "-p", f"alignment_samples:={ALIGN}", "-p", "mag_wait:=0.2",
               "-p", "diagnostics_period:=0.5", "-p", f"estimator.type:={est_type}",
               *[a for k, v in options.items() for a in ("-p", f"{k}:={str(v).lower()}")])
    wait_for(lambda: probe.node.count_subscribers("/heli/imu/data_raw") > 0, 20, "cekf_node subscription")
    # a bad parameter is rejected with a reason, a good one accepted live
    res = probe.set_parameters("/heli/cekf", {"cekf.accel_gate": -1.0})
    assert not res[0].successful and "cekf.accel_gate" in res[0].reason
    own = registry.estimator_class(est_type).specs()[0]  # a parameter of the type's own block, set to its default
    assert probe.set_parameters("/heli/cekf", {own.name: own.default})[0].successful

    def cekf_reaches_probe() -> bool:
        # cekf's writers match the probe's readers (created before cekf started, announced
        # together) once one of its messages arrived: then no attitude is lost to discovery
        with probe.lock:
            return any(st.name.startswith("cekf") for d in diag for st in d.status)

    wait_for(cekf_reaches_probe, 20, "a /diagnostics message from cekf_node at the probe")
    feeder = procs.python("feed", __file__, "--feed", str(N))
    wait_for(lambda: len(att) >= N, 60, f"{N} attitude messages")
    assert feeder.wait(20) == 0
    t, gyro, acc, mag = samples(N)
    m_in = mag.copy()
    for k in range(N):
        if missing(k) or k % 13 == 7:
            m_in[k] = np.nan
    dip_rows = [0]  # the eskf's dip rows put into an update in the batch run
    dip_row = ESKF.dip_row

    def counted(self, *a, **kw):
        dip_rows[0] += 1
        return dip_row(self, *a, **kw)

    with monkeypatch.context() as mp:
        mp.setattr(ESKF, "dip_row", counted)
        q_ref, p_ref, est_ref = estimate(t, gyro, acc, m_in, config={"alignment_samples": ALIGN, "estimator.type": est_type,
                                                                     **options}, return_estimator=True)
    # each option changes the estimate on these samples: the match is not the default's (by >= 3e-4 rad somewhere,
    # 1e-8 in 1 - |q.q'|, four orders above the match's 1e-12; accel_noise_from_window: 1.2e-7 after a quiet window)
    for key in options:
        q_without, _ = estimate(t, gyro, acc, m_in, config={"alignment_samples": ALIGN, "estimator.type": est_type,
                                                           **options, key: not options[key]})
        assert np.max(1 - np.abs(np.sum(q_without * q_ref, axis=1))) > 1e-8, key
    with probe.lock:
        got = {convert.quaternion_stamped_to_numpy(m)[0]: convert.quaternion_stamped_to_numpy(m)[1] for m in att}
        cov = {round(m.header.stamp.sec * 1e9) + m.header.stamp.nanosec: np.array(m.orientation_covariance) for m in imu}
        n_imu = len(imu)

    def counts():
        with probe.lock:
            for d in reversed(diag):
                for st in d.status:
                    v = diagnostics.values_of(st)
                    if v.get("samples") == str(N):
                        return v
        return None

    v = wait_for(counts, 10, "diagnostics after all samples")
    # the node's estimator took the same branches as the batch one: corrections with / without the magnetometer,
    # its gates (checked before the attitudes: a pairing fault shows here first). Mag missing / invalid: the
    # batch's NaN rows are the node's missing + NaN samples (below)
    same = {k: c for k, c in est_ref.counters.items() if k not in ("mag_missing", "mag_invalid")}
    assert {k: int(v.get(k, 0)) for k in same} == same, {k: v.get(k) for k in same}
    if est_type == "eskf":  # the samples reach its magnetometer path: heading on most, the dip row at the last rest
        mag_corrected = est_ref.counters["full"] + est_ref.counters["heading_only"]
        assert mag_corrected >= 0.6 * (N - ALIGN), dict(est_ref.counters)
        assert dip_rows[0] >= 20, dip_rows
        q_nodip, _ = estimate(t, gyro, acc, m_in, config={"alignment_samples": ALIGN, "estimator.type": est_type, **options,
                                                          "eskf.mag_dip_std": 0.0})
        off = 1 - np.abs(np.sum(q_nodip * q_ref, axis=1))  # without the dip row: the same until the last rest
        assert np.max(off) > 1e-9 and int(np.argmax(off > 1e-12)) >= REST0 + MOVE, (np.max(off), int(np.argmax(off > 1e-12)))
    stamps = [round(x * 1e9) for x in t]
    assert len(got) == N and set(got) == set(stamps)  # one attitude per imu sample, also while aligning
    q_node = np.array([got[s] for s in stamps])
    assert np.allclose(q_node[:ALIGN - 1], [1, 0, 0, 0])
    err = np.abs(np.sum(q_node * q_ref, axis=1))
    # (mag_wait 0.2 s wall: a mag sent right after its imu sample but later than that under load would
    # be a gravity-only correction in the node, counted as mag_late, and a mismatch here)
    assert np.all(err > 1 - 1e-12), f"max deviation {np.max(1 - err)} from sample {int(np.argmax(err < 1 - 1e-12))}"
    assert abs(q_node[-1][1]) > 0.01  # the attitude moved (roll), so matching is not trivial
    assert n_imu == N
    c_ref = np.array([orientation_covariance(q_ref[k], p_ref[k]).reshape(9) for k in range(N)])
    c_node = np.array([cov[s] for s in stamps])
    assert np.allclose(c_node, c_ref, rtol=1e-9, atol=1e-18), np.max(np.abs(c_node - c_ref))

    assert int(v["mag_missing"]) + int(v["mag_invalid"]) == sum(1 for k in range(N) if missing(k) or k % 13 == 7)
    assert v["aligning"] == "False" and v["estimator.type"] == est_type
    if est_type != "gyro_only":  # the others correct: gravity-only where the mag was missing
        assert int(v["gravity_only"]) > 0


def test_every_numeric_parameter_has_a_finite_range() -> None:
    """DESIGN.md: a finite, physical range for every numeric parameter, the YAML inside it."""
    import math
    from pathlib import Path

    import yaml

    from heli_estimator.cekf_node import _specs
    from heli_msgs_py.params import missing_ranges, range_of
    from heli_msgs_py.spec import differing

    specs = _specs()
    assert missing_ranges(specs) == []
    from heli_estimator.registry import flatten, load_profile

    profiles = []
    for name in ("cekf.yaml", "thesis.yaml"):  # every shipped profile loads
        cfg = Path(__file__).resolve().parents[1] / "src" / "heli_estimator" / "config" / name
        load_profile(str(cfg))
        (section,) = yaml.safe_load(cfg.read_text()).values()
        profiles.append(flatten(section["ros__parameters"]))
        assert set(profiles[-1]) <= {p.name for p in specs}, name
        assert differing(specs, profiles[-1]) == profiles[-1], (name, "repeats a code default: the files hold what differs")
    for p in specs:
        r = range_of(p)
        if r is None:
            continue
        assert math.isfinite(r.lo) and math.isfinite(r.hi)
        for v in (p.default, *(values.get(p.name, p.default) for values in profiles)):
            assert r(v) is None, (p.name, v, r)


if __name__ == "__main__" and "--feed" in sys.argv:
    feed(int(sys.argv[sys.argv.index("--feed") + 1]))
