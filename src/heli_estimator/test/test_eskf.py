"""ESKF core tests (no ROS): Jacobians vs central differences, SO(3) helpers vs scipy, filter behaviour."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from heli_estimator import eskf
from heli_estimator.batch import estimate
from heli_estimator.registry import EstimatorSettings, make_estimator
from heli_msgs_py import quaternion as quat

DT = 0.02
G = 9.80665
RNG = np.random.default_rng(21)
UP = (0.0, 0.0, 1.0)
M_ENU = 2.3e-5 * np.array([0.0, math.cos(0.35), math.sin(0.35)])  # dip -20 deg (points up)


def central(fun, n: int, eps: float) -> np.ndarray:
    """d fun(dx) / d dx at 0 (columns), dx of size n."""
    cols = []
    for i in range(n):
        d = np.zeros(n)
        d[i] = eps
        cols.append((np.asarray(fun(d)) - np.asarray(fun(-d))) / (2 * eps))
    return np.stack(cols, axis=-1)


def make_filter(lever: bool = True, delay: bool = True, q=None, scale: bool | None = None) -> eskf.ESKF:
    q = quat.normalize(RNG.normal(size=4)) if q is None else q
    scale = lever if scale is None else scale
    n = 6 + 3 * lever + 3 * scale + delay
    f = eskf.ESKF(q, RNG.normal(0, 0.01, 3), np.eye(n) * 1e-4, UP, M_ENU, G, r0=RNG.normal(0, 0.03, 3), tau0=0.004,
                  lever_states=lever, delay_state=delay, scale_states=scale)
    if scale:
        f.s = list(RNG.normal(0, 0.01, 3))
    return f


def boxplus(f: eskf.ESKF, dx: np.ndarray) -> tuple[tuple, np.ndarray, np.ndarray, np.ndarray, float]:
    """True state x_hat [+] dx: (q * Exp(dtheta), b + db, r + dr, s + ds, tau + dtau)."""
    q = eskf.quat_mul(f.q, eskf.exp_quat(dx[0:3]))
    b = np.array(f.b) + dx[3:6]
    r = np.array(f.r) + (dx[f.i_r:f.i_r + 3] if f.i_r >= 0 else 0.0)
    s = np.array(f.s) + (dx[f.i_s:f.i_s + 3] if f.i_s >= 0 else 0.0)
    tau = f.tau + (dx[f.i_tau] if f.i_tau >= 0 else 0.0)
    return q, b, r, s, tau


def test_so3_helpers_against_scipy() -> None:
    for th in (2.0, 0.3, 1e-2, 1e-4, 0.0):
        phi = th * quat.normalize(RNG.normal(size=3)) if th > 0 else np.zeros(3)
        R = Rotation.from_rotvec(phi)
        assert np.allclose(quat.canonical(np.array(eskf.exp_quat(phi))), quat.canonical(R.as_quat(scalar_first=True)), atol=1e-14)
        assert np.allclose(eskf.rot_matrix_t(phi), R.as_matrix().T, atol=1e-14)
        assert np.allclose(eskf.log_quat(eskf.exp_quat(phi)), phi, atol=1e-12)
        # J_r: Exp(phi + d) ~ Exp(phi) Exp(J_r d)
        d = 1e-7 * RNG.normal(size=3)
        lhs = Rotation.from_rotvec(phi + d)
        rhs = R * Rotation.from_rotvec(eskf.jac_right(phi) @ d)
        assert (lhs.inv() * rhs).magnitude() < 1e-12
    q = quat.normalize(RNG.normal(size=4))
    v = RNG.normal(size=3)
    assert np.allclose(eskf.rotate(q, v), quat.to_matrix(q) @ v)
    assert np.allclose(eskf.rotate_inv(q, v), quat.to_matrix(q).T @ v)


@pytest.mark.parametrize("rate", [6.0, 0.5, 1e-5, 0.0])
@pytest.mark.parametrize("lever,delay", [(True, True), (False, False)])
def test_propagation_jacobian_against_central_differences(rate: float, lever: bool, delay: bool) -> None:
    f = make_filter(lever, delay)
    w_hist = [rate * quat.normalize(RNG.normal(size=3)) if rate > 0 else np.zeros(3) for _ in range(3)]
    for w in w_hist[:2]:
        f.predict(w, DT)
    x_hat = (f.q, np.array(f.b), f.tau, np.array(f.s))
    f.predict(w_hist[2], DT)
    phi_rows = f._phi[0:3].copy()
    wd = np.array(f.wdot)

    def err_next(dx: np.ndarray) -> np.ndarray:
        # true state before the step, propagated with the same raw gyro, compared with the filter's nominal
        q = eskf.quat_mul(x_hat[0], eskf.exp_quat(dx[0:3]))
        b = x_hat[1] + dx[3:6]
        tau = x_hat[2] + (dx[f.i_tau] if f.i_tau >= 0 else 0.0)
        sc = x_hat[3] + (dx[f.i_s:f.i_s + 3] if f.i_s >= 0 else 0.0)
        w = (1.0 + sc) * (w_hist[2] - b + (tau - 0.5 * DT) * wd)
        q1 = eskf.quat_mul(q, eskf.exp_quat(w * DT))
        return np.array(eskf.log_quat(eskf.quat_mul((f.q[0], -f.q[1], -f.q[2], -f.q[3]), q1)))

    J = central(err_next, f.n, 1e-6)
    assert np.max(np.abs(J - phi_rows)) < 1e-7, np.max(np.abs(J - phi_rows))
    w_int = (1.0 + x_hat[3]) * (w_hist[2] - x_hat[1] + (x_hat[2] - 0.5 * DT) * wd)
    assert np.allclose(phi_rows[:, :3], Rotation.from_rotvec(w_int * DT).as_matrix().T, atol=1e-14)
    assert np.allclose(f.propagation_rates(w_hist[2], DT)[0], w_int, rtol=1e-12)


def test_predict_derivatives_match_the_reference_functions() -> None:
    """predict's in-line three-point and Savitzky-Golay derivatives == gyro_derivative / smooth_derivative."""
    f = make_filter()
    ws = [tuple(RNG.normal(0, 1, 3)) for _ in range(9)]
    ts = []
    for w in ws:
        f.predict(w, DT)
        ts.append(f._t)
    assert np.allclose(f.wdot, eskf.gyro_derivative(list(zip(ts[-3:], ws[-3:], strict=True))), rtol=1e-12)
    wl = np.array(eskf.smooth_derivative(ws[-7:], DT))
    k = max(0.0, 1.0 - eskf.REGRESSOR_DEADZONE * math.sqrt(f.wdot_hf2) / np.linalg.norm(wl))
    assert np.allclose(f.wdot_lp, k * wl, rtol=1e-12)
    # the smoothed derivative is exact on a quadratic, the three-point one too
    t = np.arange(7) * DT
    quad = [tuple(np.array([1.0, -2.0, 0.5]) * (3.0 + 2.0 * tt + 5.0 * tt * tt)) for tt in t]
    assert np.allclose(eskf.smooth_derivative(quad, DT), np.array([1.0, -2.0, 0.5]) * (2.0 + 10.0 * t[-1]), rtol=1e-9)


