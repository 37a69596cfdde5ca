"""Output-error fit of the plant core to recorded runs: short segments, scipy least_squares; no ROS.

Multiple shooting without continuity constraints: every run is cut into segments of
``seg_len`` samples (1 s by default: the open loop is unstable, a long simulation diverges).
Each segment starts from its own initial state (attitude = the measured attitude rotated by a
fitted small angle, rates = gyro + fitted offset, the four flapping states fitted from 0): 10
local unknowns per segment, beside the global model parameters (fitted as factors of their
prior, bounded, :mod:`heli_sysid.parameters`). Residuals: attitude (rotation angle between
the estimator's attitude and the prediction, rad / ``sigma_att``) and body rates (gyro minus
prediction, rad/s / ``sigma_rate``) at every sample.

Identifiability (:func:`identifiability`): the Jacobian of the global parameters with the
segments' initial states projected out, columns normalised, pivoted QR. A parameter is
separable when its precision *given the parameters picked before it* (|R_kk| of the pivoted
QR) gives a 95 % half-width below ``max_rel_ci`` of its value; the others are held at their
prior, reported, never fitted. Covariance of the fitted set = s^2 (J^T J)^-1, inflated by
(1 + rho) / (1 - rho) for the lag-1 autocorrelation rho of the residuals (the CEKF's errors
are not white), 95 % intervals = 1.96 sigma, correlations from it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.sparse

from heli_model_sim.model_params import ModelParams
from heli_sysid.batch_model import BatchModel
from heli_sysid.parameters import BY_KEY, check_keys, value_of
from heli_sysid.recording import Recording

N_LOCAL = 10  # per segment: 3 attitude, 3 rate, 4 flapping
FLIP = np.array([1.0, 1.0, -1.0, -1.0])  # FLU <-> z-down quaternion (an involution)
FLIPV = np.array([1.0, -1.0, -1.0])


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product over the last axis (wxyz)."""
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def _small_rot(v: np.ndarray) -> np.ndarray:
    """Quaternion of the rotation vector ``v`` (..., 3)."""
    a = np.linalg.norm(v, axis=-1, keepdims=True)
    s = np.where(a > 1e-12, np.sin(a / 2) / np.where(a > 1e-12, a, 1.0), 0.5)
    return np.concatenate([np.cos(a / 2), s * v], axis=-1)


def attitude_error(q_meas: np.ndarray, q_pred: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, body axes) from the measured to the predicted attitude, (..., 3)."""
    d = _qmul(q_meas * np.array([1.0, -1.0, -1.0, -1.0]), q_pred)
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


@dataclass
class FitResult:
    """Outcome of :func:`fit` (values in SI; factors = value / prior)."""

    keys: list[str]  # candidates considered
    fitted: list[str]  # fitted (separable)
    held: dict[str, str]  # held at prior -> reason
    prior: dict[str, float]
    value: dict[str, float]
    ci95: dict[str, float]  # half-width, SI, fitted parameters only
    corr: np.ndarray  # correlations among the fitted set (fitted order)
    aliases: dict[str, list[tuple[str, float]]]  # held -> fitted parameters it would move (coefficient)
    cost: float
    rms_att_deg: float
    rms_rate: float
    iterations: int
    wall_s: float
    rounds: list[dict] = field(default_factory=list)

    def params(self, base: ModelParams) -> ModelParams:
        """``base`` with the fitted values."""
        from heli_sysid.parameters import with_values

        return with_values(base, {k: self.value[k] for k in self.fitted})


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
        q0 = _qmul(q0, _small_rot(loc[:, 0:3]))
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

    def jacobian(self, x: np.ndarray) -> scipy.sparse.csr_matrix:
        _, jg, jl = self.jacobian_parts(x)
        s, m, p = jg.shape
        dense = scipy.sparse.csr_matrix(jg.reshape(s * m, p))
        local = scipy.sparse.block_diag([jl[i] for i in range(s)], format="csr")
        return scipy.sparse.hstack([dense, local], format="csr")

    def sparsity(self) -> scipy.sparse.csr_matrix:
        s, m = self.segs.count, self.segs.u.shape[1] + 1
        dense = scipy.sparse.csr_matrix(np.ones((s * m * 6, self.n_global)))
        local = scipy.sparse.block_diag([np.ones((m * 6, N_LOCAL))] * s, format="csr")
        return scipy.sparse.hstack([dense, local], format="csr")


def fit_local(prob: Problem, g: np.ndarray, loc: np.ndarray, iters: int = 3) -> np.ndarray:
    """Gauss-Newton on the segments' initial states alone (model parameters fixed): a good start."""
    for _ in range(iters):
        x = np.concatenate([g, loc.ravel()])
        r0, _, jl = prob.jacobian_parts(x, local_only=True)
        for i in range(prob.segs.count):
            d, *_ = np.linalg.lstsq(jl[i], -r0[i], rcond=None)
            loc[i] += d
    return loc


