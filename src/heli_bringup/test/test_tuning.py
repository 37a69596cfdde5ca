"""The tuner's core (issue 24): the closed loop's real-graph options, knobs, model uncertainty, margins, objective."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from heli_bringup import closed_loop as CL
from heli_bringup import perf_spec as PS
from heli_bringup import tuning as T
from heli_controller.config import tuned_params
from heli_controller.profiles import StepProfile
from heli_model_sim.model_params import load_model_params


@pytest.fixture(scope="module")
def base():
    return load_model_params()


@pytest.fixture(scope="module")
def spec():
    return PS.load_default_spec()


def test_knobs_of_pid_and_lqr():
    v = tuned_params()
    pid = T.knobs("pid", v)
    assert [k.label for k in pid] == [f"{a}.{g}" for a in ("roll", "pitch", "yaw") for g in "pid"]
    assert all(k.axis == k.name.split(".")[0] and 0 < k.lo < k.hi for k in pid)
    lqr = T.knobs("lqr", {**v, "controller.type": "lqr"})
    assert len(lqr) == 12 and {k.axis for k in lqr} == {"roll", "pitch", "yaw"}
    x = T.log_gains(v, pid) + math.log(2.0)
    w = T.with_gains(v, pid, x)
    assert w["roll.p"] == pytest.approx(2 * v["roll.p"]) and w["yaw.d"] == pytest.approx(2 * v["yaw.d"])
    assert T.gain_params(w, pid) == {**{k.name: w[k.name] for k in pid}, "controller.type": "pid"}
    with pytest.raises(ValueError, match="not a tunable"):
        T.knobs("pid", v, ["roll.antiwindup_strategy"])


def test_uncertainty_models_within_bounds(base):
    ms = T.uncertainty(base, n=5, rel=0.2, seed=1)
    assert ms[0] is base and len(ms) == 5
    for m in ms[1:]:
        for name, idx in T.UNCERTAIN:
            f = T.get_param(m, name, idx) / T.get_param(base, name, idx)
            assert 0.8 - 1e-12 <= f <= 1.2 + 1e-12
    assert T.get_param(ms[1], "inertia_cg", 0) > T.get_param(base, "inertia_cg", 0)  # the slow corner
    assert T.get_param(ms[2], "inertia_cg", 0) < T.get_param(base, "inertia_cg", 0)


def test_sysid_models_within_intervals(base, tmp_path):
    p = tmp_path / "intervals.yaml"
    p.write_text("parameters:\n  inertia_cg.2: {value: 0.008, ci95: 0.0004}\n  tau_f: {value: 0.05, ci95: 0.002}\n")
    iv = T.read_intervals(p)
    ms = T.sysid_models(base, iv, n=6, seed=2)
    vals = [T.get_param(m, "inertia_cg", 2) for m in ms[1:]]
    assert all(0.0076 <= x <= 0.0084 for x in vals) and len(set(vals)) == 5
    p.write_text("parameters:\n  not_a_field: {value: 1.0, ci95: 0.1}\n")
    with pytest.raises(ValueError, match="not a model parameter"):
        T.read_intervals(p)
    p.write_text("fitted: []\n")
    with pytest.raises(ValueError, match="no 'parameters'"):
        T.read_intervals(p)


def test_gain_margin_predicts_where_the_linear_loop_goes_unstable(base):
    """The roll loop's gain margin (delay 0) against the linear loop itself: the PID's gains scaled 1 dB
    inside the margin still settle a small step, 1 dB beyond it they do not."""
    lin = T.linear_loop(base)
    v = tuned_params()
    gm, pm = T.margins(v, lin, delay_s=0.0)["roll"]
    assert 1.0 < gm < 30.0 and 0.0 < pm < 90.0
    prof = StepProfile(((1.0, 1e-3, 0.0, 0.0),), 30.0)
    err = {}
    for db in (-1.0, 1.0):
        f = 10 ** ((gm + db) / 20)
        w = {**v, **{f"roll.{g}": v[f"roll.{g}"] * f for g in "pid"}}
        r = T.simulate_linear(w, lin, prof, delay=0)
        tail = r.rpy[-100:, 0]
        err[db] = float(np.max(np.abs(tail - 1e-3))) if np.all(np.isfinite(tail)) else math.inf
    assert err[-1.0] < 1e-6 < err[1.0]


def test_one_sample_delay_costs_phase(base):
    lin = T.linear_loop(base)
    m0 = T.margins(tuned_params(), lin, delay_s=0.0)
    m1 = T.margins(tuned_params(), lin, delay_s=T.TS)
    assert all(m1[a][1] < m0[a][1] for a in ("roll", "pitch", "yaw"))


def test_score_zero_for_a_response_within_spec_and_misses_named(spec):
    t = np.arange(0, 10.0, T.TS)
    ref = np.zeros((t.size, 3))
    ref[t >= 1.0, 0] = math.radians(10.0)
    good = ref.copy()
    good[:, 0] = np.where(t >= 1.0, math.radians(10.0) * (1 - np.exp(-(t - 1.0) / 0.3)), 0.0)
    z = np.zeros((t.size, 3))
    u = np.zeros((t.size, 4))

    def run(y):
        return CL.Run(t, ref, y, u, z.astype(bool), np.zeros((t.size, 3, 3)), 0.0, z, y)

    sc = T.score(run(good), spec, ("roll",))
    assert sc.misses == [] and sc.cost < 0.05
    bad = good.copy()
    bad[:, 0] += np.where(t >= 1.0, math.radians(8.0) * np.exp(-(t - 1.0) / 2.0) * np.sin(3 * (t - 1.0)), 0.0)
    sc = T.score(run(bad), spec, ("roll",))
    assert {m.criterion for m in sc.misses} >= {"overshoot_pct", "settling_s"} and sc.cost > 1.0
    assert all(m.axis == "roll" and m.t_step == pytest.approx(1.0) for m in sc.misses)


def test_score_windows_end_at_any_axis_change_and_coupling_is_separate(spec):
    """roll steps at 1 s and settles slowly (tau 1 s); pitch steps at 3 s and knocks roll by 2 deg. Roll's
    window ends at 3 s (y_ss from [2, 3)); the knock is roll's coupling figure, judged only with coupling_deg."""
    t = np.arange(0, 12.0, T.TS)
    ref = np.zeros((t.size, 3))
    ref[t >= 1.0, 0] = math.radians(10.0)
    ref[t >= 3.0, 1] = math.radians(5.0)
    y = ref.copy()
    y[:, 0] = np.where(t >= 1.0, math.radians(10.0) * (1 - np.exp(-(t - 1.0) / 0.3)), 0.0)
    y[:, 0] += math.radians(2.0) * np.exp(-((t - 4.0) ** 2) * 4.0) * (t >= 3.0)
    z = np.zeros((t.size, 3))
    run = CL.Run(t, ref, y, np.zeros((t.size, 4)), z.astype(bool), np.zeros((t.size, 3, 3)), 0.0, z, y)
    sc = T.score(run, spec, ("roll", "pitch"))
    (roll,) = [s for s in sc.steps if s.axis == "roll"]
    assert roll.t_end == pytest.approx(3.0, abs=T.TS) and roll.overshoot_pct < 1.0  # the knock is not roll's overshoot
    assert sc.misses == []
    (c,) = [c for c in sc.coupling if c.axis == "roll"]
    assert c.cause == "pitch" and c.peak_dev == pytest.approx(2.0, abs=0.01)
    strict = PS.PerfSpec({**spec.axes, "roll": replace(spec.axes["roll"], coupling_deg=1.0)}, 6.0, 45.0)
    sc2 = T.score(run, strict, ("roll", "pitch"))
    assert [(m.axis, m.criterion, m.cause) for m in sc2.misses] == [("roll", "coupling_deg", "pitch")] and sc2.cost > sc.cost


