"""Core tests (no ROS): Jacobians vs central differences, propagation vs scipy, TRIAD, long run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from heli_estimator import cekf
from heli_estimator.base import orientation_covariance
from heli_estimator.batch import estimate
from heli_estimator.registry import EstimatorSettings, make_estimator, types
from heli_estimator.triad import Triad, TriadError, l3
from heli_msgs_py import quaternion as quat

DT = 0.02
RNG = np.random.default_rng(7)


def central(fun, x0: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for i in range(x0.size):
        d = np.zeros_like(x0)
        d[i] = eps
        cols.append((np.asarray(fun(x0 + d)) - np.asarray(fun(x0 - d))) / (2 * eps))
    return np.stack(cols, axis=-1)


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12))


@pytest.mark.parametrize("rate", [3.0, 0.5, 1e-3, 1e-7, 0.0])
def test_jacobians_fx_fu_against_central_differences(rate: float) -> None:
    x = quat.normalize(RNG.normal(size=4))
    u = rate * quat.normalize(RNG.normal(size=3)) if rate > 0 else np.zeros(3)
    fx = cekf.jac_fx(u, DT)
    fu = cekf.jac_fu(x, u, DT)
    assert np.all(np.isfinite(fu))
    assert rel_err(fx, central(lambda xx: cekf.f(xx, u, DT), x)) < 1e-6
    assert rel_err(fu, central(lambda uu: cekf.f(x, uu, DT), u, eps=1e-4 if rate < 1e-3 else 1e-6)) < 1e-6
    # the predict() in-line F_u is the same matrix
    flt = cekf.CEKF(Triad([0, 0, 1], [0, 1, -0.3]), np.eye(4), np.eye(4) * 0, np.eye(5), np.eye(3), np.eye(3), np.eye(3), x0=x)
    flt.predict(u, DT)
    assert np.allclose(flt.Fu, fu, atol=1e-15, rtol=1e-12)


def test_jacobian_hx_and_rotation() -> None:
    x = RNG.normal(size=4)
    assert rel_err(cekf.jac_hx(x), central(cekf.h, x)) < 1e-6
    v = RNG.normal(size=3)
    j = np.array(cekf.jac_rotate_to_body(x, v))
    assert rel_err(j, central(lambda q: cekf.rotate_to_body(q, v), x)) < 1e-6
    q = quat.normalize(x)
    assert np.allclose(cekf.rotate_to_body(q, v), quat.to_matrix(q).T @ v)


@pytest.mark.parametrize("variant", ["symmetric", "black"])
def test_triad_gs_against_central_differences(variant: str) -> None:
    tr = Triad([0.1, -0.2, 9.8], [0.0, 2.1e-5, -8e-6], variant)
    a = np.array([1.0, -2.0, 9.0])
    m = np.array([1e-5, 1.5e-5, -1e-5])
    q, J = tr.quaternion_jacobian(a, m)
    gs = np.array(l3(q)) @ J * -0.5
    for sl, v0, eps in ((slice(0, 3), a, 1e-5), (slice(3, 6), m, 1e-11)):
        def fun(v, sl=sl):
            s = np.concatenate([a, m])
            s[sl] = v
            return tr.update(s[:3], s[3:])
        assert rel_err(gs[:, sl], central(fun, v0, eps)) < 1e-6


def test_gravity_only_jacobians_against_central_differences() -> None:
    tr = Triad([0, 0, 1.0], [0.0, 0.9, -0.4])
    a = np.array([0.5, -1.0, 9.5])
    mp = np.array([0.3, 0.8, -0.5])
    q, j1, j2, _ = tr.gravity_only(a, mp)
    L = np.array(l3(q)) * -0.5

    def qa(v):
        return np.array(tr.gravity_only(v, mp)[0])

    def qm(v):
        return np.array(tr.gravity_only(a, v)[0])

    assert rel_err(L @ np.array(j1), central(qa, a)) < 1e-6
    assert rel_err(L @ np.array(j2), central(qm, mp)) < 1e-6
    # gravity reproduced exactly, heading from the predicted field
    assert np.allclose(quat.to_matrix(np.array(q)).T @ [0, 0, 1.0], a / np.linalg.norm(a))


def test_propagation_matches_scipy_rotation() -> None:
    t = np.arange(0.0, 10.0, DT)
    w = np.stack([np.sin(1.3 * t), 0.5 * np.cos(0.7 * t), 0.8 * np.sin(0.4 * t + 1)], axis=1)
    x = np.array([1.0, 0.0, 0.0, 0.0])
    r = Rotation.identity()
    for k in range(len(t)):
        x = cekf.f(x, w[k], DT)
        r = r * Rotation.from_rotvec(w[k] * DT)  # body-frame increment: q_dot = 1/2 q * [0, w]
    assert quat.angle_between(x, r.as_quat(scalar_first=True)) < 1e-9
    # and the attitude actually moved, so the comparison is not trivial
    assert quat.angle_between(x, [1, 0, 0, 0]) > 0.3


@pytest.mark.parametrize("variant", ["symmetric", "black"])
def test_triad_exact_on_noise_free_vectors(variant: str) -> None:
    g_ref, m_ref = np.array([0, 0, 9.8]), np.array([0, 2e-5, -1e-5])
    tr = Triad(g_ref, m_ref, variant)
    for _ in range(20):
        q = quat.normalize(RNG.normal(size=4))
        R = quat.to_matrix(q)
        qt = tr.update(R.T @ g_ref * 1.3, R.T @ m_ref * 0.7)  # scale does not matter
        assert quat.angle_between(qt, q) < 1e-7
    with pytest.raises(TriadError):
        tr.update([0, 0, 1.0], [0, 0, 2.0])
    with pytest.raises(TriadError):
        tr.update([0, 0, 0.0], [0, 1.0, 0])


@pytest.mark.parametrize("mode", ["cekf", "eskf"])
def test_sign_alignment_across_q_flip(mode: str) -> None:
    """A rotation through 180 deg: TRIAD flips to w >= 0, the filter must follow smoothly."""
    g_ref, m_ref = np.array([0, 0, 9.80665]), np.array([0, 2e-5, -1e-5])
    n = 400
    t = np.arange(n) * DT
    ang = np.linspace(0, 1.8 * np.pi, n)  # yaw through 180 deg, TRIAD's w changes sign there
    q_true = quat.from_euler_zyx(0 * ang, 0 * ang, ang)
    w = np.zeros((n, 3))
    w[1:, 2] = np.diff(ang) / DT
    Rt = np.transpose(quat.to_matrix(q_true), (0, 2, 1))
    acc, mag = Rt @ g_ref, Rt @ m_ref
    q, _ = estimate(t, w, acc, mag, config={"alignment_samples": 1, "estimator.type": mode})
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    assert steps.max() < 0.05  # no jump to -q
    assert np.max(quat.angle_between(q, q_true)) < 1e-3
    tr = Triad(g_ref, m_ref)
    raw = np.array([tr.update(a, m) for a, m in zip(acc, mag, strict=True)])
    assert np.max(np.linalg.norm(np.diff(raw, axis=0), axis=1)) > 1.0  # the raw TRIAD does flip


@pytest.mark.slow
def test_million_updates_p_spd_unit_q() -> None:
    """10^6 predict+correct updates of the core on noisy data (~100 s: the per-update core, not vectorised)."""
    n = 1_000_000
    rng = np.random.default_rng(3)
    g_ref, m_ref = np.array([0, 0, 9.80665]), np.array([0, 2.1e-5, -0.8e-5])
    est = make_estimator({"alignment_samples": 1, "estimator.type": "cekf"})
    est.step(0.0, [0, 0, 0], g_ref.tolist(), m_ref.tolist())
    flt = est.filter
    t = np.arange(n) * DT
    w = np.stack([0.8 * np.sin(0.5 * t), 0.6 * np.sin(0.31 * t + 1), 0.7 * np.sin(0.17 * t + 2)], axis=1)
    gyro = (w + rng.normal(0, 0.0066, (n, 3))).tolist()
    # vectors follow a simple integrated attitude, recomputed in chunks (vectorised)
    acc = np.empty((n, 3))
    mag = np.empty((n, 3))
    q = np.array([1.0, 0, 0, 0])
    for k0 in range(0, n, 1000):
        qs = []
        for k in range(k0, k0 + 1000):
            q = cekf.f(q, w[k], DT)
            qs.append(q)
        Rt = np.transpose(quat.to_matrix(np.array(qs)), (0, 2, 1))
        acc[k0:k0 + 1000] = Rt @ g_ref
        mag[k0:k0 + 1000] = Rt @ m_ref
    acc += rng.normal(0, 0.04, acc.shape)
    mag += rng.normal(0, 3e-7, mag.shape)
    acc_l, mag_l = acc.tolist(), mag.tolist()
    worst_norm, worst_asym, min_eig = 0.0, 0.0, np.inf
    for k in range(n):
        flt.predict(gyro[k], DT)
        flt.correct(acc_l[k], mag_l[k] if k % 50 else None)  # every 50th: gravity-only (S != 0)
        if k % 97 == 0:
            P = flt.P
            worst_asym = max(worst_asym, float(np.max(np.abs(P - P.T))))
            min_eig = min(min_eig, float(np.linalg.eigvalsh(P)[0]))
        worst_norm = max(worst_norm, abs(math.sqrt(float(flt.x @ flt.x)) - 1.0))
    assert worst_norm < 1e-12
    assert worst_asym == 0.0
    assert min_eig > 0.0
    assert np.all(np.isfinite(flt.P))
    assert quat.angle_between(flt.x, q) < 0.05


def test_estimator_input_faults_and_gates() -> None:
    est = make_estimator({"alignment_samples": 5, "estimator.type": "cekf"})
    g, m = [0.0, 0.0, 9.8], [0.0, 2e-5, -1e-5]
    for k in range(5):
        q, _, _ = est.step(k * DT, [0, 0, 0], g, m)
        assert np.allclose(q, [1, 0, 0, 0])  # output during alignment
    assert est.aligned
    est.step(5 * DT, [np.nan, 0, 0], g, m)
    est.step(6 * DT, [0, 0, 0], [np.inf, 0, 0], m)
    est.step(7 * DT, [0, 0, 0], [0, 0, 0], m)
    est.step(8 * DT, [0, 0, 0], g, [np.nan, 0, 0])
    est.step(9 * DT, [0, 0, 0], g, None)
    est.step(10 * DT, [0, 0, 0], g, [0, 0, 3e-5])  # parallel to gravity
    est.step(11 * DT, [0, 0, 0], g, [0, 4e-5, -2e-5])  # twice the field: gated
    est.step(12 * DT, [0, 0, 0], [0, 0, 15.0], m)  # |a| 50 % off: no correction
    c = est.counters
    assert c["gyro_invalid"] == 1 and c["accel_invalid"] == 2 and c["mag_invalid"] == 1 and c["mag_missing"] == 1
    assert c["mag_parallel"] == 1 and c["mag_gated"] == 1 and c["accel_gated"] == 1
    assert c["gravity_only"] == 4
    assert np.all(np.isfinite(est.q)) and abs(np.linalg.norm(est.q) - 1) < 1e-12
    C = orientation_covariance(est.q, est.P)
    assert np.all(np.linalg.eigvalsh(C) > 0)


def test_modes_and_enu_frame() -> None:
    g_enu, m_enu = np.array([0, 0, 9.80665]), 2.3e-5 * np.array([0, math.cos(0.35), math.sin(0.35)])
    q_true = quat.from_euler_zyx(0.1, -0.2, 0.8)
    R = quat.to_matrix(q_true)
    n = 60
    t = np.arange(n) * DT
    acc = np.tile(R.T @ g_enu, (n, 1))
    mag = np.tile(R.T @ m_enu, (n, 1))
    gyro = np.tile([0.01, 0.0, 0.0], (n, 1))  # constant bias, removed by the alignment
    for mode in types():  # every registered estimator.type (entry-point group heli_rig.estimators)
        q, P = estimate(t, gyro, acc, mag, mode=mode, config={"alignment_samples": 10, "reference_frame": "enu"})
        assert quat.angle_between(q[-1], q_true) < 1e-6, mode
        assert P.shape == (n, 4, 4)
    q, _ = estimate(t, gyro, acc, mag, config={"alignment_samples": 10})
    assert quat.angle_between(q[-1], [1, 0, 0, 0]) < 1e-6  # rig frame: initial attitude is the identity


def test_config_validation_and_profiles() -> None:
    import os

    from heli_estimator.registry import LEGACY, load_profile

    here = os.path.join(os.path.dirname(__file__), "..", "config")
    d = load_profile(os.path.join(here, "cekf.yaml"))
    t = load_profile(os.path.join(here, "thesis.yaml"))
    assert d == EstimatorSettings()  # the shipped default profile = the dataclass defaults
    assert d.type == "eskf" and t.type == "cekf"
    assert d.block.gates and not t.block.gates and t.block.r0 == (50.0, 1.0) and t.block.q0 == (0.5, 5e-3)
    for bad in ({"estimator.type": "kalman"}, {"cekf.r0": [-1.0, 0.0]}, {"cekf.accel_gate": float("nan")}, {"nope": 1},
                {"eskf.nope": 1}, {"alignment_samples": -1}):
        with pytest.raises(ValueError):
            EstimatorSettings.from_params(bad)
    # the flat names before issue 13: an error naming the new key (also in the batch API)
    with pytest.raises(ValueError, match=r"'cekf\.accel_gate' or 'triad_only\.accel_gate'"):
        EstimatorSettings.from_params({"accel_gate": 0.2})
    with pytest.raises(ValueError, match=r"'estimator\.type'"):
        EstimatorSettings.from_params({"mode": "cekf"})
    with pytest.raises(ValueError, match=r"'eskf\.gates' or 'cekf\.gates'"):
        estimate(np.zeros(2), np.zeros((2, 3)), np.zeros((2, 3)), None, config={"gates": False})
    assert set(LEGACY["gates"]) == {"eskf.gates", "cekf.gates", "triad_only.gates"}
    est = make_estimator({"alignment_samples": 1, "estimator.type": "cekf"})
    est.step(0, [0, 0, 0], [0, 0, 9.8], [0, 2e-5, -1e-5])
    s = EstimatorSettings.from_params({"alignment_samples": 1, "estimator.type": "cekf", "cekf.q0": [1e-8, 0.0]})
    assert est.reconfigure(s.common, s.block) is False and est.aligned and est.filter.q0[0, 0] == 1e-8
    s = EstimatorSettings.from_params({"alignment_samples": 3, "estimator.type": "cekf"})
    assert est.reconfigure(s.common, s.block) is True and not est.aligned


def test_every_implementation_is_an_estimator_with_its_own_block() -> None:
    """The registry: each estimator.type satisfies the Estimator protocol, has its block, runs through batch."""
    from heli_estimator.batch import estimate
    from heli_estimator.interface import Estimator, StepInfo
    from heli_estimator.registry import block_fields, estimator_class

    assert {"eskf", "cekf", "triad_only", "gyro_only"} <= set(types()) and types()[0] == "eskf"
    assert "gyro_std" in block_fields("eskf") and "gyro_std" not in block_fields("cekf")
    assert block_fields("gyro_only") == ("p0", "q0", "eta_u")
    g_enu, m_enu = np.array([0, 0, 9.80665]), 2.3e-5 * np.array([0, math.cos(0.35), math.sin(0.35)])
    q_true = quat.from_euler_zyx(0.1, -0.2, 0.8)
    R = quat.to_matrix(q_true)
    t = np.arange(60) * DT
    acc, mag = np.tile(R.T @ g_enu, (60, 1)), np.tile(R.T @ m_enu, (60, 1))
    gyro = np.tile([0.01, 0.0, 0.0], (60, 1))  # constant bias, removed by the alignment
    for name in types():
        assert all(sp.name.startswith(name + ".") for sp in estimator_class(name).specs()), name  # its own block only
        est = make_estimator({"estimator.type": name, "alignment_samples": 10, "reference_frame": "enu"})
        assert isinstance(est, Estimator) and est.type_name == name
        q, P, info = est.step(0.0, gyro[0].tolist(), acc[0].tolist(), mag[0].tolist())
        assert q.shape == (4,) and P.shape == (4, 4) and isinstance(info, StepInfo) and info.correction == "aligning"
        # batch.estimate takes the object itself (reset first): same numbers as built from the config
        q1, P1 = estimate(t, gyro, acc, mag, estimator=est)
        q2, P2 = estimate(t, gyro, acc, mag, config={"estimator.type": name, "alignment_samples": 10, "reference_frame": "enu"})
        assert np.array_equal(q1, q2) and np.array_equal(P1, P2), name
        assert quat.angle_between(q1[-1], q_true) < 1e-6, name
