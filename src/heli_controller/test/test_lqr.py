"""LQR (controller.type lqr) on its own linear plant, no ROS: the 50 Hz gain stabilises the
augmented discrete model, the integral action removes a constant input disturbance (the
gravity torque's role), the flapping observer converges, weights are checked and redesign live."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from heli_controller import lqr
from heli_controller.config import load_params
from heli_controller.controller import make_controller
from heli_msgs_py.units import wrap_angle

TS = 0.02


@pytest.fixture
def values():
    v = load_params()
    v["controller.type"] = "lqr"
    v["lqr.rate_filter_time_constant"] = 0.0  # the pure-math loops below measure the rates exactly
    return v


def test_plant_file_and_discretisation():
    p = lqr.load_plant()
    assert p.n == 10 and p.states[:6] == ("roll", "pitch", "yaw", "p", "q", "r")
    assert 0.0 < p.collective < 0.1  # the model's hover_collective (tests/test_heli_controller_lqr_plant.py: equal)
    ad, bd = lqr.discretize(p.a, p.b, TS)
    assert ad == pytest.approx(scipy.linalg.expm(p.a * TS))
    # ZOH input matrix = int_0^Ts expm(A s) ds B (trapezoid on a fine grid)
    s = np.linspace(0.0, TS, 401)
    integ = np.trapezoid([scipy.linalg.expm(p.a * x) for x in s], s, axis=0)
    assert bd == pytest.approx(integ @ p.b, rel=1e-5, abs=1e-10)
    assert np.max(np.abs(np.linalg.eigvals(ad))) > 1.0  # the hover is unstable open loop (CG above the pivot)


def test_gain_stabilises_the_augmented_discrete_model(values):
    c = make_controller(values)
    p = c.plant
    ad, bd = lqr.discretize(p.a, p.b, TS)
    aa, ba = lqr.augment(ad, bd, TS)
    rho = np.max(np.abs(np.linalg.eigvals(aa - ba @ c.gain)))
    assert rho < 1.0 and rho == pytest.approx(c.design.spectral_radius)
    assert c.gain.shape == (3, p.n + 3)


def _linear_loop(c: lqr.LqrController, ref: np.ndarray, d: np.ndarray, n: int, x0: np.ndarray | None = None):
    """The controller on its own discrete linear plant with a constant input disturbance d."""
    ad, bd = c.design.ad, c.design.bd
    x = np.zeros(c.plant.n) if x0 is None else x0.copy()
    us = []
    for _ in range(n):
        u = np.array(c.update(ref, x[:3], x[3:6], TS)[1:])
        x = ad @ x + bd @ (u + d)
        us.append(u)
    return x, np.array(us)


def test_integral_action_removes_a_constant_disturbance(values):
    d = np.array([0.05, -0.08, 0.002])  # constant input disturbance (model units)
    c = make_controller(values)
    x, us = _linear_loop(c, np.zeros(3), d, 1500)  # 30 s at hover
    assert x[:3] == pytest.approx(0.0, abs=1e-6)  # no steady-state error
    assert us[-1] == pytest.approx(-d, abs=1e-6)  # the integral supplies the input that cancels d
    c = make_controller(values)
    ref = np.array([0.1, -0.05, 0.2])
    x, us = _linear_loop(c, ref, d, 1500)  # away from hover the gravity stiffness adds to d
    assert x[:3] == pytest.approx(ref, abs=1e-6)
    assert c.design.ad @ x + c.design.bd @ (us[-1] + d) == pytest.approx(x, abs=1e-8)  # at rest there


def test_flapping_observer_converges(values):
    c = make_controller(values)
    x0 = np.zeros(c.plant.n)
    x0[6:] = [0.02, -0.01, 0.03, 0.01]  # unknown initial flapping; the observer starts at zero
    x, _ = _linear_loop(c, np.zeros(3), np.zeros(3), 100, x0)  # 2 s: > 6 flybar time constants (0.3 s)
    # estimation error e[k+1] = Ad_zz e[k]: the flapping's own (stable) dynamics, no injection gain
    azz = c.design.ad[6:, 6:]
    assert x[6:] - c.z_hat == pytest.approx(np.linalg.matrix_power(azz, 100) @ x0[6:], abs=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(azz))) < 0.95
    assert np.max(np.abs(x[6:] - c.z_hat)) < 0.01 * np.max(np.abs(x0[6:]))


def test_without_integral_weight_a_disturbance_leaves_an_error(values):
    values["lqr.q_integral"] = [1e-9, 1e-9, 1e-9]
    c = make_controller(values)
    x, _ = _linear_loop(c, np.zeros(3), np.array([0.05, -0.08, 0.0]), 1500)
    assert np.max(np.abs(x[:2])) > 1e-3  # the integral is what removes it above


def test_weights_checked_and_gain_recomputed_on_configure(values):
    c = make_controller(values)
    k0 = c.gain.copy()
    new = dict(values, **{"lqr.q_attitude": [4000.0, 4000.0, 1000.0]})
    assert lqr.LqrController.check(new) is None
    c.configure(new)
    assert not np.allclose(c.gain, k0)
    assert np.allclose(c.gain, make_controller(new).gain)
    assert "must have 3 values" in lqr.LqrController.check(dict(values, **{"lqr.r": [1.0, 1.0]}))
    reason = lqr.LqrController.check(dict(values, **{"lqr.q_integral": [0.0, 0.0, 0.0]}))  # integrators unobservable in J
    assert reason and reason.startswith("lqr:"), reason
    assert "lqr.plant_file" in lqr.LqrController.check(dict(values, **{"lqr.plant_file": "/nonexistent/plant.yaml"}))
    assert values["lqr.plant_file"] == ""  # the spec's default: the package's plant file; the key is required (no fallback)
    with pytest.raises(KeyError, match=r"lqr\.plant_file"):
        lqr.LqrController.check({k: v for k, v in values.items() if k != "lqr.plant_file"})


def test_saturation_and_antiwindup(values):
    c = make_controller(values)
    for _ in range(500):  # a huge error: inputs at their limits, integral must not wind up
        u = c.update([1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], TS)
    assert max(abs(u[1]), abs(u[2])) == pytest.approx(1.0)
    assert np.all(np.abs(c.xi) <= values["lqr.integral_limit"])
    st = np.array(c.state_values()).reshape(3, 8)
    assert st[0, 7] == 1.0 and st[1, 7] == 1.0  # saturated flags
    assert st[:, 6] == pytest.approx(u[1:])  # output field = the command


def test_yaw_error_wrapped_like_the_pid(values):
    c = make_controller(values)
    u1 = c.update([0.0, 0.0, np.pi - 0.01], [0.0, 0.0, -np.pi + 0.01], [0.0, 0.0, 0.0], TS)  # 0.02 rad apart
    c.reset()
    u2 = c.update([0.0, 0.0, 0.0], [0.0, 0.0, 0.02], [0.0, 0.0, 0.0], TS)  # y - r = +0.02 both times
    assert u1 == pytest.approx(u2)


def test_rate_filter_first_order(values):
    """lqr.rate_filter_time_constant tau: the rates the law sees follow a rate step as 1 - (tau/(tau+Ts))^k."""
    values["lqr.rate_filter_time_constant"] = 0.1
    values["lqr.q_integral"] = [3000.0, 3000.0, 3000.0]
    c = make_controller(values)
    c.update([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], TS)
    for k in range(1, 6):
        c.update([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], TS)
        assert c.w_f[0] == pytest.approx(1.0 - (0.1 / 0.12) ** k)


def _step_overshoot(values, tau_r: float, n: int = 300) -> tuple[float, np.ndarray]:
    """Roll overshoot (fraction) of a 0.2 rad roll step on the linear plant, with lqr.reference_filter_time_constant tau_r."""
    values["lqr.reference_filter_time_constant"] = tau_r
    c = make_controller(values)
    ad, bd = c.design.ad, c.design.bd
    x = np.zeros(c.plant.n)
    c.update(np.zeros(3), x[:3], x[3:6], TS)  # the reference before the step: 0
    ys, us = [], []
    for _ in range(n):
        u = np.array(c.update([0.2, 0.0, 0.0], x[:3], x[3:6], TS)[1:])
        x = ad @ x + bd @ u
        ys.append(x[0])
        us.append(u)
    return max(ys) / 0.2 - 1.0, np.array(us)


def test_reference_filter_smooths_the_step(values):
    """lqr.reference_filter_time_constant: the filtered reference follows a step as 1 - (tau/(tau+Ts))^k; the loop then
    overshoots less and asks for a smaller first input than the raw step (fails without the filter's effect)."""
    os_raw, u_raw = _step_overshoot(values, 0.0)
    os_f, u_f = _step_overshoot(values, 0.6)
    assert os_raw > 0.02  # today's weights overshoot a raw step
    assert os_f < 0.3 * os_raw  # 24 % -> 4 % (integral action: the error the raw step leaves for it to wind up)
    assert abs(u_f[0, 0]) < 0.2 * abs(u_raw[0, 0])
    values["lqr.reference_filter_time_constant"] = 0.1
    c = make_controller(values)
    c.update([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], TS)
    for k in range(1, 6):
        c.update([1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], TS)
        assert c.r_f[0] == pytest.approx(1.0 - (0.1 / 0.12) ** k)
        assert c.state_values()[0] == pytest.approx(c.r_f[0])  # pid_state reports the reference the law follows


def test_reference_filter_default_off_leaves_outputs_unchanged(values, monkeypatch):
    """Default 0, the spec's (load_params fills it in): on a random sequence the prefilter never runs and the law
    follows the raw reference, bit for bit. The key is required: the spec holds the one default (no fallback)."""
    assert {s.name: s.default for s in lqr.LqrController.specs()}["lqr.reference_filter_time_constant"] == 0.0
    assert values["lqr.reference_filter_time_constant"] == 0.0  # from the spec: config/pid.yaml does not set it
    rng = np.random.default_rng(1)
    seq = rng.normal(0.0, 0.3, (200, 9))
    c = make_controller(values)
    monkeypatch.setattr(c, "_prefilter", lambda *a: pytest.fail("the prefilter ran at its default 0"))
    for row in seq:
        c.update(row[:3], row[3:6], row[6:], TS)
        assert c.state_values()[0::8] == list(row[:3]) and c.r_f is None
    missing = {k: v for k, v in values.items() if k != "lqr.reference_filter_time_constant"}
    with pytest.raises(KeyError, match=r"lqr\.reference_filter_time_constant"):
        make_controller(missing)


def test_reference_filter_bumpless_wrapped_and_finite(values):
    values["lqr.reference_filter_time_constant"] = 0.5
    c = make_controller(values)
    # after a reset the filter starts at the measured attitude: the first error is Ts/(tau+Ts) of the reference change
    c.update([0.3, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0], TS)
    assert c.r_f[0] == pytest.approx(0.1 + 0.2 * TS / (0.5 + TS))
    c.reset()
    assert c.r_f is None
    # yaw across +-pi: the short way round, wrapped
    c.update([0.0, 0.0, -np.pi + 0.05], [0.0, 0.0, np.pi - 0.05], [0.0, 0.0, 0.0], TS)
    assert np.pi - 0.05 < c.r_f[2] <= np.pi or -np.pi < c.r_f[2] < -np.pi + 0.05
    # a non-finite sample: NonFiniteOutput as without the filter, and it does not stay in the filter
    from heli_controller.controller import NonFiniteOutput

    with pytest.raises(NonFiniteOutput):
        c.update([np.nan, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], TS)
    assert c.r_f is None
    c.reset()
    for r in (1e6, -1e6, 1e300):  # huge references: the wrapped filter stays finite
        out = c.update([r, r, r], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1e3)
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(c.r_f))