@pytest.mark.parametrize("lever,delay", [(True, True), (True, False), (False, False)])
def test_accel_jacobian_against_central_differences(lever: bool, delay: bool) -> None:
    f = make_filter(lever, delay)
    for w in RNG.normal(0, 2.0, (3, 3)):
        f.predict(w, DT)
    w_m = np.array(f._hist[-1][1])
    a_m = RNG.normal(0, 3, 3)
    nu, rows = f.accel_rows(a_m)
    H = np.array(rows)
    wd = np.array(f.wdot)

    def pred(dx: np.ndarray) -> np.ndarray:
        q, b, r, sc, tau = boxplus(f, dx)
        w_a = (1.0 + sc) * (w_m - b + (tau - f.accel_delay) * wd)
        return np.array(eskf.accel_prediction(q, w_a, wd, r, UP, G))  # r: fixed without the states

    assert np.allclose(nu, a_m - pred(np.zeros(f.n)), atol=1e-12)
    J = central(pred, f.n, 1e-6)
    assert np.max(np.abs(J - H)) < 1e-6 * max(1.0, np.max(np.abs(H))), np.max(np.abs(J - H))
    assert np.max(np.abs(H[:, 3:6])) > 1e-3  # the bias columns are exercised (lever-arm term)  # noqa: PLR2004
    # the accelerometer's own delay: prediction = Exp(w_a T) g_b (+ lever), written out in accel_rows
    f.accel_delay = 0.009
    nu2, _ = f.accel_rows(a_m)
    ref = eskf.accel_prediction(f.q, f.w_a, wd, f.r, UP, G, 0.009)
    assert np.allclose(nu2, a_m - np.array(ref), atol=1e-12)


def test_lever_jacobians_against_central_differences() -> None:
    w, wd, r = RNG.normal(size=3) * 3, RNG.normal(size=3) * 20, RNG.normal(size=3) * 0.04
    A, C = (np.array(x) for x in eskf.lever_jacobians(w, wd, r))
    assert np.allclose(A, central(lambda d: eskf.lever_acceleration(w, wd, r + d), 3, 1e-7), atol=1e-7)
    assert np.allclose(C, central(lambda d: eskf.lever_acceleration(w + d, wd, r), 3, 1e-7), atol=1e-7)
    # fixed pivot: the specific force of a point on a spinning body is centripetal, -|w|^2 r_perp
    wz = np.array([0.0, 0.0, 4.0])
    assert np.allclose(eskf.lever_acceleration(wz, np.zeros(3), [0.05, 0.0, 0.1]), [-0.8, 0.0, 0.0])


