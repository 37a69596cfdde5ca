"""Twin prediction of a whole run (the held-out metric); no ROS.

Definition (report.md, README): the run's recorded commands drive the model from the measured
state (estimator attitude, gyro rates, and the flapping
state from the recorded commands and rates of the 1.5 s before), re-initialised only every ``reinit_s``
(10 s) s. The rig is unstable open loop (CG above the pivot), so a pure open-loop replay of
10 s diverges for any model, the true one included; a weak stabilising *output injection*,
the same fixed gains for every model (:data:`INJECTION`), adds to the recorded command

    u_lat += kp_roll e_roll + kd_roll (p_meas - p_pred),  u_lon likewise for pitch,
    u_ped -= kp_yaw e_yaw + kd_yaw (r_meas - r_pred)      (thesis z-down axes; U_ped > 0 yaws -z; 0 here)

with e the rotation vector from the predicted to the measured attitude (body axes). Measured =
what the rig has (the estimator's attitude and the gyro), so it works on hardware bags. The gains
are far below the rig's own PIDs (roll Kp 50): just enough to hold the unstable roll/pitch modes,
so a wrong model drifts by degrees between re-initialisations while the true one follows within
the estimator's error.

The estimator's attitude carries a slowly varying bias (under rotor vibration 0.3-1.3 deg, the
accelerometer's): the weak injection would hold any model, the true one too, degrees off that
biased target (gravity-unstable). So each window has a nuisance roll/pitch offset of the
measurement, q_corr = q_meas (x) exp(-offset), estimated for each model by Gauss-Newton on that
window's own replay (residual: predicted vs corrected roll/pitch at every sample, plus a weak
prior OFFSET_SD), bounded to |offset| <= OFFSET_MAX per axis (the largest window bias seen on the
simulated board, 1.3 deg: a wrong model cannot buy a new trim with it), and removed from the
measurement before the start state, the injection and the score.
The score is the RMS over the run (after ``skip_s``) of (predicted - reference) per Euler angle,
reference = ground truth when recorded, else the offset-corrected estimator attitude.
"""

from __future__ import annotations

import numpy as np

from heli_model_sim.model_params import ModelParams
from heli_msgs_py import actuator_limits
from heli_msgs_py import quaternion as quat
from heli_msgs_py.quaternion import to_euler_zyx
from heli_sysid.batch_model import BatchModel
from heli_sysid.fit import FLIP, FLIPV, attitude_error
from heli_sysid.recording import Recording

# output-injection gains (z-down body axes): kp unit/rad, kd unit/(rad/s) for U_lat (roll),
# U_lon (pitch); N/rad, N/(rad/s) for U_ped (yaw). Fixed constants: the same for every model. Chosen on the
# TRUE models of bench_sysid.py truths 0-2 with rotor vibration (and the window offsets): the weakest
# multiple (0.5, 0.7, 0.8, 1.0) of the earlier (1.0, 1.2) / (0.17, 0.27) at which every true model's replay
# stays < 1 deg (0.7 let truth 1 diverge in a window: 1.24 deg); yaw needs none (friction-damped). Not re-tuned.
INJECTION = {"kp": (0.8, 0.96, 0.0), "kd": (0.136, 0.216, 0.0)}
REINIT_S = 10.0
# per-window nuisance offset of the measured roll/pitch (the estimator's slowly varying bias): prior 1 sigma
# OFFSET_SD against a per-sample residual scale RESIDUAL_SD (rad), Gauss-Newton iterations, FD step, step clip.
OFFSET_SD = np.radians(1.0)
RESIDUAL_SD = np.radians(0.3)
OFFSET_ITERATIONS = 3
OFFSET_STEP = 1e-3
OFFSET_MAX = np.radians(1.5)


