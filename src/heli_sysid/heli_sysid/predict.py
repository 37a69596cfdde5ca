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
The score is the RMS over the run (after ``skip_s``) of (predicted - reference) per Euler angle,
reference = ground truth when recorded, else the estimator's attitude.
"""

from __future__ import annotations

import numpy as np

from heli_model_sim.model_params import ModelParams
from heli_msgs_py import actuator_limits
from heli_msgs_py.quaternion import to_euler_zyx
from heli_sysid.batch_model import BatchModel
from heli_sysid.fit import FLIP, FLIPV, attitude_error
from heli_sysid.recording import Recording

# output-injection gains (z-down body axes): kp unit/rad, kd unit/(rad/s) for U_lat (roll),
# U_lon (pitch); N/rad, N/(rad/s) for U_ped (yaw). Fixed constants: the same for every model.
# Chosen once, on truth seed 0 of bench_sysid.py, as the weakest gains at which the TRUE model's replay
# stays below ~0.7 deg (roll, pitch); yaw needs none (friction-damped, neutrally stable). Not re-tuned.
INJECTION = {"kp": (1.0, 1.2, 0.0), "kd": (0.17, 0.27, 0.0)}
REINIT_S = 10.0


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


def replay(rec: Recording, p: ModelParams, reinit_s: float = REINIT_S, skip_s: float = 3.0, ts: float = 0.02, dt: float = 0.004,
           injection: dict[str, tuple[float, float, float]] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sample indices (N,), predicted FLU quaternions (N, 4), predicted FLU rates (N, 3), window start flags (N,))."""
    inj = INJECTION if injection is None else injection
    kp, kd = np.array(inj["kp"])[:, None], np.array(inj["kd"])[:, None]
    ki = np.array(inj.get("ki", (0.0, 0.0, 0.0)))[:, None]
    sign = np.array([1.0, 1.0, -1.0])[:, None]
    lim = actuator_limits.load()
    lo, hi = np.array(lim.lo)[:, None], np.array(lim.hi)[:, None]
    h = max(round(reinit_s / ts), 1)
    first = int(np.searchsorted(rec.t, rec.t[0] + skip_s - 1e-9))
    k0 = np.arange(first, len(rec) - 1, h)
    b = k0.size
    bm = BatchModel(p, {}, b, dt)
    qm = rec.attitude * FLIP  # measured, z-down
    wm = rec.gyro * FLIPV
    s = np.concatenate([qm[k0].T, wm[k0].T, flapping_from_history(bm, rec, k0)])
    n = len(rec)
    qs, ws, idx = [], [], []
    acc = np.zeros((3, b))  # integral of the attitude error (rad s)
    for j in range(h):
        k = k0 + j
        ok = k < n
        kc = np.minimum(k, n - 1)
        qs.append(s[:4].T.copy())
        ws.append(s[4:7].T.copy())
        idx.append(np.where(ok, kc, -1))
        if j == h - 1 or not ok.any():
            break
        e = attitude_error(s[:4].T, qm[kc]).T  # (3, B) predicted -> measured
        ew = wm[kc].T - s[4:7]
        acc += e * ts
        corr = sign * (kp * e + kd * ew + ki * acc)
        u = rec.u[kc].T.copy()
        u[1:4] += corr
        s = bm.step(s, np.clip(u, lo, hi), ts)
    idx_a = np.array(idx).T.ravel()  # window-major
    q = np.stack(qs, axis=1).reshape(-1, 4)
    w = np.stack(ws, axis=1).reshape(-1, 3)
    start = np.zeros((b, len(idx)), bool)
    start[:, 0] = True
    keep = idx_a >= 0
    return idx_a[keep], q[keep] * FLIP, w[keep] * FLIPV, start.ravel()[keep]


def rms_deg(rec: Recording, p: ModelParams, reinit_s: float = REINIT_S, skip_s: float = 3.0) -> np.ndarray:
    """(3,) RMS prediction error roll/pitch/yaw (deg) of :func:`replay`, vs truth if present else the attitude."""
    idx, qp, _, _ = replay(rec, p, reinit_s, skip_s)
    ref = rec.truth_q if rec.truth_q is not None else rec.attitude
    e = to_euler_zyx(qp, check=False) - to_euler_zyx(ref[idx], check=False)
    e = np.angle(np.exp(1j * e))
    return np.degrees(np.sqrt(np.mean(e**2, axis=0)))