def test_axis_profile_holds_the_fig_4_13_steps_of_one_axis():
    p = T.axis_profile("yaw")
    steps = [s[3] for s in p.steps]
    assert steps[0] != 0 and steps[1] == -steps[0] and all(s[1] == s[2] == 0 for s in p.steps)
    assert T.shifted(p, 2.0).steps[0][0] == p.steps[0][0] + 2.0


def test_search_refuses_an_unknown_experiment_kind(base, spec):
    v = tuned_params()
    with pytest.raises(ValueError, match="experiments must be"):
        T.search(v, T.knobs("pid", v), [base], spec, T.Settings(experiments="steps"))


def test_gain_params_carry_a_non_default_derivative_mode():
    """Gains tuned with derivative_on 'rate' are written with it (else the node would run them on the
    measurement's difference); the default mode is not written."""
    v = {**tuned_params(), "roll.derivative_on": "rate"}
    ks = [k for k in T.knobs("pid", v) if k.axis in ("roll", "pitch")]
    out = T.gain_params(v, ks)
    assert out["roll.derivative_on"] == "rate" and "pitch.derivative_on" not in out and "yaw.derivative_on" not in out


def test_derivative_filter_is_a_knob_when_named_and_reaches_the_controller():
    v = tuned_params()
    names = [*T.PRESETS["pid"], *T.filter_knobs(v, ("roll",))]
    ks = T.knobs("pid", v, names)
    (f,) = [k for k in ks if k.name == "roll.derivative_filter_time_constant"]
    assert (f.axis, f.lo, f.hi) == ("roll", *T.FILTER_RANGE)
    assert T.log_gains(v, [f])[0] == pytest.approx(math.log(T.FILTER_RANGE[0]))  # 0 (no filter) starts at the bottom
    w = T.with_gains(v, [f], [math.log(0.03)])
    assert w["roll.derivative_filter_time_constant"] == pytest.approx(0.03)
    assert T.gain_params(w, ks)["roll.derivative_filter_time_constant"] == pytest.approx(0.03)
    # it reaches the controller: the filter's lag costs the roll loop phase (lockstep timing, hand-tuned gains:
    # PM 13.6 deg raw, ~5 deg with tau_d 30 ms)
    lin = T.linear_loop(load_model_params())
    pm_raw, pm_filtered = T.margins(v, lin, 0.0)["roll"][1], T.margins(w, lin, 0.0)["roll"][1]
    assert pm_filtered < pm_raw - 3.0