def test_heading_jacobian_against_central_differences() -> None:
    f = make_filter(False, False, q=quat.from_euler_zyx(0.4, -0.6, 2.0))
    m_b = np.array(eskf.rotate_inv(f.q, M_ENU)) + RNG.normal(0, 2e-8, 3)
    psi, u, c, h2 = f.heading_parts(m_b)

    def head(d: np.ndarray) -> float:
        return eskf.heading(eskf.quat_mul(f.q, eskf.exp_quat(d)), m_b, f.up, f.e1, f.e2)

    J = central(head, 3, 1e-7)
    assert np.allclose(J, np.array(u) + np.array(c), atol=1e-7)
    assert abs(psi - head(np.zeros(3))) < 1e-15
    assert np.linalg.norm(c) > 0.05  # tilted, dipping field: the tilt coupling is there
    # heading_row: only the vertical part in H, the coupling in the variance
    f.P = np.diag([1e-4, 2e-4, 3e-4, 1e-6, 1e-6, 1e-6])
    nu, row, var = f.heading_row(m_b)
    assert nu == -psi and np.allclose(row[:3], u) and not any(row[3:])
    c = np.array(c)
    assert var == pytest.approx(f.mag_var / h2 + c @ f.P[:3, :3] @ c, rel=1e-12)
    assert h2 == pytest.approx((M_ENU[0] ** 2 + M_ENU[1] ** 2), rel=1e-2)


def test_dip_row_against_central_differences() -> None:
    """The dip row (a known field inclination): innovation = dip_ref - dip against the filter's vertical, and its
    H row = d dip / d dtheta by central differences; zero innovation when the dip matches."""
    f = make_filter(False, False, q=quat.from_euler_zyx(0.4, -0.6, 2.0))
    m_b = np.array(eskf.rotate_inv(f.q, M_ENU))
    dip_true = math.asin(-np.dot(M_ENU, UP) / np.linalg.norm(M_ENU))
    f.dip_ref = dip_true + 0.01

    def dip(d: np.ndarray) -> float:
        u = eskf.rotate_inv(eskf.quat_mul(f.q, eskf.exp_quat(d)), f.up)
        return math.asin(-np.dot(u, m_b) / np.linalg.norm(m_b))

    nu, row = f.dip_row(m_b)
    assert nu == pytest.approx(0.01, abs=1e-12)
    J = central(dip, 3, 1e-7)
    assert np.allclose(J, row[:3], atol=1e-8) and not any(row[3:])
    assert np.linalg.norm(row[:3]) > 0.5  # the field's dip moves with the tilt about the magnetic east axis


def _static_samples(q_true: np.ndarray, n: int, bias=(0.0, 0.0, 0.0), seed: int = 0):
    rng = np.random.default_rng(seed)
    R = quat.to_matrix(q_true)
    t = np.arange(n) * DT
    acc = np.tile(R.T @ [0, 0, G], (n, 1)) + rng.normal(0, 0.04, (n, 3))
    mag = np.tile(R.T @ M_ENU, (n, 1)) + rng.normal(0, 3e-7, (n, 3))
    gyro = np.asarray(bias) + rng.normal(0, 0.0066, (n, 3))
    return t, gyro, acc, mag


def test_fast_convergence_from_one_sample_and_bias_states() -> None:
    """Tilted start, no static window (1 sample): attitude within 0.5 deg in 2 s, the bias learned."""
    q_true = quat.from_euler_zyx(0.6, -0.5, 2.5)
    bias = (0.02, -0.015, 0.01)
    t, gyro, acc, mag = _static_samples(q_true, 3000, bias)
    q, _, est = estimate(t, gyro, acc, mag, config={"reference_frame": "enu", "alignment_samples": 1}, return_estimator=True)
    err = np.degrees(quat.angle_between(q, q_true))
    assert np.max(err[100:]) < 0.5
    assert np.allclose(est.bias, bias, atol=1.5e-3), est.bias
    assert est.counters["alignment_not_static"] == 1  # one sample cannot give the bias: the prior was used
    C = est.eskf.P
    assert np.allclose(C, C.T, rtol=0, atol=1e-15 * np.max(np.abs(C))) and np.linalg.eigvalsh(C)[0] > 0