def identifiability(r0: np.ndarray, jg: np.ndarray, jl: np.ndarray, keys: Sequence[str], n_fit_global: int,
                    max_rel_ci: float = 0.5) -> dict:
    """Pivoted-QR separability, covariance, correlations (see the module docstring); factors units.
    ``separable`` is in pivot order; ``cov`` rows/columns follow ``cov_keys`` (``keys`` order)."""
    s, m, p = jg.shape
    jp = np.empty_like(jg)
    for i in range(s):
        q, _ = np.linalg.qr(jl[i])
        jp[i] = jg[i] - q @ (q.T @ jg[i])
    jp = jp.reshape(s * m, p)
    r = r0.ravel()
    dof = max(r.size - n_fit_global - N_LOCAL * s, 1)
    s2 = float(r @ r) / dof
    rr = r0.reshape(s, -1, 6)
    rho = float(np.clip(np.mean([np.corrcoef(rr[:, :-1, c].ravel(), rr[:, 1:, c].ravel())[0, 1] for c in range(6)]), 0.0, 0.99))
    s2 *= (1 + rho) / (1 - rho)
    norms = np.linalg.norm(jp, axis=0)
    norms = np.where(norms > 0, norms, 1e-300)
    jn = jp / norms
    _, rq, piv = scipy.linalg.qr(jn, mode="economic", pivoting=True)
    d = np.abs(np.diag(rq))
    cond_std = math.sqrt(s2) / (d * norms[piv])  # factor std given the columns before it
    sep = [keys[piv[k]] for k in range(p) if 1.96 * cond_std[k] < max_rel_ci]
    held = {keys[piv[k]]: f"not separable: +-{min(196 * cond_std[k], 9999):.0f} % at 95 % given the others" for k in range(p)
            if keys[piv[k]] not in sep}
    # cov rows/columns follow ``keys`` (the caller's order), not the pivot order of ``sep``
    idx = sorted(keys.index(k) for k in sep)
    cov_keys = [keys[i] for i in idx]
    cov = np.zeros((0, 0))
    if idx:
        a = jp[:, idx]
        cov = s2 * np.linalg.pinv(a.T @ a)
    aliases: dict[str, list[tuple[str, float]]] = {}
    if idx:
        for k in held:
            coef, *_ = np.linalg.lstsq(jp[:, idx], jp[:, keys.index(k)], rcond=None)
            aliases[k] = sorted(((cov_keys[j], float(c)) for j, c in enumerate(coef) if abs(c) > 0.1), key=lambda t: -abs(t[1]))
    return {"separable": sep, "held": held, "cov": cov, "cov_keys": cov_keys, "s2": s2, "rho": rho, "aliases": aliases}