def test_search_target_is_the_spec_tightened_by_the_headroom(spec):
    t = T.tightened(spec, 0.8)
    for a, x in spec.axes.items():
        y = t.axes[a]
        assert (y.overshoot_pct, y.settling_s, y.ess_deg) == pytest.approx((0.8 * x.overshoot_pct, 0.8 * x.settling_s, 0.8 * x.ess_deg))
        assert y.settling_band_pct == x.settling_band_pct
    assert (t.gain_margin_db, t.phase_margin_deg) == (spec.gain_margin_db, spec.phase_margin_deg)
    with pytest.raises(ValueError, match="headroom"):
        T.tightened(spec, 0.0)


def test_start_points_span_the_box_around_the_start_within_the_bounds():
    v = {**tuned_params(), "controller.type": "lqr"}
    ks = [k for k in T.knobs("lqr", v) if k.axis == "roll"]
    x0 = T.log_gains(v, ks)
    pts = T.start_points(x0, ks, 16, decades=1.0, seed=3)
    assert pts.shape == (16, len(ks)) and np.array_equal(pts[0], x0)
    lo = np.maximum(x0 - math.log(10.0), [math.log(k.lo) for k in ks])
    hi = np.minimum(x0 + math.log(10.0), [math.log(k.hi) for k in ks])
    assert np.all(pts >= lo - 1e-12) and np.all(pts <= hi + 1e-12)
    assert np.all(pts[1:].max(axis=0) - pts[1:].min(axis=0) > 0.5 * (hi - lo))  # spread over the box, not clustered
    assert np.array_equal(pts, T.start_points(x0, ks, 16, decades=1.0, seed=3))  # deterministic
    assert T.start_points(x0, ks, 1).shape == (1, len(ks))


def test_lqr_rate_filter_is_one_knob_when_named_and_costs_phase():
    """The LQR's rate low-pass (default 50 ms) is not in its design: its lag costs the loops phase (hand-tuned
    weights on belt_cpx.yaml: roll PM 24 deg with it, 53 deg without)."""
    v = {**tuned_params(), "controller.type": "lqr"}
    assert T.filter_knobs(v) == [T.LQR_RATE_FILTER]
    ks = T.knobs("lqr", v, [*T.PRESETS["lqr"], *T.filter_knobs(v)])
    (f,) = [k for k in ks if k.name == T.LQR_RATE_FILTER]
    assert (f.axis, f.lo, f.hi) == (None, *T.FILTER_RANGE)
    lin = T.linear_loop(load_model_params())
    w = T.with_gains(v, [f], [math.log(T.FILTER_RANGE[0])])
    assert T.margins(w, lin, 0.0)["roll"][1] > T.margins(v, lin, 0.0)["roll"][1] + 15.0


