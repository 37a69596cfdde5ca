"""Output-error fit of the plant core to recorded runs: short segments, Levenberg-Marquardt; no ROS.

Multiple shooting without continuity constraints: every run is cut into segments of
``seg_len`` samples (1 s by default: the open loop is unstable, a long simulation diverges).
Each segment starts from its own initial state (attitude = the measured attitude rotated by a
fitted small angle, rates = gyro + fitted offset, the four flapping states fitted from 0): 10
local unknowns per segment, beside the global model parameters (fitted as factors of their
prior, bounded, :mod:`heli_sysid.parameters`). Residuals: attitude (rotation angle between
the estimator's attitude and the prediction, rad / ``sigma_att``, 2 deg) and body rates (gyro minus
prediction, rad/s / ``sigma_rate``, 0.0066) at every sample.

Solver (:func:`solve`): bounded Levenberg-Marquardt whose normal equations are reduced by the
Schur complement of the block-diagonal segment part (the Jacobian's sparsity: each segment's
residuals depend on its own 10 states and the P globals), so each iteration solves one P x P
and S 10 x 10 systems; the Jacobian is forward differences of every segment and perturbation
in one vectorised batch (:class:`heli_sysid.batch_model.BatchModel`).

Identifiability (:func:`select`, :func:`uncertainty`): the global Jacobian with the segments'
states projected out; a parameter is held at its prior when it correlates above ``max_corr``
(0.95) with another (the worse-determined of the pair is held) or when its 95 % half-width
exceeds ``max_rel_ci`` (50 %). The covariance of the fitted set is a segment-cluster sandwich
(honest for coloured residuals), never below the white-noise bound inflated for the lag-1
autocorrelation, *plus* the held parameters' prior uncertainty (+-30 % uniform, sd 17 %)
propagated through the Jacobian ("consider" parameters): a parameter fitted against a wrongly
held one gets the wide interval it deserves, not a narrow one. Condition number and numerical
rank of the normalised Jacobian are reported. The separability test runs at the estimate of a
pilot fit with every candidate free (never reported), then at each round's estimate.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from heli_model_sim.model_params import ModelParams
from heli_msgs_py import quaternion as quat
from heli_sysid.batch_model import BatchModel
from heli_sysid.parameters import check_keys, factor_bounds, value_of
from heli_sysid.recording import Recording

N_LOCAL = 10  # per segment: 3 attitude, 3 rate, 4 flapping
FLIP = np.array([1.0, 1.0, -1.0, -1.0])  # FLU <-> z-down quaternion (an involution)
FLIPV = np.array([1.0, -1.0, -1.0])


def attitude_error(q_meas: np.ndarray, q_pred: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, body axes) from the measured to the predicted attitude, (..., 3)."""
    d = quat.multiply(q_meas * np.array([1.0, -1.0, -1.0, -1.0]), q_pred)
    d = d * np.sign(d[..., :1] + 1e-300)
    return 2.0 * d[..., 1:]


@dataclass
class Segments:
    """Data cut into S segments of L samples: inputs (S, L, 4), measured z-down attitude (S, L+1, 4), rates (S, L+1, 3)."""

    u: np.ndarray
    q: np.ndarray
    w: np.ndarray
    origin: list[tuple[int, int]]  # (recording index, first sample)

    @property
    def count(self) -> int:
        return int(self.u.shape[0])


def cut(recs: Sequence[Recording], seg_len: int = 50, skip_s: float = 3.0, ts: float = 0.02) -> Segments:
    """Segments of ``seg_len`` samples from each recording, after ``skip_s`` s (hold and alignment)."""
    us, qs, ws, org = [], [], [], []
    for i, r in enumerate(recs):
        k = int(np.searchsorted(r.t, r.t[0] + skip_s - 1e-9))
        while k + seg_len < len(r):
            sl = slice(k, k + seg_len + 1)
            us.append(r.u[k:k + seg_len])
            qs.append(r.attitude[sl] * FLIP)
            ws.append(r.gyro[sl] * FLIPV)
            org.append((i, k))
            k += seg_len
    if not us:
        raise ValueError(f"no {seg_len}-sample segment after the first {skip_s} s: the runs are too short")
    return Segments(np.array(us), np.array(qs), np.array(ws), org)