def test_lever_arm_and_gyro_delay_states_learn_an_oscillation() -> None:
    """IMU 4 cm off the pivot, instantaneous gyro samples: r and tau converge, the error stays small."""
    n, sub = 3000, 20
    tf = np.arange(n * sub) * (DT / sub)
    roll, pitch = 0.5 * np.sin(2 * np.pi * 0.7 * tf), 0.4 * np.sin(2 * np.pi * 0.45 * tf + 1.0)
    e = np.stack([roll, pitch, 0 * tf], axis=1)
    de = np.gradient(e, tf, axis=0)
    w = np.stack([de[:, 0] - de[:, 2] * np.sin(pitch), de[:, 1] * np.cos(roll), -de[:, 1] * np.sin(roll)], axis=1)
    wd = np.gradient(w, tf, axis=0)
    qf = quat.from_euler_zyx(roll, pitch, 0 * tf)
    r = np.array([0.01, -0.02, 0.035])
    Rt = np.transpose(quat.to_matrix(qf), (0, 2, 1))
    f = Rt @ [0, 0, G] + np.cross(wd, r) + np.cross(w, np.cross(w, r))
    k = np.arange(n) * sub
    rng = np.random.default_rng(5)
    acc = f[k] + rng.normal(0, 0.04, (n, 3))
    mag = (Rt @ M_ENU)[k] + rng.normal(0, 3e-7, (n, 3))
    gyro = w[k] + rng.normal(0, 0.0066, (n, 3))
    t = np.arange(n) * DT
    # the motion starts at once: the window sees it (bias prior) and its rest is replayed
    cfg = {"reference_frame": "enu", "alignment_samples": 50}
    q, _, est = estimate(t, gyro, acc, mag, config=cfg, return_estimator=True)
    err = np.degrees(quat.angle_between(q[k * 0 + np.arange(n)], qf[k]))
    assert np.sqrt(np.mean(err[1500:] ** 2)) < 0.25
    assert np.allclose(est.eskf.r, r, atol=0.006), est.eskf.r
    assert abs(est.eskf.tau) < 0.002
    # without the lever-arm model the same data are much worse
    q0, _ = estimate(t, gyro, acc, mag, config={**cfg, "eskf.lever_arm_compensation": False})
    err0 = np.degrees(quat.angle_between(q0, qf[k]))
    assert np.sqrt(np.mean(err0[1500:] ** 2)) > 2 * np.sqrt(np.mean(err[1500:] ** 2))


def test_adaptive_accel_noise_and_chi2_gate() -> None:
    """0.3 g aliased vibration: R follows it, the tilt stays within a degree; a 2 g knock is rejected."""
    q_true = quat.from_euler_zyx(0.3, 0.2, 1.0)
    t, gyro, acc, mag = _static_samples(q_true, 2500)
    rng = np.random.default_rng(3)
    vib = 0.3 * G * np.sqrt(2) * np.sin(2 * np.pi * 37.0 * t[:, None] + rng.uniform(0, 6, 3))  # aliased to 13 Hz
    vib[:500] = 0.0
    acc2 = acc + vib
    acc2[1800] += [0.0, 2 * G, 0.0]  # a knock
    q, _, est = estimate(t, gyro, acc2, mag, config={"reference_frame": "enu", "alignment_samples": 50}, return_estimator=True)
    err = np.degrees(quat.angle_between(q, q_true))
    assert np.max(err[50:]) < 1.0
    assert np.sqrt(np.mean(err[600:] ** 2)) < 0.5
    sd = np.sqrt(est.eskf.accel_R)
    assert np.all(sd > 2.0) and np.all(sd < 4.0), sd  # 0.3 g rms = 2.9 m/s^2 per axis
    assert est.counters["accel_rejected"] >= 1
    # fixed noise (no adaptation): the same vibration tilts the estimate by much more
    qf, _ = estimate(t, gyro, acc2, mag, config={"reference_frame": "enu", "alignment_samples": 50, "eskf.accel_adapt_tau": 0.0,
                                                  "eskf.accel_chi2": 0.0})
    errf = np.degrees(quat.angle_between(qf, q_true))
    assert np.sqrt(np.mean(errf[600:] ** 2)) > 3 * np.sqrt(np.mean(err[600:] ** 2))


def test_mag_disturbance_gated_and_recovered() -> None:
    """A 60 % world-fixed disturbance for 5 s while yawing: heading held by the gyro, corrected again after."""
    n = 2500
    t = np.arange(n) * DT
    yaw = 0.8 * np.sin(2 * np.pi * 0.2 * t)
    q_true = quat.from_euler_zyx(0.2 + 0 * t, -0.1 + 0 * t, yaw)
    rng = np.random.default_rng(9)
    R = quat.to_matrix(q_true)
    env = ((t > 15) & (t < 20)).astype(float)
    m_world = M_ENU + env[:, None] * (0.6 * np.linalg.norm(M_ENU) * np.array([0.6, -0.48, 0.64]))
    mag = np.einsum("nji,nj->ni", R, m_world) + rng.normal(0, 3e-7, (n, 3))
    acc = np.einsum("nji,j->ni", R, [0, 0, G]) + rng.normal(0, 0.04, (n, 3))
    dyaw = np.gradient(yaw, DT)  # body rates of a yaw about the vertical at roll 0.2, pitch -0.1
    gyro = np.stack([-dyaw * math.sin(-0.1), dyaw * math.cos(-0.1) * math.sin(0.2), dyaw * math.cos(-0.1) * math.cos(0.2)], axis=1)
    gyro += rng.normal(0, 0.0066, (n, 3))
    q, _, est = estimate(t, gyro, acc, mag, config={"reference_frame": "enu", "alignment_samples": 50}, return_estimator=True)
    err = np.degrees(quat.angle_between(q, q_true))
    assert np.max(err[(t > 15) & (t < 22)]) < 1.0
    assert np.max(err[t > 22]) < 0.6
    assert est.counters["mag_gated"] > 200
    qn, _ = estimate(t, gyro, acc, mag, config={"reference_frame": "enu", "alignment_samples": 50, "eskf.gates": False})
    assert np.max(np.degrees(quat.angle_between(qn, q_true))[(t > 15) & (t < 20)]) > 10.0