def test_design_delay_default_off_is_todays_law(values):
    """lqr.design_delay_samples default 0 (the spec's; load_params fills it in): K is the DARE gain of augment() and the
    outputs are today's law bit for bit on a random sequence (u = -K [e, w, z_hat, xi], z_hat driven by u[k], xi += Ts e;
    e wrapped; small enough not to saturate). A saturating sequence gave identical outputs and states to main's lqr.py before the
    option (a script, heli_controller README). The key is required: the spec holds the one default."""
    assert {s.name: s.default for s in lqr.LqrController.specs()}["lqr.design_delay_samples"] == 0
    assert values["lqr.design_delay_samples"] == 0
    c = make_controller(values)
    d, n = c.design, c.plant.n
    aa, ba = lqr.augment(d.ad, d.bd, TS)
    q = np.diag(lqr.weights_of(values).q_diag(n - 6))
    r = np.diag(values["lqr.r"])
    pp = scipy.linalg.solve_discrete_are(aa, ba, q, r)
    assert c.gain.shape == (3, n + 3) and np.array_equal(c.gain, np.linalg.solve(r + ba.T @ pp @ ba, ba.T @ pp @ aa))
    rng = np.random.default_rng(2)
    z, xi = np.zeros(n - 6), np.zeros(3)
    for row in rng.normal(0.0, 1e-3, (300, 9)):
        e = wrap_angle(row[3:6] - row[:3])
        x = np.concatenate([e, row[6:], z, xi])
        u = -c.gain @ x
        assert c.update(row[:3], row[3:6], row[6:], TS)[1:] == tuple(float(v) for v in u)
        xm = np.concatenate([row[3:6], row[6:]])
        z = d.ad[6:, :6] @ xm + d.ad[6:, 6:] @ z + d.bd[6:] @ u
        xi = xi + TS * e
    missing = {k: v for k, v in values.items() if k != "lqr.design_delay_samples"}
    with pytest.raises(KeyError, match=r"lqr\.design_delay_samples"):
        make_controller(missing)