def test_lqr_prefilter_is_one_knob_when_named_eases_the_steps_not_the_margins():
    """tune --prefilter: lqr.reference_filter_time_constant (default 0 = off) is one knob on PREFILTER_RANGE, tuned with
    roll's; on the linear loop (hand-tuned weights, belt_cpx.yaml, fig. 4.13) 0.3 s of it lowers roll's step cost and
    halves the yaw input's peak, and leaves the loop margins as they are (it is outside the loop)."""
    from heli_controller.profiles import FIG_4_13

    v = {**tuned_params(), "controller.type": "lqr", "driver.collective": load_model_params().hover_collective}
    assert T.prefilter_knobs(v) == [T.LQR_PREFILTER] and T.prefilter_knobs({**v, "controller.type": "pid"}) == []
    ks = T.knobs("lqr", v, [*T.PRESETS["lqr"], *T.prefilter_knobs(v)])
    (f,) = [k for k in ks if k.name == T.LQR_PREFILTER]
    assert (f.axis, f.lo, f.hi) == (None, *T.PREFILTER_RANGE)
    assert T.log_gains(v, [f])[0] == pytest.approx(math.log(T.PREFILTER_RANGE[0]))  # 0 (off) starts at the bottom
    w = T.with_gains(v, [f], [math.log(0.3)])
    assert w[T.LQR_PREFILTER] == pytest.approx(0.3) and T.gain_params(w, ks)[T.LQR_PREFILTER] == pytest.approx(0.3)
    lin = T.linear_loop(load_model_params())
    raw, filt = (T.simulate_linear(x, lin, FIG_4_13, 1) for x in (v, w))
    spec = PS.load_default_spec()
    assert T.score(filt, spec, ("roll",)).cost < 0.5 * T.score(raw, spec, ("roll",)).cost
    assert np.max(np.abs(filt.u[:, 3])) < 0.5 * np.max(np.abs(raw.u[:, 3]))
    assert T.margins(w, lin, 0.0) == T.margins(v, lin, 0.0)
    ff = {**w, T.LQR_RATE_FEEDFORWARD: True}  # the reference's rate: outside the loop as well
    assert T.margins(ff, lin, 0.0) == T.margins(v, lin, 0.0)
    assert np.max(np.abs(T.simulate_linear(ff, lin, FIG_4_13, 1).u[:, 1] - filt.u[:, 1])) > 0.01  # and it acts


def test_coulomb_equivalent_is_the_describing_function_of_the_friction(base):
    a, w = math.radians(0.5), (16.0, 20.0, math.nan)
    q = T.coulomb_equivalent(base, a, w)
    for j in range(2):
        assert q.viscous[j] == pytest.approx(base.viscous[j] + 4 * base.coulomb[j] / (math.pi * a * w[j]))
    assert q.viscous[2] == base.viscous[2] and q.coulomb == base.coulomb  # no crossover: nothing added
    with pytest.raises(ValueError, match="amplitude"):
        T.coulomb_equivalent(base, 0.0, w)


def test_phase_crossover_is_where_the_loop_gain_is_one():
    w = np.logspace(-1, 2, 2000)
    s = 1j * w
    lj = 4.0 / (s * (s + 1.0))  # |L| = 1 at w^4 + w^2 = 16: w = 1.8872 rad/s
    assert T.phase_crossover_w(lj, w) == pytest.approx(math.sqrt((-1 + math.sqrt(65)) / 2), rel=1e-3)
    assert math.isnan(T.phase_crossover_w(0.1 / (s + 1.0), w))


def test_margins_with_the_coulomb_equivalent_add_damping_at_the_crossover(base):
    """No Coulomb friction: the same margins as the spec's; with it (hand-tuned PID, belt_cpx.yaml) the
    describing function's damping only adds phase, and less at a larger amplitude."""
    v = tuned_params()
    ref = T.margins(v, T.linear_loop(base), 0.0)
    same, wc = T.margins_coulomb(v, replace(base, coulomb=(0.0, 0.0, 0.0)), math.radians(0.5))
    assert all(same[a] == pytest.approx(ref[a]) for a in ref) and all(w > 0 for w in wc)
    small, _ = T.margins_coulomb(v, base, math.radians(0.1))
    big, _ = T.margins_coulomb(v, base, math.radians(2.0))
    assert small["roll"][1] > big["roll"][1] > ref["roll"][1]