def test_eskf_input_faults_and_counters() -> None:
    est = make_estimator({"alignment_samples": 5})
    g, m = [0.0, 0.0, 9.8], [0.0, 2e-5, -1e-5]
    for k in range(5):
        q, _, _ = est.step(k * DT, [0, 0, 0], g, m)
        assert np.allclose(q, [1, 0, 0, 0])  # output during alignment
    assert est.aligned and est.eskf is not None
    est.step(5 * DT, [np.nan, 0, 0], g, m)
    est.step(6 * DT, [0, 0, 0], [np.inf, 0, 0], m)
    est.step(7 * DT, [0, 0, 0], [0, 0, 0], m)
    est.step(8 * DT, [0, 0, 0], g, [np.nan, 0, 0])
    est.step(9 * DT, [0, 0, 0], g, None)
    est.step(10 * DT, [0, 0, 0], g, [0, 4e-5, -2e-5])  # twice the field: gated
    est.step(11 * DT, [0, 0, 0], [0, 0, 40.0], m)  # a 3 g knock: rejected
    est.step(11 * DT, [0, 0, 0], g, m)  # stamp not advancing: dt_nominal, counted
    c = est.counters
    assert c["gyro_invalid"] == 1 and c["accel_invalid"] == 2 and c["mag_invalid"] == 1 and c["mag_missing"] == 1
    assert c["mag_gated"] == 1 and c["accel_rejected"] == 1 and c["dt_invalid"] == 1
    assert c["gravity_only"] >= 3 and c["heading_only"] >= 1
    assert np.all(np.isfinite(est.q)) and abs(np.linalg.norm(est.q) - 1) < 1e-12
    assert np.linalg.matrix_rank(est.P) == 3 and np.all(np.linalg.eigvalsh(est.P) > -1e-18)  # 4x4 of a 3-dof attitude
    s = EstimatorSettings.from_params({"alignment_samples": 5, "eskf.accel_chi2": 20.0})
    assert est.reconfigure(s.common, s.block) is False and est.eskf.accel_chi2 == 20.0
    s = EstimatorSettings.from_params({"alignment_samples": 5, "eskf.imu_position": [0.0, 0.0, 0.02]})
    assert est.reconfigure(s.common, s.block) is True and est.eskf is None and not est.aligned  # a prior: new alignment


def test_rig_frame_and_modes_on_static_data() -> None:
    q_true = quat.from_euler_zyx(0.1, -0.2, 0.8)
    t, gyro, acc, mag = _static_samples(q_true, 300, bias=(0.01, 0.0, 0.0))
    q, _ = estimate(t, gyro, acc, mag, config={"alignment_samples": 100})
    assert np.max(np.degrees(quat.angle_between(q[100:], [1, 0, 0, 0]))) < 0.3  # rig: the start is the identity
    q, _ = estimate(t, gyro, acc, mag, config={"alignment_samples": 100, "reference_frame": "enu"})
    err = np.degrees(quat.angle_between(q[99:], q_true))  # from the TRIAD of the window's means on
    assert np.max(err) < 0.4 and np.mean(err[-100:]) < 0.15


def _tilt_deg(q: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)))