def test_design_delay_checked(values):
    for bad in (2, -1, 0.5, True):
        values["lqr.design_delay_samples"] = bad
        assert "design_delay_samples" in lqr.LqrController.check(values)
    values["lqr.design_delay_samples"] = 1
    assert lqr.LqrController.check(values) is None


def test_design_delay_closed_loop_is_the_design_on_the_delayed_plant(values):
    """delay 1 on the plant it assumes (x[k+1] = Ad x + Bd u[k-1]): the observer, driven by u[k-1], tracks the
    flapping exactly, so the loop runs as X[k+1] = (Aa - Ba K) X[k] on X = [x, u[k-1], xi] (eigenvalues < 1);
    today's observer input u[k] on the same loop would leave z_hat off the true flapping."""
    values["lqr.design_delay_samples"] = 1
    c = make_controller(values)
    p = c.plant
    ad, bd = c.design.ad, c.design.bd
    aa, ba = lqr.augment_delay(ad, bd, TS)
    acl = aa - ba @ c.gain
    assert c.gain.shape == (3, p.n + 6)
    assert np.max(np.abs(np.linalg.eigvals(acl))) == pytest.approx(c.design.spectral_radius) and c.design.spectral_radius < 1.0
    x = np.zeros(p.n)
    x[:3] = [0.01, -0.01, 0.02]  # small: no saturation
    big_x = np.concatenate([x, np.zeros(6)])
    u_prev = np.zeros(3)
    z_now, off = np.zeros(p.n - 6), 0.0  # the observer fed u[k] instead: how far it gets from the flapping
    for _ in range(200):
        xm = x[:6].copy()
        u = np.array(c.update(np.zeros(3), x[:3], x[3:6], TS)[1:])
        z_now = ad[6:, :6] @ xm + ad[6:, 6:] @ z_now + bd[6:] @ u
        x = ad @ x + bd @ u_prev
        u_prev = u
        big_x = acl @ big_x
        off = max(off, float(np.max(np.abs(z_now - x[6:]))))
        assert np.allclose(c.z_hat, x[6:], atol=1e-12)
        assert np.allclose(np.concatenate([x, c.u_prev, c.xi]), big_x, atol=1e-12)
    assert np.max(np.abs(x[:3])) < 1e-3  # and it converges
    assert off > 1e-4


