"""Twin predictions of a run: open-loop from the measured state over windows of ``horizon`` s; no ROS.

The open loop is unstable, so a whole run cannot be replayed open loop; instead every window
starts from the measured attitude and gyro rates (flapping at rest) and is driven by the
recorded commands. The RMS of (prediction - reference) per Euler axis over all windows is the
twin's prediction error (reference: ground truth when recorded, else the estimator's attitude).
"""

from __future__ import annotations

import numpy as np

from heli_model_sim.model_params import ModelParams
from heli_msgs_py.quaternion import to_euler_zyx
from heli_sysid.batch_model import BatchModel
from heli_sysid.recording import Recording

FLIP = np.array([1.0, 1.0, -1.0, -1.0])


def windows(rec: Recording, p: ModelParams, horizon: float = 2.0, skip_s: float = 3.0, ts: float = 0.02, dt: float = 0.004
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (W, H+1), predicted FLU quaternions (W, H+1, 4), predicted FLU rates (W, H+1, 3))."""
    h = round(horizon / ts)
    k0 = np.arange(int(np.searchsorted(rec.t, rec.t[0] + skip_s - 1e-9)), len(rec) - h, h)
    b = k0.size
    bm = BatchModel(p, {}, b, dt)
    q = rec.attitude[k0] * FLIP
    w = rec.gyro[k0] * np.array([1.0, -1.0, -1.0])
    s = np.concatenate([q.T, w.T, np.zeros((4, b))])
    qs, ws = [s[:4].T.copy()], [s[4:7].T.copy()]
    for j in range(h):
        s = bm.step(s, rec.u[k0 + j].T, ts)
        qs.append(s[:4].T.copy())
        ws.append(s[4:7].T.copy())
    t = rec.t[k0[:, None] + np.arange(h + 1)[None]]
    return t, np.stack(qs, axis=1) * FLIP, np.stack(ws, axis=1) * np.array([1.0, -1.0, -1.0])


def rms_deg(rec: Recording, p: ModelParams, horizon: float = 2.0, skip_s: float = 3.0) -> np.ndarray:
    """(3,) RMS prediction error roll/pitch/yaw (deg) over the windows, vs truth if present else attitude."""
    t, qp, _ = windows(rec, p, horizon, skip_s)
    idx = np.round((t - rec.t[0]) / 0.02).astype(int)
    ref = rec.truth_q if rec.truth_q is not None else rec.attitude
    e = to_euler_zyx(qp.reshape(-1, 4), check=False) - to_euler_zyx(ref[idx.ravel()], check=False)
    e = np.angle(np.exp(1j * e))
    return np.degrees(np.sqrt(np.mean(e**2, axis=0)))