def test_level_reference_rig_frame_averages_the_window_away() -> None:
    """Rig frame, 0.8 m/s^2 accelerometer noise (the plant's broadband vibration): by default the frame's
    vertical is the 2 s window's mean (its error stays as an offset, the start is the identity);
    ``eskf.level_reference``: z along gravity, the initial tilt measured, the window's error averaged away."""
    cfg = {"alignment_samples": 100}
    q_true = quat.from_euler_zyx(0.08, -0.05, 0.0)  # yaw 0: x = the initial heading
    t, gyro, acc, mag = _static_samples(q_true, 3000, seed=4)
    acc = acc + np.random.default_rng(8).normal(0.0, 0.8, acc.shape)
    q, _ = estimate(t, gyro, acc, mag, config=cfg)
    assert np.degrees(quat.angle_between(q[100], [1, 0, 0, 0])) < 0.5  # the start is the identity
    q, _, est = estimate(t, gyro, acc, mag, config={**cfg, "eskf.level_reference": True}, return_estimator=True)
    assert np.allclose(est.eskf.up, (0.0, 0.0, 1.0))
    err = np.degrees(quat.angle_between(q, q_true))
    assert err[100] < 1.5 and np.mean(err[-1000:]) < 0.8, (err[100], np.mean(err[-1000:]))  # the tilt, not the identity
    # level starts: both frames are the truth's, up to the window's mean vertical (the default keeps it)
    window, late, rms, rms_level = [], [], [], []
    for s in range(6):
        t, gyro, acc, mag = _static_samples(np.array([1.0, 0.0, 0.0, 0.0]), 3000, seed=s)
        acc = acc + np.random.default_rng(100 + s).normal(0.0, 0.8, acc.shape)
        a0 = acc[:100].mean(axis=0)
        window.append(math.degrees(math.acos(a0[2] / np.linalg.norm(a0))))
        q, _ = estimate(t, gyro, acc, mag, config=cfg)
        ql, _ = estimate(t, gyro, acc, mag, config={**cfg, "eskf.level_reference": True})
        late.append(_tilt_deg(q)[-1500:].mean())
        rms.append(np.sqrt(np.mean(_tilt_deg(q)[200:] ** 2)))
        rms_level.append(np.sqrt(np.mean(_tilt_deg(ql)[200:] ** 2)))
    assert abs(np.mean(late) - np.mean(window)) < 0.25, (window, late)  # (0.74 / 0.82 deg here)
    assert np.mean(rms_level) < 0.6 * np.mean(rms), (rms, rms_level)  # (0.39 / 0.86 deg)


def test_accel_noise_from_window_starts_at_the_measured_vibration() -> None:
    """``eskf.accel_noise_from_window``: the adaptive R starts at the alignment window's per-axis variance
    (0.3 g of vibration: 2.9 m/s^2 rms), not at the first innovation squared."""
    q_true = quat.from_euler_zyx(0.3, 0.2, 1.0)
    t, gyro, acc, mag = _static_samples(q_true, 60)
    rng = np.random.default_rng(3)
    acc = acc + 0.3 * G * np.sqrt(2) * np.sin(2 * np.pi * 37.0 * t[:, None] + rng.uniform(0, 6, 3))
    cfg = {"reference_frame": "enu", "alignment_samples": 50}
    est = make_estimator({**cfg, "eskf.accel_noise_from_window": True})
    for k in range(50):
        est.step(t[k], gyro[k], acc[k], mag[k])
    assert est.aligned
    assert np.allclose(est.eskf.accel_R, acc[:50].var(axis=0), rtol=1e-9), (est.eskf.accel_R, acc[:50].var(axis=0))
    est.step(t[50], gyro[50], acc[50], mag[50])
    sd = np.sqrt(est.eskf.accel_R)
    assert np.all(sd > 2.0) and np.all(sd < 4.0), sd
    est0 = make_estimator({**cfg, "eskf.accel_noise_from_window": False})  # the first innovation squared (one draw)
    for k in range(51):
        est0.step(t[k], gyro[k], acc[k], mag[k])
    assert not np.allclose(est0.eskf.accel_R, est.eskf.accel_R, rtol=0.05)


def test_dip_from_window_is_a_second_vertical_under_vibration() -> None:
    """``eskf.mag_dip_from_window`` (default, with ``eskf.mag_dip_std``): the dip row against the alignment
    window's dip (no field model given): the reference is the window's, and under 0.8 m/s^2 of accelerometer
    noise after the window, on a board at rest, the field holds the tilt about the field's east axis better
    than the accelerometer alone (the row's gates open: the accelerometer vibrates, the rate is still)."""
    q_true = quat.from_euler_zyx(0.3, -0.2, 1.0)
    cfg = {"reference_frame": "enu", "alignment_samples": 50}
    opt = {**cfg, "eskf.mag_dip": 1.2}  # mag_dip unused
    rms, rms_dip = [], []
    for s in range(4):
        t, gyro, acc, mag = _static_samples(q_true, 3000, seed=s)
        acc[50:] += np.random.default_rng(50 + s).normal(0.0, 0.8, (len(t) - 50, 3))
        q, _, est = estimate(t, gyro, acc, mag, config=opt, return_estimator=True)
        f = est.eskf
        assert f.dip_var == pytest.approx(1e-4) and f.dip_ref == est.dip_ref  # the window's dip, not mag_dip
        assert abs(f.dip_ref - 1.2) > 0.1
        q0, _ = estimate(t, gyro, acc, mag, config={**cfg, "eskf.mag_dip_std": 0.0})
        rms.append(np.sqrt(np.mean(np.degrees(quat.angle_between(q0, q_true))[500:] ** 2)))
        rms_dip.append(np.sqrt(np.mean(np.degrees(quat.angle_between(q, q_true))[500:] ** 2)))
    assert np.mean(rms_dip) < 0.85 * np.mean(rms), (rms, rms_dip)  # (0.34 / 0.25 deg here)