def flapping_from_history(bm: BatchModel, rec: Recording, k0: np.ndarray, history_s: float = 1.5, ts: float = 0.02,
                          sub: int = 10) -> np.ndarray:
    """(4, B) flapping state [b1c, b1s, c, d] at samples ``k0``: the flapping equations (erratum 7, each
    model's own gains and time constants) integrated from rest over the ``history_s`` before each start,
    driven by the recorded commands and the gyro rates (z-down); 1.5 s = 5 flybar time constants."""
    c = bm.c
    n = round(history_s / ts)
    h = ts / sub
    x = np.zeros((4, k0.size))
    for j in range(-n, 0):
        k = k0 + j
        ok = k >= 0
        kc = np.maximum(k, 0)
        u = rec.u[kc].T
        u_lat = np.clip(u[1], -bm.lat_max, bm.lat_max)
        u_lon = np.clip(u[2], -bm.lon_max, bm.lon_max)
        wp, wq = rec.gyro[kc, 0], -rec.gyro[kc, 1]  # FLU -> z-down p, q
        for _ in range(sub):
            b1c, b1s, fc, fd = x
            d = np.stack([-wq + (c["a_lon"] * u_lon + c["a_c"] * fc - b1c) / c["tau_f"],
                          -wp + (c["b_lat"] * u_lat + c["b_d"] * fd - b1s) / c["tau_f"],
                          -wq + (c["c_lon"] * u_lon - fc) / c["tau_s"],
                          -wp + (c["d_lat"] * u_lat - fd) / c["tau_s"]])
            x = np.where(ok, x + h * d, x)
    return x