def fit(base: ModelParams, recs: Sequence[Recording], keys: Sequence[str], seg_len: int = 50, skip_s: float = 3.0,
        dt: float = 0.004, max_rel_ci: float = 0.5, rounds: int = 3, max_nfev: int = 40,
        progress: Callable[[str, int, int], None] | None = None) -> FitResult:
    """Fit ``keys`` of ``base`` to ``recs``; non-separable keys held at prior (see the module docstring)."""
    w0 = time.perf_counter()
    check_keys(keys)
    keys = list(keys)
    segs = cut(recs, seg_len, skip_s)
    prior = {k: value_of(base, k) for k in keys}
    values = dict(prior)
    loc = np.zeros((segs.count, N_LOCAL))
    fitted: list[str] = []
    held: dict[str, str] = {}
    info: dict = {}
    history: list[dict] = []
    iters = 0
    tick = progress or (lambda stage, i, n: None)
    for rnd in range(rounds):
        # identifiability of every candidate at the current estimate (held ones at prior)
        allp = Problem(base, segs, keys, dt=dt)
        xg = np.array([values[k] / prior[k] for k in keys])
        loc = fit_local(allp, xg, loc, iters=2 if rnd == 0 else 1)
        tick("identifiability", rnd, rounds)
        r0, jg, jl = allp.jacobian_parts(np.concatenate([xg, loc.ravel()]))
        info = identifiability(r0, jg, jl, keys, len(fitted), max_rel_ci)
        new = info["separable"]
        history.append({"round": rnd, "separable": list(new), "held": dict(info["held"]), "cost": 0.5 * float(r0.ravel() @ r0.ravel())})
        if rnd > 0 and set(new) == set(fitted):
            break
        fitted, held = list(new), dict(info["held"])
        for k in held:
            values[k] = prior[k]
        prob = Problem(base, segs, fitted, fixed={k: prior[k] for k in held}, dt=dt)
        x0 = np.concatenate([np.array([values[k] / prior[k] for k in fitted]), loc.ravel()])
        lb = np.concatenate([[BY_KEY[k].lo for k in fitted], np.full(loc.size, -np.inf)])
        ub = np.concatenate([[BY_KEY[k].hi for k in fitted], np.full(loc.size, np.inf)])
        x0 = np.clip(x0, lb + 1e-9, ub - 1e-9)

        def jac(x: np.ndarray, prob: Problem = prob, rnd: int = rnd) -> scipy.sparse.csr_matrix:
            tick(f"fit round {rnd + 1}", prob.nfev, max_nfev)
            return prob.jacobian(x)

        sol = scipy.optimize.least_squares(prob.residuals, x0, jac=jac, bounds=(lb, ub), method="trf", tr_solver="lsmr",
                                           x_scale=np.concatenate([np.full(len(fitted), 0.05), np.full(loc.size, 0.01)]),
                                           max_nfev=max_nfev, xtol=1e-8, ftol=1e-8)
        iters += int(sol.nfev)
        g, loc = prob.split(sol.x)
        loc = loc.copy()
        for i, k in enumerate(fitted):
            values[k] = float(g[i] * prior[k])
    # final covariance of the fitted set at the solution
    prob = Problem(base, segs, fitted, fixed={k: prior[k] for k in held}, dt=dt)
    x = np.concatenate([np.array([values[k] / prior[k] for k in fitted]), loc.ravel()])
    r0, jg, jl = prob.jacobian_parts(x)
    fin = identifiability(r0, jg, jl, fitted, len(fitted), max_rel_ci=math.inf)
    # covariance in ``fitted`` order (FitResult.corr, report); a key without a finite precision: inf / nan
    pos = {k: i for i, k in enumerate(fin["cov_keys"])}
    cov = np.full((len(fitted), len(fitted)), np.nan)
    for i, a in enumerate(fitted):
        for j, b in enumerate(fitted):
            if a in pos and b in pos:
                cov[i, j] = fin["cov"][pos[a], pos[b]]
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0)) if cov.size else np.zeros(0)
    corr = cov / np.outer(sd, sd) if cov.size else cov
    ci = {k: float(1.96 * sd[i] * abs(prior[k])) if k in pos else math.inf for i, k in enumerate(fitted)}
    rr = r0.reshape(-1, 6)
    return FitResult(keys, fitted, held, prior, values, ci, corr, info.get("aliases", {}), 0.5 * float(r0.ravel() @ r0.ravel()),
                     float(np.degrees(np.sqrt(np.mean((rr[:, :3] / prob.wa) ** 2)))), float(np.sqrt(np.mean((rr[:, 3:] / prob.wr) ** 2))),
                     iters, time.perf_counter() - w0, history)