def test_window_dip_row_acts_only_where_its_evidence_is_good() -> None:
    """The window's dip row (defaults) changes nothing where it would not help (issue 27): with a quiet
    accelerometer (it is the better vertical), in continuous motion (the dip's calibration residual changes with
    the pose), and after a vibrating window (its dip is off by the window's noise for good: no row at all);
    with those gates off it does act on the same samples."""
    q_true = quat.from_euler_zyx(0.3, -0.2, 1.0)
    cfg = {"reference_frame": "enu", "alignment_samples": 50}
    off = {**cfg, "eskf.mag_dip_std": 0.0}

    def same(t, gyro, acc, mag, **over) -> bool:
        q, _ = estimate(t, gyro, acc, mag, config={**cfg, **over})
        q0, _ = estimate(t, gyro, acc, mag, config=off)
        return bool(np.array_equal(q, q0))

    t, gyro, acc, mag = _static_samples(q_true, 1500, seed=3)  # quiet accelerometer, at rest
    assert same(t, gyro, acc, mag)
    assert not same(t, gyro, acc, mag, **{"eskf.mag_dip_min_accel_std": 0.0})
    # continuous motion (0.3 rad/s about x, 1 rad/s), vibrating accelerometer after the window
    ang = np.where(t > 1.0, 0.3 * np.sin(t - 1.0), 0.0)
    rot = [quat.multiply(q_true, quat.from_euler_zyx(a, 0.0, 0.0)) for a in ang]
    w = np.zeros((len(t), 3))
    w[:, 0] = np.gradient(ang, DT)
    rng = np.random.default_rng(4)
    acc = np.array([quat.to_matrix(q).T @ [0, 0, G] for q in rot]) + rng.normal(0, 0.04, (len(t), 3))
    acc[50:] += rng.normal(0.0, 0.8, (len(t) - 50, 3))
    mag = np.array([quat.to_matrix(q).T @ M_ENU for q in rot]) + rng.normal(0, 3e-7, (len(t), 3))
    gyro = w + rng.normal(0, 0.0066, (len(t), 3))
    assert same(t, gyro, acc, mag)
    assert not same(t, gyro, acc, mag, **{"eskf.mag_dip_still_rate": 0.0})
    # a vibrating window: no window dip row
    t, gyro, acc, mag = _static_samples(q_true, 1500, seed=5)
    acc += np.random.default_rng(6).normal(0.0, 0.8, acc.shape)
    _, _, est = estimate(t, gyro, acc, mag, config=cfg, return_estimator=True)
    assert est.eskf.dip_var == 0.0
    assert same(t, gyro, acc, mag)
    _, _, est = estimate(t, gyro, acc, mag, config={**cfg, "eskf.mag_dip_window_std_max": 0.0}, return_estimator=True)
    assert est.eskf.dip_var == pytest.approx(1e-4)


def test_dip_row_noise_grows_with_the_field_norm_error() -> None:
    """``eskf.mag_dip_norm_scale`` k: the dip row's variance is mag_dip_std^2 + (k | |m| / m_norm - 1 |)^2 (a field
    off in norm here is off in dip too: its calibration residual at this pose), so the same dip innovation tilts
    the estimate less when the field's norm is off; with k = 0 the norm does not matter."""
    q0 = quat.from_euler_zyx(0.2, -0.3, 0.7)

    def tilt_step(k: float, norm: float) -> float:
        f = make_filter(False, False, q=q0)
        f.m_norm, f.dip_var, f.dip_norm_k = float(np.linalg.norm(M_ENU)), 0.01**2, k
        f.dip_ref = math.asin(-np.dot(M_ENU, UP) / np.linalg.norm(M_ENU)) + 0.01  # a 0.01 rad dip innovation
        f.field_gates = (0.05, 0.1)
        m_b = norm * np.array(eskf.rotate_inv(f.q, M_ENU))
        f.correct(None, m_b, DT)
        assert f.field_err[0] == pytest.approx(abs(norm - 1.0), abs=1e-9)
        return math.degrees(quat.angle_between(np.array(f.q), q0))

    assert tilt_step(0.0, 1.03) == pytest.approx(tilt_step(0.0, 1.0), rel=1e-9)
    assert tilt_step(3.0, 1.0) == pytest.approx(tilt_step(0.0, 1.0), rel=1e-9)  # a matching norm: no change
    assert tilt_step(3.0, 1.03) < 0.5 * tilt_step(3.0, 1.0)  # std 0.01 -> sqrt(0.01^2 + 0.09^2) rad


