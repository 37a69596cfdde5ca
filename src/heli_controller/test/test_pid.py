"""PID core (eq. 2.21) against hand-computed values, anti-windup, derivative kick, validation."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from heli_controller.pid import Pid, PidGains


def run(pid: Pid, refs, meas, dt):
    return [pid.update(r, y, dt) for r, y in zip(refs, meas, strict=True)]


def test_eq_2_21_hand_computed():
    # Kp=2, Ki=0.5, Kd=0.1, Ts=0.1, e = [1, 0.5, -0.25, -0.5] (r = 0, y = -e), c[0] = 0:
    # c[0] = 2*1                                         =  2.0      (no e[-1]: D = 0)
    # c[1] = 2*0.5   + 0.5*0.1*1        + 0.1*(0.5-1)/0.1   =  0.55
    # c[2] = 2*-0.25 + 0.5*0.1*1.5      + 0.1*(-0.75)/0.1   = -1.175
    # c[3] = 2*-0.5  + 0.5*0.1*1.25     + 0.1*(-0.25)/0.1   = -1.1875
    expected = [2.0, 0.55, -1.175, -1.1875]
    e = [1.0, 0.5, -0.25, -0.5]
    for mode in ("error", "measurement"):  # same with a constant reference
        pid = Pid(PidGains(p=2.0, i=0.5, d=0.1, derivative_on=mode))
        out = run(pid, [0.0] * 4, [-x for x in e], 0.1)
        assert [o.output for o in out] == pytest.approx(expected, abs=1e-12), mode
        assert [o.i for o in out] == pytest.approx([0.0, 0.05, 0.075, 0.0625], abs=1e-12)
        assert [o.error for o in out] == pytest.approx(e)


def test_no_derivative_kick_on_setpoint_step_with_derivative_on_measurement():
    refs = [0.0] * 5 + [1.0] * 5
    meas = [0.0] * 10
    g = PidGains(p=1.0, i=0.0, d=5.0)
    on_meas = run(Pid(g), refs, meas, 0.02)
    on_err = run(Pid(PidGains(p=1.0, i=0.0, d=5.0, derivative_on="error")), refs, meas, 0.02)
    assert max(abs(o.d) for o in on_meas) == 0.0
    assert on_meas[5].output == pytest.approx(1.0)  # only Kp * step
    assert on_err[5].d == pytest.approx(5.0 / 0.02)  # the kick eq. 2.21 gives


@pytest.mark.parametrize("strategy", ["back_calculation", "conditional_integration"])
def test_antiwindup_keeps_integrator_bounded_under_saturated_step(strategy):
    n = 2000
    base = dict(p=0.5, i=2.0, d=0.0, u_clamp_min=-1.0, u_clamp_max=1.0)
    wound = Pid(PidGains(**base, antiwindup_strategy="none"))
    aw = Pid(PidGains(**base, antiwindup_strategy=strategy))
    out_w = run(wound, [1.0] * n, [0.0] * n, 0.02)  # error 1 rad for 40 s, output saturated at 1
    out_a = run(aw, [1.0] * n, [0.0] * n, 0.02)
    assert min(o.output for o in out_a[100:]) > 0.99  # still pushing against the limit
    assert wound.i_term == pytest.approx(2.0 * 0.02 * n)  # 80: unbounded without anti-windup
    assert abs(aw.i_term) <= 1.0  # bounded near u_max - Kp e
    assert max(abs(o.i) for o in out_a) <= 1.0
    # after the error reverses, the anti-windup PID leaves saturation at once, the wound one does not
    back_w = run(wound, [-0.5] * 50, [0.0] * 50, 0.02)
    back_a = run(aw, [-0.5] * 50, [0.0] * 50, 0.02)
    assert back_a[2].output < 1.0
    assert all(o.output == 1.0 for o in back_w)
    del out_w


def test_i_clamp_and_deadband():
    pid = Pid(PidGains(p=0.0, i=1.0, i_clamp_min=-0.1, i_clamp_max=0.1))
    run(pid, [1.0] * 100, [0.0] * 100, 0.02)
    assert pid.i_term == pytest.approx(0.1)
    pid = Pid(PidGains(p=0.0, i=1.0, error_deadband=0.01))
    run(pid, [0.005] * 100, [0.0] * 100, 0.02)
    assert pid.i_term == 0.0
    run(pid, [0.02] * 10, [0.0] * 10, 0.02)
    assert pid.i_term == pytest.approx(10 * 0.02 * 0.02)


def test_yaw_error_wrapped():
    pid = Pid(PidGains(p=1.0, d=0.1, wrap=True))
    a = pid.update(math.radians(179.0), math.radians(-179.0), 0.02)
    assert a.error == pytest.approx(math.radians(-2.0))
    b = pid.update(math.radians(179.0), math.radians(179.0), 0.02)  # measurement crosses +-pi by +2 deg
    assert b.d == pytest.approx(-0.1 * math.radians(-2.0) / 0.02)


def test_bumpless_ki_change_and_reset():
    pid = Pid(PidGains(p=1.0, i=1.0))
    run(pid, [0.5] * 50, [0.0] * 50, 0.02)
    before = pid.update(0.5, 0.0, 0.02).output
    i_before = pid.i_term
    pid.update_gains(i=10.0)
    after = pid.update(0.5, 0.0, 0.02).output  # the stored I term is unchanged by the new Ki
    assert after - before == pytest.approx(1.0 * 0.02 * 0.5)  # one old-Ki increment, no jump
    assert pid.i_term == pytest.approx(i_before + 10.0 * 0.02 * 0.5)  # new Ki integrates from now on
    pid.reset()
    assert pid.i_term == 0.0
    assert pid.update(0.5, 0.0, 0.02).output == pytest.approx(0.5)


def test_switching_derivative_mode_gives_no_kick():
    pid = Pid(PidGains(p=0.0, d=1.0))
    run(pid, [1.0] * 3, [0.0] * 3, 0.02)  # e = 1, y = 0: x jumps if the history were kept
    pid.update_gains(derivative_on="error")
    assert pid.update(1.0, 0.0, 0.02).d == 0.0


def test_derivative_filter_first_order():
    tau, dt, kd = 0.1, 0.02, 1.0
    pid = Pid(PidGains(d=kd, derivative_filter_time_constant=tau))
    out = run(pid, [0.0] * 4, [0.0, 1.0, 1.0, 1.0], dt)
    d1 = -kd * 1.0 / (tau + dt)
    assert out[1].d == pytest.approx(d1)
    assert out[2].d == pytest.approx(d1 * tau / (tau + dt))


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        (dict(p=float("nan")), "p is NaN"),
        (dict(d=-1.0), "d must be finite and >= 0"),
        (dict(u_clamp_min=2.0, u_clamp_max=1.0), "u_clamp_min (2.0) > u_clamp_max (1.0)"),
        (dict(i_clamp_min=1.0, i_clamp_max=0.0), "i_clamp_min"),
        (dict(antiwindup_strategy="legacy"), "antiwindup_strategy must be one of"),
        (dict(derivative_on="both"), "derivative_on must be one of"),
        (dict(derivative_on="rates"), "derivative_on must be one of"),
    ],
)
def test_invalid_gains_rejected_with_reason_and_old_kept(changes, reason):
    pid = Pid(PidGains(p=3.0))
    with pytest.raises(ValueError, match=None) as ei:
        pid.update_gains(**changes)
    assert reason in str(ei.value)
    assert pid.gains.p == 3.0 and pid.gains.validate() is None


def test_derivative_on_rate_uses_the_given_rate():
    """derivative_on 'rate': D = -Kd w (tau_d = 0) from the first sample, whatever the angle does."""
    kd, dt = 2.0, 0.02
    pid = Pid(PidGains(p=1.0, d=kd, derivative_on="rate"))
    ys, ws = [0.0, 0.1, 0.1, -0.3], [0.5, -1.0, 0.0, 3.0]  # the rate is not the angle's difference
    out = [pid.update(0.0, y, dt, rate=w) for y, w in zip(ys, ws, strict=True)]
    assert [o.d for o in out] == pytest.approx([-kd * w for w in ws], abs=1e-12)
    assert [o.output for o in out] == pytest.approx([-y - kd * w for y, w in zip(ys, ws, strict=True)], abs=1e-12)


def test_derivative_on_rate_filtered_first_order():
    tau, dt, kd = 0.1, 0.02, 1.0
    pid = Pid(PidGains(d=kd, derivative_on="rate", derivative_filter_time_constant=tau))
    d0 = pid.update(0.0, 0.0, dt, rate=1.0).d
    d1 = pid.update(0.0, 0.0, dt, rate=1.0).d
    assert d0 == pytest.approx(-kd * dt / (tau + dt))
    assert d1 == pytest.approx(-kd * (tau * dt / (tau + dt) + dt) / (tau + dt))


def test_no_derivative_kick_on_setpoint_step_with_derivative_on_rate():
    pid = Pid(PidGains(p=1.0, d=5.0, derivative_on="rate"))
    out = [pid.update(r, 0.0, 0.02, rate=0.0) for r in [0.0] * 5 + [1.0] * 5]
    assert max(abs(o.d) for o in out) == 0.0
    assert out[5].output == pytest.approx(1.0)  # only Kp * step


def test_derivative_on_rate_needs_the_rate_and_other_modes_ignore_it():
    with pytest.raises(ValueError, match="needs the measured rate"):
        Pid(PidGains(d=1.0, derivative_on="rate")).update(0.0, 0.0, 0.02)
    a, b = Pid(PidGains(p=2.0, i=0.5, d=0.1)), Pid(PidGains(p=2.0, i=0.5, d=0.1))
    for y in (0.0, 0.3, -0.2):
        assert a.update(0.1, y, 0.02) == b.update(0.1, y, 0.02, rate=7.0)  # measurement mode: bit-identical


def test_switching_to_rate_mode_and_back_gives_no_kick():
    pid = Pid(PidGains(p=0.0, d=1.0))
    run(pid, [0.0] * 3, [0.0, 0.5, 1.0], 0.02)
    pid.update_gains(derivative_on="rate")
    assert pid.update(0.0, 1.0, 0.02, rate=0.0).d == 0.0
    pid.update_gains(derivative_on="measurement")
    assert pid.update(0.0, 3.0, 0.02).d == 0.0  # history restarted: no jump from the old y


# ----------------------------------------------------------------------------- lead, setpoint weight (issue 24)
def _random_run(gains: PidGains, n: int = 400, seed: int = 3, rate: bool = False) -> list[tuple]:
    import random

    rng = random.Random(seed)
    pid = Pid(gains)
    out = []
    for k in range(n):
        r = 0.3 if k > 50 else 0.0
        y, w = rng.uniform(-1, 1), rng.uniform(-2, 2)
        if k == 200:
            pid.reset()
        out.append(tuple(pid.update(r, y, 0.02, rate=w if rate else None).values()))
    return out


@pytest.mark.parametrize("mode", ["measurement", "error", "rate"])
def test_lead_off_by_default_outputs_bit_identical(mode):
    """lead_time_constant 0 (the default) and setpoint_weight 1: every output bit-identical to the gains without them,
    whatever lead_ratio says."""
    g = PidGains(p=40.0, i=12.0, d=8.0, u_clamp_min=-3.0, u_clamp_max=3.0, antiwindup_strategy="back_calculation",
                 derivative_filter_time_constant=0.01, derivative_on=mode)
    assert g.lead_time_constant == 0.0 and g.setpoint_weight == 1.0
    base = _random_run(g, rate=mode == "rate")
    assert _random_run(replace(g, lead_ratio=0.05), rate=mode == "rate") == base
    assert _random_run(replace(g, lead_time_constant=0.0, lead_ratio=0.9, setpoint_weight=1.0), rate=mode == "rate") == base


def test_lead_hand_computed_backward_euler():
    """v = u / a - (1/a - 1) f, f[k] = (a T f[k-1] + Ts u[k]) / (a T + Ts), f starts at u (no kick)."""
    t, a, dt = 0.3, 0.2, 0.02
    pid = Pid(PidGains(p=1.0, lead_time_constant=t, lead_ratio=a))
    ys = [0.0, -1.0, -1.0, -0.5]  # r = 0: u = -y
    out = [pid.update(0.0, y, dt).output for y in ys]
    f, exp = None, []
    for y in ys:
        u = -y
        f = u if f is None else (a * t * f + dt * u) / (a * t + dt)
        exp.append(u / a - (1 / a - 1) * f)
    assert out == pytest.approx(exp, abs=1e-12)
    assert out[0] == 0.0 and out[1] == pytest.approx(1.0 / a - (1 / a - 1) * (dt / (a * t + dt)))
    # DC gain 1: a held u comes out as itself
    for _ in range(500):
        o = pid.update(0.0, -2.0, dt)
    assert o.output == pytest.approx(2.0, abs=1e-9) and o.p == 2.0


def test_lead_frequency_response_is_the_backward_euler_lead():
    """A sine through update: gain and phase of (T s + 1) / (a T s + 1) with s = (1 - z^-1) / Ts."""
    import cmath

    t, a, dt = 0.3, 0.1, 0.02
    w = 2 * math.pi / (80 * dt)  # 3.93 rad/s: 80 samples a period, 40 periods measured
    pid = Pid(PidGains(p=1.0, lead_time_constant=t, lead_ratio=a))
    n = 80 * 40
    ks = range(3000, 3000 + n)
    out = {}
    for k in range(3000 + n):
        out[k] = pid.update(math.sin(w * k * dt), 0.0, dt).output
    num = sum(out[k] * cmath.exp(-1j * w * k * dt) for k in ks)
    den = sum(math.sin(w * k * dt) * cmath.exp(-1j * w * k * dt) for k in ks)
    s = (1 - cmath.exp(-1j * w * dt)) / dt
    assert num / den == pytest.approx((t * s + 1) / (a * t * s + 1), rel=2e-3)


def test_lead_saturates_after_the_lead_and_antiwindup_sees_it():
    """The output clamp acts on v (after the lead); back-calculation pulls I by out - v."""
    pid = Pid(PidGains(p=1.0, i=1.0, u_clamp_min=-1.0, u_clamp_max=1.0, antiwindup_strategy="back_calculation",
                       tracking_time_constant=0.1, lead_time_constant=0.3, lead_ratio=0.1))
    pid.update(0.0, 0.0, 0.02)
    o = pid.update(0.5, 0.0, 0.02)  # u = 0.5 -> v = 0.5 / 0.1 - 9 * f = 5 - 9 * (0.03 * 0 + 0.02 * 0.5) / 0.05 = 3.2
    assert o.saturated and o.output == 1.0
    assert pid.i_term == pytest.approx(0.02 * 0.5 + 0.2 * (1.0 - 3.2))  # Ki Ts e + Ts/Tt (out - v)
    cond = Pid(PidGains(p=1.0, i=1.0, u_clamp_min=-1.0, u_clamp_max=1.0, antiwindup_strategy="conditional_integration",
                        lead_time_constant=0.3, lead_ratio=0.1))
    cond.update(0.0, 0.0, 0.02)
    assert cond.update(0.5, 0.0, 0.02).saturated and cond.i_term == 0.0  # u = 0.5 unsaturated, v = 3.2 is: no integration


def test_lead_bumpless_on_reset_and_parameter_change():
    """f (the low-passed u) is kept across a change of T and a: a settled output does not move; a reset starts at v = u."""
    pid = Pid(PidGains(p=2.0, i=0.0, lead_time_constant=0.3, lead_ratio=0.2))
    for _ in range(600):
        before = pid.update(0.1, 0.05, 0.02).output
    assert before == pytest.approx(0.1, abs=1e-12)
    pid.update_gains(lead_time_constant=0.6, lead_ratio=0.05)
    assert pid.update(0.1, 0.05, 0.02).output == pytest.approx(before, abs=1e-12)
    pid.update_gains(lead_time_constant=0.0)  # off, then on again: restarts from v = u
    assert pid.update(0.1, 0.05, 0.02).output == pytest.approx(0.1, abs=1e-12)
    pid.update_gains(lead_time_constant=0.3)
    assert pid.update(0.1, -0.05, 0.02).output == pytest.approx(0.3, abs=1e-12)
    pid.reset()
    assert pid.update(0.0, 0.5, 0.02).output == pytest.approx(-1.0)  # after a reset: v = u, no kick from old f


def test_setpoint_weight_p_on_b_r_minus_y():
    g = PidGains(p=2.0, i=1.0, setpoint_weight=0.25)
    pid = Pid(g)
    o = pid.update(1.0, 0.2, 0.02)
    assert o.p == pytest.approx(2.0 * (0.25 * 1.0 - 0.2)) and o.error == pytest.approx(0.8)
    assert pid.i_term == pytest.approx(1.0 * 0.02 * 0.8)  # I on the error


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        (dict(lead_time_constant=float("nan")), "lead_time_constant is NaN"),
        (dict(lead_time_constant=-0.1), "lead_time_constant must be finite and >= 0"),
        (dict(lead_time_constant=float("inf")), "lead_time_constant must be finite and >= 0"),
        (dict(lead_ratio=0.0), "lead_ratio must be in (0, 1)"),
        (dict(lead_ratio=1.0), "lead_ratio must be in (0, 1)"),
        (dict(lead_ratio=float("nan")), "lead_ratio is NaN"),
        (dict(setpoint_weight=1.5), "setpoint_weight must be in [0, 1]"),
        (dict(setpoint_weight=-0.1), "setpoint_weight must be in [0, 1]"),
        (dict(wrap=True, setpoint_weight=0.5), "setpoint_weight must be 1 on a wrapped axis"),
    ],
)
def test_invalid_lead_and_weight_rejected_with_reason(changes, reason):
    pid = Pid(PidGains(p=3.0, lead_time_constant=0.2))
    with pytest.raises(ValueError) as ei:
        pid.update_gains(**changes)
    assert reason in str(ei.value)
    assert pid.gains.lead_time_constant == 0.2


def test_lead_does_not_keep_a_non_finite_sample():
    """A non-finite u is passed on (as without the lead) but not kept in the lead's state (rate mode, no I: no other
    state holds it)."""
    pid = Pid(PidGains(p=1.0, derivative_on="rate", lead_time_constant=0.3, lead_ratio=0.2))
    pid.update(0.0, 0.0, 0.02, rate=0.0)
    assert not math.isfinite(pid.update(0.0, float("nan"), 0.02, rate=0.0).output)
    assert pid.update(0.0, 0.0, 0.02, rate=0.0).output == pytest.approx(0.0)  # f kept at its last finite value (0)