def test_design_delay_switched_live(values):
    c = make_controller(values)
    values["lqr.design_delay_samples"] = 1
    c.configure(values)
    assert c.gain.shape == (3, c.plant.n + 6) and c.design.delay == 1
    u = c.update([0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], TS)
    assert np.all(np.isfinite(u)) and c.u_prev.tolist() == list(u[1:])
    values["lqr.design_delay_samples"] = 0
    c.configure(values)
    assert c.gain.shape == (3, c.plant.n + 3)


def test_reference_rate_feedforward_is_the_prefiltered_rate_as_body_rates(values):
    """lqr.reference_rate_feedforward: from the second sample of the prefilter on, the law's rate error is w - w_ref with
    w_ref = body_rates(y, (r_f[k] - r_f[k-1]) / Ts): the output differs from the law without it by K_rates w_ref
    exactly (the other states are the same), and a yaw turn at a pitch asks for the body roll rate -sin(pitch) yaw'."""
    from heli_msgs_py.kinematics import body_rates

    values["lqr.reference_filter_time_constant"] = 0.3
    off = make_controller(values)
    on = make_controller({**values, "lqr.reference_rate_feedforward": True})
    y, w = np.array([0.0, 0.2, 0.1]), np.array([0.01, -0.02, 0.03])
    assert off.update([0.0, 0.2, 0.5], y, w, TS) == on.update([0.0, 0.2, 0.5], y, w, TS)  # first sample: no rate yet
    rf0 = on.r_f.copy()
    u_off = np.array(off.update([0.0, 0.2, 0.5], y, w, TS)[1:])
    u_on = np.array(on.update([0.0, 0.2, 0.5], y, w, TS)[1:])
    w_ref = body_rates(y, (on.r_f - rf0) / TS)
    assert w_ref[0] == pytest.approx(-np.sin(0.2) * (on.r_f[2] - rf0[2]) / TS)  # roll ref still: p from yaw' alone
    assert abs(w_ref[0]) > 0.1
    assert u_on - u_off == pytest.approx(on.gain[:, 3:6] @ w_ref, abs=1e-12)
    assert np.all(np.abs(u_on) < 1.0)  # not saturated: the difference above is the law's, not the limits'