class Problem:
    """Residuals and their Jacobian for a set of fitted keys over ``segs``."""

    def __init__(self, base: ModelParams, segs: Segments, keys: Sequence[str], fixed: dict[str, float] | None = None,
                 ts: float = 0.02, dt: float = 0.004, sigma_att: float = math.radians(0.3), sigma_rate: float = 0.0066) -> None:
        check_keys(keys)
        self.base, self.segs, self.keys = base, segs, list(keys)
        self.fixed = dict(fixed or {})  # held keys -> value (SI)
        self.prior = np.array([value_of(base, k) for k in self.keys])
        self.ts, self.dt = ts, dt
        self.wa, self.wr = 1.0 / sigma_att, 1.0 / sigma_rate
        self.nfev = 0
        self.sim_s = 0.0

    @property
    def n_global(self) -> int:
        return len(self.keys)

    def _simulate(self, factors: np.ndarray, local: np.ndarray) -> np.ndarray:
        """factors (V, P), local (V, S, 10) -> residuals (V, S, L+1, 6)."""
        w0 = time.perf_counter()
        sg = self.segs
        v_count, s_count = factors.shape[0], sg.count
        b = v_count * s_count
        over = {k: np.repeat(factors[:, i] * self.prior[i], s_count) for i, k in enumerate(self.keys)}
        for k, val in self.fixed.items():
            over[k] = np.full(b, val)
        bm = BatchModel(self.base, over, b, self.dt)
        loc = local.reshape(b, N_LOCAL)
        q0 = np.tile(sg.q[:, 0], (v_count, 1))
        q0 = quat.multiply(q0, quat.from_rotvec(loc[:, 0:3]))
        w0_ = np.tile(sg.w[:, 0], (v_count, 1)) + loc[:, 3:6]
        s = np.concatenate([q0.T, w0_.T, loc[:, 6:10].T])
        L = sg.u.shape[1]
        qp = np.empty((L + 1, 4, b))
        wp = np.empty((L + 1, 3, b))
        qp[0], wp[0] = s[:4], s[4:7]
        u = np.tile(sg.u, (v_count, 1, 1))  # (b, L, 4)
        for j in range(L):
            s = bm.step(s, u[:, j, :].T, self.ts)
            qp[j + 1], wp[j + 1] = s[:4], s[4:7]
        qp = qp.transpose(2, 0, 1).reshape(v_count, s_count, L + 1, 4)
        wp = wp.transpose(2, 0, 1).reshape(v_count, s_count, L + 1, 3)
        ea = attitude_error(sg.q[None], qp) * self.wa
        er = (wp - sg.w[None]) * self.wr
        r = np.concatenate([ea, er], axis=-1)
        self.sim_s += time.perf_counter() - w0
        return np.where(np.isfinite(r), r, 1e3)

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.n_global
        return x[:p], x[p:].reshape(self.segs.count, N_LOCAL)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        g, loc = self.split(x)
        self.nfev += 1
        return self._simulate(g[None], loc[None]).ravel()

    def jacobian_parts(self, x: np.ndarray, h: float = 1e-6, local_only: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r0 (S, M), J_global (S, M, P), J_local (S, M, 10)) by forward differences in one batch
        (``local_only``: J_global empty, the model parameters not perturbed)."""
        g, loc = self.split(x)
        p, s = (0 if local_only else self.n_global), self.segs.count
        v = 1 + p + N_LOCAL
        fac = np.tile(g, (v, 1))
        lo = np.tile(loc[None], (v, 1, 1))
        if local_only and not g.size:
            fac = np.zeros((v, 0))
        for i in range(p):
            fac[1 + i, i] += h
        for i in range(N_LOCAL):
            lo[1 + p + i, :, i] += h
        r = self._simulate(fac, lo).reshape(v, s, -1)
        r0 = r[0]
        jg = ((r[1:1 + p] - r0) / h).transpose(1, 2, 0)
        jl = ((r[1 + p:] - r0) / h).transpose(1, 2, 0)
        return r0, jg, jl


def fit_local(prob: Problem, g: np.ndarray, loc: np.ndarray, iters: int = 3) -> np.ndarray:
    """Gauss-Newton on the segments' initial states alone (model parameters fixed): a good start."""
    for _ in range(iters):
        x = np.concatenate([g, loc.ravel()])
        r0, _, jl = prob.jacobian_parts(x, local_only=True)
        for i in range(prob.segs.count):
            d, *_ = np.linalg.lstsq(jl[i], -r0[i], rcond=None)
            loc[i] += d
    return loc