def test_board_rate_noise_is_the_boards_gyro_error_at_rest_and_reaches_the_linear_loop(base):
    n = 500
    nz = T.board_rate_noise(base, n, seed=1)
    assert nz.shape == (n, 3) and np.array_equal(nz, T.board_rate_noise(base, n, seed=1))
    # sen10724_sim.yaml: white 0.0066 rad/s, the 1P tone's 0.04 rad/s on roll and pitch (none about z)
    assert 0.015 < nz[:, 0].std() < 0.04 and 0.015 < nz[:, 1].std() < 0.04 and 0.003 < nz[:, 2].std() < 0.012
    v = {**tuned_params(), "roll.derivative_on": "rate"}
    lin = T.linear_loop(base)
    prof = StepProfile(((0.5, 0.05, 0.0, 0.0),), n * T.TS - T.TS)
    clean = T.simulate_linear(v, lin, prof, 0)
    assert np.array_equal(T.simulate_linear(v, lin, prof, 0, rate_noise=np.zeros((n, 3))).u, clean.u)
    noisy = T.simulate_linear(v, lin, prof, 0, rate_noise=nz)
    assert np.abs(np.diff(noisy.u[:, 1])).sum() > 2 * np.abs(np.diff(clean.u[:, 1])).sum()  # Kd x gyro noise: more servo travel


def _lqr_delay_state_space(c):
    """The delay-design LQR (rate filter off, reference 0, no saturation) as a state space from m = [y, w] to u:
    s = [z_hat, u[k-1], xi], s+ = Ac s + Bc m, u = Cc s + Dc m (heli_controller.lqr module docstring)."""
    d, n = c.design, c.plant.n
    nz = n - 6
    k = d.k
    kz, ku, ki = k[:, 6:n], k[:, n:n + 3], k[:, n + 3:]
    cc, dc = -np.hstack([kz, ku, ki]), -k[:, :6]
    ac = np.zeros((nz + 6, nz + 6))
    bc = np.zeros((nz + 6, 6))
    ac[:nz, :nz], ac[:nz, nz:nz + 3], bc[:nz] = d.ad[6:, 6:], d.bd[6:], d.ad[6:, :6]
    ac[nz:nz + 3], bc[nz:nz + 3] = cc, dc
    ac[nz + 3:, nz + 3:], bc[nz + 3:, :3] = np.eye(3), T.TS * np.eye(3)
    return ac, bc, cc, dc


def test_lqr_design_delay_frf_is_its_state_space_and_raises_the_phase_margin():
    """lqr.design_delay_samples 1: the tuner's impulse-response FRF of the controller equals the closed form of its
    state space; that controller on its own (delayed) design plant has the closed-loop poles of the design,
    eig(Aa - Ba K) and the observer's eig(Ad_zz); and on belt_cpx.yaml's linear loop the roll and pitch phase margins
    (hand-tuned weights) are larger than today's design's, with the one-sample delay (roll 7 -> 21 deg) and without it
    (lockstep, 24 -> 35 deg)."""
    from heli_controller import lqr

    v = {**tuned_params(), "controller.type": "lqr"}
    w1 = {**v, "lqr.design_delay_samples": 1, "lqr.rate_filter_time_constant": 0.0, "driver.collective": 0.05}
    c = T.fresh_controller(w1)
    ac, bc, cc, dc = _lqr_delay_state_space(c)
    z = np.exp(1j * T.FREQS * T.TS)
    closed = np.array([cc @ np.linalg.solve(zi * np.eye(ac.shape[0]) - ac, bc) + dc for zi in z])
    assert np.allclose(T.controller_frf(w1, T.FREQS), closed, rtol=1e-6, atol=1e-6 * np.max(np.abs(closed)))
    # the loop on the design plant with the delay: plant x+ = Ad x + Bd u[k-1] (state [x, u_held]) and the controller
    d, n = c.design, c.plant.n
    nz, nc = n - 6, ac.shape[0]
    big = np.zeros((n + 3 + nc, n + 3 + nc))
    big[:n, :n], big[:n, n:n + 3] = d.ad, d.bd
    big[n:n + 3, :6], big[n:n + 3, n + 3:] = dc, cc  # u_held+ = u[k]
    big[n + 3:, :6], big[n + 3:, n + 3:] = bc, ac
    aa, ba = lqr.augment_delay(d.ad, d.bd, T.TS)
    want = np.concatenate([np.linalg.eigvals(aa - ba @ d.k), np.linalg.eigvals(d.ad[6:, 6:]), np.zeros(3)])
    got = np.linalg.eigvals(big)
    assert np.allclose(np.sort_complex(np.round(got, 8)), np.sort_complex(np.round(want, 8)), atol=1e-6)
    assert nz == 4
    # margins on belt_cpx.yaml's linear loop, the default rate filter kept
    lin = T.linear_loop(load_model_params())
    for delay_s, gain in ((T.TS, 10.0), (0.0, 8.0)):
        m0 = T.margins(v, lin, delay_s)
        m1 = T.margins({**v, "lqr.design_delay_samples": 1}, lin, delay_s)
        assert m1["roll"][1] > m0["roll"][1] + gain and m1["pitch"][1] > m0["pitch"][1] + 5.0, (delay_s, m0, m1)