def test_reference_rate_feedforward_needs_the_prefilter_and_defaults_off(values, monkeypatch):
    """Default false (the spec's): with the prefilter on, no rate reference is computed (the law as before); with it on
    and the prefilter off (a step has no finite rate), none either."""
    assert {s.name: s.default for s in lqr.LqrController.specs()}["lqr.reference_rate_feedforward"] is False
    assert values["lqr.reference_rate_feedforward"] is False
    monkeypatch.setattr(lqr, "body_rates", lambda *a: pytest.fail("a rate reference was computed"))
    rng = np.random.default_rng(2)
    for v in ({**values, "lqr.reference_filter_time_constant": 0.3}, {**values, "lqr.reference_rate_feedforward": True}):
        c = make_controller(v)
        for row in rng.normal(0.0, 0.3, (50, 9)):
            c.update(row[:3], row[3:6], row[6:], TS)


def _follow_error(values, ff: bool, n: int = 200) -> float:
    """RMS of y - r_f (rad) on the linear plant over a 0.2 rad roll step, prefilter 0.3 s."""
    c = make_controller({**values, "lqr.reference_filter_time_constant": 0.3, "lqr.reference_rate_feedforward": ff})
    ad, bd = c.design.ad, c.design.bd
    x = np.zeros(c.plant.n)
    c.update(np.zeros(3), x[:3], x[3:6], TS)
    err = []
    for _ in range(n):
        u = np.array(c.update([0.2, 0.0, 0.0], x[:3], x[3:6], TS)[1:])
        x = ad @ x + bd @ u
        err.append(x[0] - c.r_f[0])
    return float(np.sqrt(np.mean(np.square(err))))


def test_reference_rate_feedforward_follows_the_filtered_reference_closer(values):
    """The loop follows r_f instead of braking against its motion: the following error falls (fails if w_ref is not fed)."""
    assert _follow_error(values, True) < 0.75 * _follow_error(values, False)  # 0.0151 vs 0.0225 rad with the default weights