def _run(rec: Recording, bm: BatchModel, k0: np.ndarray, h: int, flap: np.ndarray, offset: np.ndarray,
         inj: dict[str, tuple[float, float, float]], ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One batched replay: column b starts at sample ``k0[b]`` from the measurement corrected by ``offset[b]``
    (rotation vector, rad, z-down body axes: q_corr = q_meas (x) exp(-offset)). Returns the predicted and the
    corrected measured z-down quaternions (h, B, 4), the predicted z-down rates (h, B, 3), sample indices (h, B)
    (-1 past the run's end)."""
    kp, kd = np.array(inj["kp"])[:, None], np.array(inj["kd"])[:, None]
    ki = np.array(inj.get("ki", (0.0, 0.0, 0.0)))[:, None]
    sign = np.array([1.0, 1.0, -1.0])[:, None]
    lim = actuator_limits.load()
    lo, hi = np.array(lim.lo)[:, None], np.array(lim.hi)[:, None]
    n = len(rec)
    qm = rec.attitude * FLIP  # measured, z-down
    wm = rec.gyro * FLIPV
    corr_q = quat.from_rotvec(-offset)  # (B, 4)
    s = np.concatenate([quat.multiply(qm[k0], corr_q).T, wm[k0].T, flap])
    qs, qcs, ws, idx = [], [], [], []
    acc = np.zeros((3, k0.size))  # integral of the attitude error (rad s)
    for j in range(h):
        k = k0 + j
        ok = k < n
        kc = np.minimum(k, n - 1)
        qc = quat.multiply(qm[kc], corr_q)
        qs.append(s[:4].T.copy())
        qcs.append(qc)
        ws.append(s[4:7].T.copy())
        idx.append(np.where(ok, kc, -1))
        if j == h - 1 or not ok.any():
            break
        e = attitude_error(s[:4].T, qc).T  # (3, B) predicted -> corrected measured
        ew = wm[kc].T - s[4:7]
        acc += e * ts
        u = rec.u[kc].T.copy()
        u[1:4] += sign * (kp * e + kd * ew + ki * acc)
        s = bm.step(s, np.clip(u, lo, hi), ts)
    return np.array(qs), np.array(qcs), np.array(ws), np.array(idx)


def _offset_residual(q: np.ndarray, qc: np.ndarray, idx: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """(B, M) residual of the offset estimate per window: roll/pitch (body x, y) of predicted vs corrected
    measured attitude at every sample of the window (rad), then the offsets' prior (OFFSET_SD)."""
    e = attitude_error(qc, q)[..., :2] * (idx >= 0)[..., None]  # (h, B, 2)
    n = np.maximum((idx >= 0).sum(axis=0), 1)[:, None]
    prior = offset[:, :2] * np.sqrt(n) * (RESIDUAL_SD / OFFSET_SD)
    return np.concatenate([np.moveaxis(e, 1, 0).reshape(e.shape[1], -1), prior], axis=1)


def _bounded_step(jac: np.ndarray, r: np.ndarray, x: np.ndarray, bound: float) -> np.ndarray:
    """Gauss-Newton update of ``x`` (2,) for residual ``r`` + ``jac`` dx, within |x_i| <= ``bound``: an axis
    that leaves the box is held at its bound and the other re-solved (exact for two parameters)."""
    d, *_ = np.linalg.lstsq(jac, -r, rcond=None)
    y = x + d
    out = np.abs(y) > bound
    if out.any() and not out.all():
        i, j = (0, 1) if out[0] else (1, 0)
        y[i] = np.clip(y[i], -bound, bound)
        y[j] = x[j] + float(jac[:, j] @ (-r - jac[:, i] * (y[i] - x[i]))) / max(float(jac[:, j] @ jac[:, j]), 1e-300)
    return np.clip(y, -bound, bound)


def replay(rec: Recording, p: ModelParams, reinit_s: float = REINIT_S, skip_s: float = 3.0, ts: float = 0.02, dt: float = 0.004,
           injection: dict[str, tuple[float, float, float]] | None = None, offsets: bool = True,
           iterations: int = OFFSET_ITERATIONS, offset_max: float = OFFSET_MAX) -> tuple[np.ndarray, ...]:
    """(sample indices (N,), predicted FLU quaternions (N, 4), predicted FLU rates (N, 3), window start flags (N,),
    per-window roll/pitch offsets of the measurement (W, 2) rad, z-down body axes).

    With ``offsets`` each window's offset is estimated for this model by Gauss-Newton (``iterations``, forward
    differences, all windows and perturbations in one batch) on :func:`_offset_residual`; without, zero."""
    inj = INJECTION if injection is None else injection
    h = max(round(reinit_s / ts), 1)
    first = int(np.searchsorted(rec.t, rec.t[0] + skip_s - 1e-9))
    k0 = np.arange(first, len(rec) - 1, h)
    b = k0.size
    flap = flapping_from_history(BatchModel(p, {}, b, dt), rec, k0)
    off = np.zeros((b, 3))
    if offsets:
        bm3 = BatchModel(p, {}, 3 * b, dt)
        eye = np.zeros((3, 1, 3))
        eye[1, 0, 0] = eye[2, 0, 1] = OFFSET_STEP
        for _ in range(iterations):
            o3 = (off[None] + eye).reshape(-1, 3)
            q, qc, _, idx = _run(rec, bm3, np.tile(k0, 3), h, np.tile(flap, 3), o3, inj, ts)
            r = _offset_residual(q, qc, idx, o3).reshape(3, b, -1)
            jac = np.stack([(r[1] - r[0]), (r[2] - r[0])], axis=-1) / OFFSET_STEP  # (B, M, 2)
            for i in range(b):
                off[i, :2] = _bounded_step(jac[i], r[0, i], off[i, :2], offset_max)
    q, _, w, idx = _run(rec, BatchModel(p, {}, b, dt), k0, h, flap, off, inj, ts)
    idx_a = idx.T.ravel()  # window-major
    q = np.moveaxis(q, 1, 0).reshape(-1, 4)
    w = np.moveaxis(w, 1, 0).reshape(-1, 3)
    start = np.zeros((b, idx.shape[0]), bool)
    start[:, 0] = True
    keep = idx_a >= 0
    return idx_a[keep], q[keep] * FLIP, w[keep] * FLIPV, start.ravel()[keep], off[:, :2]


def corrected_attitude(rec: Recording, idx: np.ndarray, start: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """(N, 4) FLU measured attitude at ``idx`` corrected by each window's offset (as the replay saw it)."""
    win = np.cumsum(start) - 1
    o = np.zeros((idx.size, 3))
    o[:, :2] = offset[win]
    return quat.multiply(rec.attitude[idx] * FLIP, quat.from_rotvec(-o)) * FLIP


def rms_deg(rec: Recording, p: ModelParams, reinit_s: float = REINIT_S, skip_s: float = 3.0, offsets: bool = True) -> np.ndarray:
    """(3,) RMS prediction error roll/pitch/yaw (deg) of :func:`replay`, vs ground truth if present, else the
    estimator's attitude corrected by the window offsets."""
    idx, qp, _, start, off = replay(rec, p, reinit_s, skip_s, offsets=offsets)
    ref = rec.truth_q[idx] if rec.truth_q is not None else corrected_attitude(rec, idx, start, off)
    e = to_euler_zyx(qp, check=False) - to_euler_zyx(ref, check=False)
    e = np.angle(np.exp(1j * e))
    return np.degrees(np.sqrt(np.mean(e**2, axis=0)))