@pytest.mark.parametrize("mode", ["rate", "measurement"])
def test_controller_frf_models_the_pid_lead_exactly(mode):
    """The tuner's controller FRF (impulse responses) of a PID with the lead on (roll, pitch) equals the discrete
    implementation's: a sine fed through PidController.update (the roll angle, and in rate mode the roll rate), gain
    and phase of U_lat measured over whole periods; and the lead's own (T s + 1) / (a T s + 1) (backward Euler) times
    the PID without it."""
    from heli_controller.controller import make_controller

    v = {**tuned_params(), "controller.type": "pid", "driver.collective": load_model_params().hover_collective,
         "roll.derivative_on": mode, "roll.lead_time_constant": 0.3, "roll.lead_ratio": 0.1,
         "roll.setpoint_weight": 0.5, "roll.u_clamp_min": -1e3, "roll.u_clamp_max": 1e3}
    ts, per, n_per = T.TS, 40, 20  # 40 samples a period: w = 7.85 rad/s, 20 periods measured after 40 of transient
    w = np.array([2 * math.pi / (per * ts)])
    kf = T.controller_frf(v, w)
    off = T.controller_frf({**v, "roll.lead_time_constant": 0.0}, w)
    z = np.exp(1j * w[0] * ts)
    s = (1 - 1 / z) / ts
    assert kf[0, 0, 0] == pytest.approx(off[0, 0, 0] * (0.3 * s + 1) / (0.03 * s + 1), rel=1e-6)
    for src in ([0, 3] if mode == "rate" else [0]):
        ctl = make_controller(v)
        eps, n0 = 1e-4, 40 * per
        k_all = np.arange(n0 + n_per * per)
        x = eps * np.sin(w[0] * ts * k_all)
        u = np.zeros(k_all.size)
        for k in k_all:
            m = np.zeros(6)
            m[src] = x[k]
            u[k] = ctl.update((0.0, 0.0, 0.0), m[:3], m[3:], ts)[1]
        u0 = make_controller(v).update((0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3, ts)[1]  # the driver's offset
        sel = k_all >= n0
        ph = np.exp(-1j * w[0] * ts * k_all[sel])
        h = np.sum((u[sel] - u0) * ph) / np.sum(x[sel] * ph)
        assert h == pytest.approx(kf[0, 0, src], rel=2e-3)


def test_lead_knobs_named_with_their_ranges():
    v = {**tuned_params(), "controller.type": "pid"}
    names = T.lead_knobs(v)
    assert names == ["roll.lead_time_constant", "roll.lead_ratio", "roll.setpoint_weight",
                     "pitch.lead_time_constant", "pitch.lead_ratio", "pitch.setpoint_weight"]
    assert T.lead_knobs(v, ["yaw"]) == ["yaw.lead_time_constant", "yaw.lead_ratio"]  # no setpoint weight on yaw (wrapped)
    ks = T.knobs("pid", v, [*T.PRESETS["pid"], *names])
    rng = {k.name: (k.lo, k.hi, k.axis) for k in ks}
    assert rng["roll.lead_time_constant"] == (*T.LEAD_RANGES[".lead_time_constant"], "roll")
    assert rng["pitch.setpoint_weight"] == (*T.LEAD_RANGES[".setpoint_weight"], "pitch")
    w = T.with_gains({**v, "roll.lead_time_constant": 0.3}, ks, T.log_gains({**v, "roll.lead_time_constant": 0.3}, ks))
    assert w["roll.lead_time_constant"] == pytest.approx(0.3) and w["roll.setpoint_weight"] == pytest.approx(1.0)
    assert {"roll.lead_time_constant", "roll.lead_ratio"} <= set(T.gain_params(w, ks))