def _normal_blocks(r0: np.ndarray, jg: np.ndarray, jl: np.ndarray) -> tuple[np.ndarray, ...]:
    """Blocks of the Gauss-Newton normal equations: A (P, P), B (S, P, 10), D (S, 10, 10), gradient parts."""
    return (np.einsum("smp,smq->pq", jg, jg), np.einsum("smp,smk->spk", jg, jl), np.einsum("smk,sml->skl", jl, jl),
            np.einsum("smp,sm->p", jg, r0), np.einsum("smk,sm->sk", jl, r0))


def _lm_step(blocks: tuple[np.ndarray, ...], lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt step (Marquardt diagonal damping ``lam``) by the Schur complement of the
    block-diagonal segment part: only a P x P system is solved, plus S independent 10 x 10 ones."""
    a, b, d, gg, gl = blocks
    p = a.shape[0]
    eye = np.eye(d.shape[1])
    dd = d + (lam * np.diagonal(d, axis1=1, axis2=2)[..., None] + 1e-12) * eye
    x = np.linalg.solve(dd, np.concatenate([b.transpose(0, 2, 1), gl[..., None]], axis=2))  # D^-1 [B^T, g_l]
    if p:
        sc = a + lam * np.diag(np.diag(a)) - np.einsum("spk,skq->pq", b, x[:, :, :p])
        rhs = -(gg - np.einsum("spk,sk->p", b, x[:, :, p]))
        dg = np.linalg.lstsq(sc, rhs, rcond=1e-12)[0]
    else:
        dg = np.zeros(0)
    dl = -x[:, :, p] - np.einsum("skp,p->sk", x[:, :, :p], dg)
    return dg, dl


def solve(prob: Problem, g: np.ndarray, loc: np.ndarray, lb: np.ndarray, ub: np.ndarray, max_iter: int = 20,
          ftol: float = 1e-5, tick: Callable[[], None] | None = None) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Bounded Levenberg-Marquardt on (factors ``g``, segment states ``loc``); factors clipped to [lb, ub].
    One batched Jacobian per iteration, one batched simulation per trial step. -> (g, loc, evaluations, cost)."""
    g, loc = g.copy(), loc.copy()
    x = np.concatenate([g, loc.ravel()])
    r0, jg, jl = prob.jacobian_parts(x)
    cost = 0.5 * float(r0.ravel() @ r0.ravel())
    lam, nev = 1e-3, 1
    for _ in range(max_iter):
        if tick:
            tick()
        blocks = _normal_blocks(r0, jg, jl)
        improved = False
        while lam < 1e8:
            dg, dl = _lm_step(blocks, lam)
            g_new = np.clip(g + dg, lb, ub)
            loc_new = loc + dl
            r = prob.residuals(np.concatenate([g_new, loc_new.ravel()]))
            nev += 1
            c_new = 0.5 * float(r @ r)
            if c_new < cost:
                improved = True
                break
            lam *= 4.0
        if not improved:
            break
        gain = cost - c_new
        g, loc, cost, lam = g_new, loc_new, c_new, max(lam / 3.0, 1e-7)
        if gain < ftol * cost:
            break
        r0, jg, jl = prob.jacobian_parts(np.concatenate([g, loc.ravel()]))
        nev += 1
    return g, loc, nev, cost


def project_segments(r0: np.ndarray, jg: np.ndarray, jl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Residuals and global Jacobian with each segment's own initial states projected out, (S, M), (S, M, P)."""
    jp, rp = np.empty_like(jg), np.empty_like(r0)
    for i in range(jg.shape[0]):
        q, _ = np.linalg.qr(jl[i])
        jp[i] = jg[i] - q @ (q.T @ jg[i])
        rp[i] = r0[i] - q @ (q.T @ r0[i])
    return rp, jp


@dataclass
class Uncertainty:
    """Covariance of the fitted factors (fitted order): data part (segment-cluster sandwich) + held-prior part."""

    fitted: list[str]
    held: list[str]
    cov: np.ndarray  # total (data + consider)
    cov_data: np.ndarray
    alias: np.ndarray  # (F, H): d fitted factor / d held factor
    inflation: float  # sandwich / white-noise variance, median over the fitted set
    rho: float  # lag-1 autocorrelation of the residuals (mean over the 6 channels)
    cond: float  # condition number of the column-normalised projected Jacobian (all candidates)
    rank: int  # its numerical rank (singular values > 1e-6 x largest)

    def ci95(self) -> np.ndarray:
        """95 % half-widths in factor units (relative to the prior)."""
        return 1.96 * np.sqrt(np.maximum(np.diag(self.cov), 0.0))

    def corr(self) -> np.ndarray:
        sd = np.sqrt(np.maximum(np.diag(self.cov_data), 1e-300))
        return self.cov_data / np.outer(sd, sd)


def uncertainty(r0: np.ndarray, jg: np.ndarray, jl: np.ndarray, keys: Sequence[str], fitted: Sequence[str],
                cluster: int = 3, prior_sd: float = 0.3 / math.sqrt(3.0), nominal: bool = False) -> Uncertainty:
    """Covariance of the ``fitted`` subset of ``keys`` (columns of ``jg``) at the residuals ``r0``.

    Data part: the sandwich H^-1 (sum_c g_c g_c^T) H^-1 over clusters c of ``cluster`` consecutive
    segments (g_c = the cluster's score J_c^T r_c, segments' own states projected out): honest for
    coloured and uneven residuals (the CEKF's attitude errors are neither white nor independent of
    the motion); never below the white-noise s^2 H^-1 inflated for the lag-1 autocorrelation.
    Held part ("consider" parameters): a held factor is only known to its prior, +-``prior_sd``
    (1 sigma, relative); its effect on the fitted set, alias = H_FF^-1 H_FH, adds alias sd^2 alias^T.
    ``nominal``: data part = H^-1 alone (residuals at their stated sigmas: for the prior, whose residuals
    are model error, not noise).
    """
    keys = list(keys)
    rp, jp = project_segments(r0, jg, jl)
    s_count, m, p = jp.shape
    fi = [keys.index(k) for k in fitted]
    hi = [i for i in range(p) if i not in fi]
    flat = jp.reshape(s_count * m, p)
    norms = np.linalg.norm(flat, axis=0)
    sv = np.linalg.svd(flat / np.where(norms > 0, norms, 1.0), compute_uv=False) if p else np.ones(1)
    cond = float(sv[0] / max(sv[-1], 1e-300))
    rank = int(np.sum(sv > 1e-6 * sv[0]))
    rr = r0.reshape(s_count, -1, 6)
    rho = float(np.clip(np.nanmean([np.corrcoef(rr[:, :-1, c].ravel(), rr[:, 1:, c].ravel())[0, 1] for c in range(6)]), 0.0, 0.99))
    h = flat.T @ flat
    f = len(fi)
    if not f:
        z = np.zeros((0, 0))
        return Uncertainty([], [keys[i] for i in hi], z, z, np.zeros((0, len(hi))), 1.0, rho, cond, rank)
    hff = h[np.ix_(fi, fi)]
    hinv = np.linalg.pinv(hff)
    dof = max(rp.size - f - N_LOCAL * s_count, 1)
    s2 = float(rp.ravel() @ rp.ravel()) / dof
    white = s2 * (1 + rho) / (1 - rho) * hinv
    score = np.einsum("smp,sm->sp", jp[:, :, fi], rp)  # (S, F) per-segment scores
    n_cl = max(s_count // cluster, 1)
    sc = np.add.reduceat(score, np.arange(0, n_cl * cluster, cluster), axis=0) if n_cl > 1 else score.sum(axis=0, keepdims=True)
    meat = sc.T @ sc * (n_cl / max(n_cl - 1, 1))
    sand = hinv @ meat @ hinv
    dw, ds = np.diag(white), np.diag(sand)
    inflation = float(np.median(ds / np.where(dw > 0, dw, 1e-300)))
    # never claim less than the white-noise bound: scale the sandwich up where it is below it
    k = np.sqrt(np.maximum(dw / np.where(ds > 0, ds, 1e-300), 1.0))
    cov_data = hinv if nominal else sand * np.outer(k, k)
    alias = hinv @ h[np.ix_(fi, hi)] if hi else np.zeros((f, 0))
    cov = cov_data + prior_sd**2 * alias @ alias.T
    return Uncertainty([keys[i] for i in fi], [keys[i] for i in hi], cov, cov_data, alias, inflation, rho, cond, rank)


def select(r0: np.ndarray, jg: np.ndarray, jl: np.ndarray, keys: Sequence[str], max_rel_ci: float = 0.5,
           max_corr: float = 0.95, prior_sd: float = 0.3 / math.sqrt(3.0), nominal: bool = False
           ) -> tuple[list[str], dict[str, str], Uncertainty]:
    """The separable subset: starting from every key, hold (one at a time) the worst-determined member of
    the most correlated pair while |r| > ``max_corr``, then the widest interval while its 95 % half-width
    from the data (given the fitted others, not counting the held priors) exceeds ``max_rel_ci``.
    -> (fitted, held -> reason, final Uncertainty)."""
    keys = list(keys)
    fitted = list(keys)
    held: dict[str, str] = {}
    while True:
        u = uncertainty(r0, jg, jl, keys, fitted, prior_sd=prior_sd, nominal=nominal)
        if not fitted:
            return fitted, held, u
        ci = 1.96 * np.sqrt(np.maximum(np.diag(u.cov_data), 0.0))  # data part: holding one never cascades
        c = np.abs(u.corr()) - np.eye(len(fitted))
        i, j = np.unravel_index(int(np.argmax(c)), c.shape) if len(fitted) > 1 else (0, 0)
        if len(fitted) > 1 and c[i, j] > max_corr:
            drop = i if ci[i] >= ci[j] else j
            other = j if drop == i else i
            held[fitted[drop]] = f"not separable from {fitted[other]} (r = {u.corr()[drop, other]:+.3f})"
        elif float(ci.max()) > max_rel_ci:
            drop = int(np.argmax(ci))
            held[fitted[drop]] = f"not separable: +-{min(100 * ci[drop], 9999):.0f} % at 95 % given the others"
        else:
            return fitted, held, u
        fitted.pop(drop)


@dataclass
class FitResult:
    """Outcome of :func:`fit` (values in SI; factors = value / prior)."""

    keys: list[str]  # candidates considered
    fitted: list[str]  # fitted (separable)
    held: dict[str, str]  # held at prior -> reason
    prior: dict[str, float]
    value: dict[str, float]
    ci95: dict[str, float]  # half-width, SI, fitted parameters only (data + held priors)
    ci95_data: dict[str, float]  # the data part alone
    corr: np.ndarray  # correlations among the fitted set (fitted order), data part
    aliases: dict[str, list[tuple[str, float]]]  # held -> fitted parameters it moves (d fitted / d held, factors, > 0.1)
    cost: float
    rms_att_deg: float
    rms_rate: float
    iterations: int
    wall_s: float
    rounds: list[dict] = field(default_factory=list)
    combos: list[tuple[str, str, float, float, float]] = field(default_factory=list)  # see _combos
    inflation: float = 1.0
    rho: float = 0.0
    cond: float = 1.0
    rank: int = 0
    prior_sd: float = 0.3 / math.sqrt(3.0)

    def params(self, base: ModelParams) -> ModelParams:
        """``base`` with the fitted values."""
        from heli_sysid.parameters import with_values

        return with_values(base, {k: self.value[k] for k in self.fitted})


def _combos(r0: np.ndarray, jg: np.ndarray, jl: np.ndarray, keys: Sequence[str], prior_sd: float, max_corr: float = 0.95
            ) -> list[tuple[str, str, float, float, float]]:
    """Pairs the data tie together (|r| > ``max_corr`` with every key fitted): for (a, b) the data fix
    a / b^beta (beta = cov_ab / var_b, factor units ~ relative changes) far better than a or b alone.
    -> (a, b, beta, 95 % half-width of a given b (relative), r)."""
    u = uncertainty(r0, jg, jl, keys, keys, prior_sd=prior_sd)
    c, cv = u.corr(), u.cov_data
    out = []
    for i in range(len(keys)):
        for j in range(len(keys)):
            if i != j and abs(c[i, j]) > max_corr and cv[i, i] >= cv[j, j]:
                beta = cv[i, j] / cv[j, j]
                out.append((keys[i], keys[j], float(beta), float(1.96 * math.sqrt(max(cv[i, i] - cv[i, j] * beta, 0.0))), float(c[i, j])))
    return sorted(out, key=lambda t: -abs(t[4]))


def fit(base: ModelParams, recs: Sequence[Recording], keys: Sequence[str], seg_len: int = 50, skip_s: float = 3.0,
        dt: float = 0.004, max_rel_ci: float = 0.5, rounds: int = 3, max_nfev: int = 20, max_corr: float = 0.95,
        prior_sd: float = 0.3 / math.sqrt(3.0), pilot: bool = True, sigma_att_deg: float = 2.0,
        progress: Callable[[str, int, int], None] | None = None
        ) -> FitResult:
    """Fit ``keys`` of ``base`` to ``recs``; non-separable keys held at prior (see the module docstring).
    ``max_nfev``: Levenberg-Marquardt iterations (one Jacobian each) per round; ``pilot``: select at the
    estimate of a pilot fit of every key (else at the prior, from the Jacobian at the stated sigmas);
    ``sigma_att_deg``: weight of the estimator's attitude (2 deg: under rotor vibration the CEKF's
    attitude carries 0.3-0.7 deg biases that bent the flapping parameters by ~20 % at 0.3 deg; the
    gyro rates, unbiased, then carry the fit)."""
    w0 = time.perf_counter()
    check_keys(keys)
    keys = list(keys)
    segs = cut(recs, seg_len, skip_s)
    prior = {k: value_of(base, k) for k in keys}
    values = dict(prior)
    loc = np.zeros((segs.count, N_LOCAL))
    fitted: list[str] = []
    held: dict[str, str] = {}
    history: list[dict] = []
    iters = 0
    tick = progress or (lambda stage, i, n: None)
    allp = Problem(base, segs, keys, dt=dt, sigma_att=math.radians(sigma_att_deg))
    loc = fit_local(allp, np.ones(len(keys)), loc, iters=2)
    if pilot:
        # pilot fit with every candidate free (the damping keeps unseparable directions near the prior):
        # only a linearisation point near the data for the separability test, never the reported fit
        lb, ub = factor_bounds(keys, prior)
        g, loc, nev, cost = solve(allp, np.ones(len(keys)), loc, lb, ub, max_iter=max_nfev,
                                  tick=lambda: tick("pilot fit", allp.nfev, max_nfev))
        iters += nev
        values = {k: float(g[i] * prior[k]) for i, k in enumerate(keys)}
        history.append({"round": "pilot (all free)", "cost": cost})
    for rnd in range(rounds):
        # separability of every candidate at the current estimate
        xg = np.array([values[k] / prior[k] for k in keys])
        if rnd > 0:
            loc = fit_local(allp, xg, loc, iters=1)
        tick("identifiability", rnd, rounds)
        r0, jg, jl = allp.jacobian_parts(np.concatenate([xg, loc.ravel()]))
        new, new_held, _ = select(r0, jg, jl, keys, max_rel_ci, max_corr, prior_sd, nominal=rnd == 0 and not pilot)
        history.append({"round": rnd, "separable": list(new), "held": dict(new_held), "cost": 0.5 * float(r0.ravel() @ r0.ravel())})
        if rnd > 0 and set(new) == set(fitted):
            break
        fitted, held = list(new), dict(new_held)
        for k in held:
            values[k] = prior[k]
        prob = Problem(base, segs, fitted, fixed={k: prior[k] for k in held}, dt=dt, sigma_att=math.radians(sigma_att_deg))
        g0 = np.array([values[k] / prior[k] for k in fitted])
        lb, ub = factor_bounds(fitted, prior)
        g, loc, nev, _ = solve(prob, np.clip(g0, lb, ub), loc, lb, ub, max_iter=max_nfev,
                               tick=lambda rnd=rnd, prob=prob: tick(f"fit round {rnd + 1}", prob.nfev, max_nfev))
        iters += nev
        for i, k in enumerate(fitted):
            values[k] = float(g[i] * prior[k])
    # final uncertainty at the solution: every candidate's column (held ones as consider parameters)
    xg = np.array([values[k] / prior[k] for k in keys])
    r0, jg, jl = allp.jacobian_parts(np.concatenate([xg, loc.ravel()]))
    u = uncertainty(r0, jg, jl, keys, fitted, prior_sd=prior_sd)
    ci_f, cid = u.ci95(), 1.96 * np.sqrt(np.maximum(np.diag(u.cov_data), 0.0))
    ci = {k: float(ci_f[i] * abs(prior[k])) for i, k in enumerate(fitted)}
    ci_data = {k: float(cid[i] * abs(prior[k])) for i, k in enumerate(fitted)}
    # a held factor off by d moves the least-squares fit by -alias d (the fitted set compensates)
    aliases = {h: sorted(((fitted[i], -float(u.alias[i, j])) for i in range(len(fitted)) if abs(u.alias[i, j]) > 0.1),
                         key=lambda t: -abs(t[1])) for j, h in enumerate(u.held)}
    combos = _combos(r0, jg, jl, keys, prior_sd) if len(keys) > 1 else []
    rr = r0.reshape(-1, 6)
    return FitResult(keys, fitted, held, prior, values, ci, ci_data, u.corr(), aliases, 0.5 * float(r0.ravel() @ r0.ravel()),
                     float(np.degrees(np.sqrt(np.mean((rr[:, :3] / allp.wa) ** 2)))), float(np.sqrt(np.mean((rr[:, 3:] / allp.wr) ** 2))),
                     iters, time.perf_counter() - w0, history, combos, u.inflation, u.rho, u.cond, u.rank, prior_sd)