@pytest.mark.slow
def test_million_updates_eskf_p_spd_unit_q() -> None:
    """10^6 predict + correct updates of the ESKF core (10 states) on noisy moving data: P symmetric
    positive definite, |q| = 1, still on the truth (~60 s: the per-update core, not vectorised)."""
    n = 1_000_000
    rng = np.random.default_rng(13)
    f = make_filter(True, True, q=np.array([1.0, 0, 0, 0]), scale=False)  # the default: 10 states
    f.b = [0.0, 0.0, 0.0]
    f.r = [0.0, 0.0, 0.0]
    f.P = np.diag([1e-4] * 3 + [1e-6] * 3 + [1e-4] * 3 + [2.5e-5])
    f.tau = 0.0
    f.accel_chi2 = 16.3
    t = np.arange(n) * DT
    w = np.stack([0.8 * np.sin(0.5 * t), 0.6 * np.sin(0.31 * t + 1), 0.7 * np.sin(0.17 * t + 2)], axis=1)
    gyro = (w + rng.normal(0, 0.0066, (n, 3))).tolist()
    acc = np.empty((n, 3))
    mag = np.empty((n, 3))
    q = (1.0, 0.0, 0.0, 0.0)
    for k0 in range(0, n, 1000):  # truth: the same exact integration in chunks (gyro sample = interval mean)
        qs = []
        for k in range(k0, k0 + 1000):
            q = eskf.quat_mul(q, eskf.exp_quat(w[k] * DT))
            qs.append(q)
        Rt = np.transpose(quat.to_matrix(np.array(qs)), (0, 2, 1))
        acc[k0:k0 + 1000] = Rt @ [0, 0, G]
        mag[k0:k0 + 1000] = Rt @ M_ENU
    acc += rng.normal(0, 0.04, acc.shape)
    mag += rng.normal(0, 3e-7, mag.shape)
    acc_l, mag_l = acc.tolist(), mag.tolist()
    worst_norm, worst_asym, min_eig = 0.0, 0.0, np.inf
    f.tau = 0.5 * DT
    for k in range(n):
        f.predict(gyro[k], DT)
        f.correct(acc_l[k], mag_l[k] if k % 50 else None, DT, 10.8)  # every 50th without the field
        if k % 97 == 0:
            P = f.P
            worst_asym = max(worst_asym, float(np.max(np.abs(P - P.T)) / np.max(np.abs(P))))
            min_eig = min(min_eig, float(np.linalg.eigvalsh(0.5 * (P + P.T))[0]))
        worst_norm = max(worst_norm, abs(math.sqrt(sum(x * x for x in f.q)) - 1.0))
    assert worst_norm < 1e-12
    assert worst_asym < 1e-13
    assert min_eig > 0.0
    assert np.all(np.isfinite(f.P))
    assert quat.angle_between(np.array(f.q), np.array(q)) < 0.01


@pytest.mark.parametrize("update", ["heading", "vector"])
def test_field_chi2_is_the_whole_field_block(update: str) -> None:
    """``chi2_mag`` = nu^T S^-1 nu over every field row of the update: heading + the window's dip row (2 rows, the
    2x2 inverse written out) and the ablation's whole field vector (3 rows), the accelerometer's rows beside them."""
    q_true = quat.from_euler_zyx(0.3, -0.2, 1.0)
    t, gyro, acc, mag = _static_samples(q_true, 300, seed=2)
    _, _, est = estimate(t, gyro, acc, mag, config={"reference_frame": "enu", "alignment_samples": 50,
                                                     "eskf.mag_update": update}, return_estimator=True)
    f = est.eskf
    f.field_gates, f.dip_gate = None, None  # the rows themselves, no gate in the way
    assert f.mag_vector == (update == "vector") and f.dip_var > 0.0
    a_m, m_b = acc[-1], mag[-1] + np.array([1e-6, -2e-6, 3e-6])  # a field off in every body axis
    u = f.up_body()
    _, rows_a = f.accel_rows(a_m, u)
    if update == "vector":
        nu_m, rows_m = f.magvec_rows(m_b)
        nu_m, rows_m, r_m = list(nu_m), list(rows_m), [f.mag_var] * 3
    else:
        nu_h, row_h, r_h = f.heading_row(m_b, u)
        nu_d, row_d = f.dip_row(m_b, u)
        en = abs(np.linalg.norm(m_b) / f.m_norm - 1.0)
        nu_m, rows_m, r_m = [nu_h, nu_d], [row_h, row_d], [r_h, f.dip_var + (f.dip_norm_k * en) ** 2]
    H = np.array([*rows_a, *rows_m])
    S = H @ f.P @ H.T + np.diag([*f.accel_R, *r_m])  # the accel R before this sample's adaptation: field block only
    nu = np.array(nu_m)
    want = float(nu @ np.linalg.solve(S[3:, 3:], nu))
    f.correct(a_m, m_b, DT, mag_chi2=0.0)
    assert f.chi2_mag == pytest.approx(want, rel=1e-9)
