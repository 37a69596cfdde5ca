"""Gimbal joint aiding of the eskf (issue 23, ``estimator.joint_aiding``, off by default), pure Python.

The gimbal's pitch and roll pots give the board's tilt independently of the rotor's vibration: the
rig's up axis in board axes, ``u_J = (R_gimbal(joints) R_mount)^T e_z`` (heli_msgs_py.joints; the
joints' yaw is not used, so the update does not depend on the estimator's heading reference). A
measurement update on the attitude error ``dtheta`` of :class:`heli_estimator.eskf.ESKF`
(``q_true = q Exp(dtheta)``): predicted ``u = R(q)^T up_ref``, ``u(dtheta) = u + [u]x dtheta``,
innovation ``u_J - u``, H = ``[u]x`` on the attitude rows, noise ``std`` (rad) per axis. A sample
whose chi-square exceeds ``chi2_gate`` (3 dof) is rejected and counted (a wiper spike the joint
reader let through). The owner hands the measurement in before the sample's step
(``estimator.joint_up = up``); without one nothing here runs and the filter is the unaided one.

With the yaw pot too (all three joints), the owner also hands in the board's rotation
``estimator.joint_rot = R_gimbal(joints) R_mount`` (:func:`board_from_joints`) and a heading update
follows the tilt one: the board rotation in the filter's frame ``R_m = R_0^T R_gimbal R_mount``
(``R_0`` the joints' board rotation over the alignment window's first samples: the rig frame is the
board there; with ``eskf.level_reference`` ``R_0 = Rz(yaw_0)``, the frame's heading), the error
``dtheta_m = Log(R(q)^T R_m)`` and its part about the vertical, ``z = u . dtheta_m``, one row
``H = u^T`` on the attitude, noise ``YAW_STD``, gate ``YAW_CHI2_GATE`` (1 dof). The estimator's own
heading comes from the magnetometer, whose residual calibration and the plant's field bias it
(0.27 deg mean in the main job, issue 23); the yaw pot reads the bearing. In the ``enu`` frame the
base's heading is not known to the filter: tilt only. Without the yaw pot (``joint_rot`` None): tilt only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from heli_msgs_py.joints import DEFAULT_CHAIN, board_matrix

TILT_STD = 0.003  # rad per axis: a pot's resolution (0.085 deg RMS) + its calibration (<= 0.07 deg), rounded up
CHI2_GATE = 16.3  # 3 dof, p = 0.001
YAW_STD = 0.004  # rad: the yaw pot's resolution (0.085 deg RMS) + its calibration (<= 0.15 deg vs the magnetometer), rounded up
YAW_CHI2_GATE = 10.8  # 1 dof, p = 0.001


def up_from_joints(angles: Mapping[str, float], chain: Sequence[str] = DEFAULT_CHAIN,
                   mount: np.ndarray | None = None) -> tuple[float, float, float] | None:
    """The rig's up axis in board axes from the joint angles (rad, gimbal_* keys); None without pitch and roll."""
    if "gimbal_pitch" not in angles or "gimbal_roll" not in angles:
        return None
    a = {k: v for k, v in angles.items() if k != "gimbal_yaw"}
    r = board_matrix(a, chain, mount)
    return float(r[2, 0]), float(r[2, 1]), float(r[2, 2])


def board_from_joints(angles: Mapping[str, float], chain: Sequence[str] = DEFAULT_CHAIN,
                      mount: np.ndarray | None = None) -> np.ndarray | None:
    """The board's rotation in the gimbal's base frame from all three joints (rad); None without one of them."""
    if any(n not in angles for n in ("gimbal_yaw", "gimbal_pitch", "gimbal_roll")):
        return None
    return board_matrix(angles, chain, mount)


def _quat_matrix(q) -> np.ndarray:
    """Rotation matrix (body -> frame) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _log(e: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix (angles below pi)."""
    v = 0.5 * np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])  # sin(th) axis
    sn = float(np.linalg.norm(v))
    th = math.atan2(sn, 0.5 * (float(np.trace(e)) - 1.0))
    return v if sn < 1e-9 else v * (th / sn)


def yaw_update(f, r_meas: np.ndarray, std: float = YAW_STD, chi2_gate: float = YAW_CHI2_GATE) -> tuple[str, float]:
    """One heading update of the ESKF ``f`` from the measured board rotation ``r_meas`` in the filter's
    frame; returns ('ok' | 'rejected', chi-square)."""
    u = np.array(f.up_body())
    e = _quat_matrix(f.q).T @ np.asarray(r_meas, dtype=float)  # R(q)^T R_m = Exp(dtheta_m)
    nu = float(u @ _log(e))
    P = f.P
    hp = u @ P[0:3, :]  # H P, H = [u^T 0 ...]
    s = float(hp[0:3] @ u) + std * std
    chi2 = nu * nu / s
    if 0.0 < chi2_gate < chi2:
        return "rejected", chi2
    k = hp / s  # K^T
    P -= np.outer(k, hp)
    P += P.T
    P *= 0.5
    f._inject((k * nu).tolist())
    return "ok", chi2


def tilt_update(f, up_meas: Sequence[float], std: float = TILT_STD, chi2_gate: float = CHI2_GATE) -> tuple[str, float]:
    """One tilt measurement update of the ESKF ``f``; returns ('ok' | 'rejected', chi-square)."""
    u = np.array(f.up_body())
    n = f.n
    h = np.zeros((3, n))
    h[0, 1], h[0, 2] = -u[2], u[1]
    h[1, 0], h[1, 2] = u[2], -u[0]
    h[2, 0], h[2, 1] = -u[1], u[0]
    nu = np.asarray(up_meas, dtype=float) - u
    P = f.P
    hp = h @ P
    s = hp @ h.T + np.eye(3) * std * std
    x = np.linalg.solve(s, hp)  # S^-1 H P = K^T
    chi2 = float(nu @ np.linalg.solve(s, nu))
    if 0.0 < chi2_gate < chi2:
        return "rejected", chi2
    dx = (x.T @ nu).tolist()
    P -= x.T @ hp
    P += P.T
    P *= 0.5
    f._inject(dx)
    return "ok", chi2


ALIGN_SAMPLES = 25  # the alignment window's first samples whose joint vertical defines the rig frame's up


def capture(est, n: int) -> None:
    """An alignment sample with a joint measurement: sum the window's first ALIGN_SAMPLES joint up vectors
    (the rig frame is the board at the window's static start, q = identity there)."""
    if n == 1 or not est.joint_window:
        est.joint_window = (np.zeros(3), 0)
        est.joint_rot_window = (np.zeros((3, 3)), 0)
    acc, k = est.joint_window
    if k < ALIGN_SAMPLES:
        est.joint_window = (acc + np.asarray(est.joint_up, dtype=float), k + 1)
        if est.joint_rot is not None:  # the yaw pot: the window's board rotation too (all samples or none used)
            ar, kr = est.joint_rot_window
            est.joint_rot_window = (ar + np.asarray(est.joint_rot, dtype=float), kr + 1)
    est.joint_up = None
    est.joint_rot = None


def _mean_rotation(acc: np.ndarray) -> np.ndarray:
    """The rotation nearest a sum of rotations (SVD)."""
    u, _, vt = np.linalg.svd(acc)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def yaw_reference(est) -> np.ndarray | None:
    """R_0 of the filter's frame in the gimbal's base frame (None: no yaw aiding, see the module doc)."""
    if est.common.reference_frame != "rig":
        return None
    acc, kr = est.joint_rot_window or (None, 0)
    if kr == 0 or kr != est.joint_window[1]:
        return None
    r0 = _mean_rotation(acc)
    if getattr(est.config, "level_reference", False):  # the frame: z along gravity, x = the board's initial heading
        yaw0 = math.atan2(r0[1, 0], r0[0, 0])
        c, s = math.cos(yaw0), math.sin(yaw0)
        r0 = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return r0


def _frame_in_base(f, rot: np.ndarray, level: bool) -> np.ndarray:
    """R_0 from one sample (no joints in the alignment window): the board in the base times the estimate's
    board in the frame, transposed (level frame: its heading only)."""
    r0 = rot @ _quat_matrix(f.q).T
    if not level:
        return _mean_rotation(r0)
    yaw0 = math.atan2(r0[1, 0], r0[0, 0])
    c, s = math.cos(yaw0), math.sin(yaw0)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def set_up_reference(f, up_ref: Sequence[float]) -> None:
    """The filter's reference vertical (and the heading axes e1, e2 orthogonal to it) from the joints
    instead of the alignment window's accelerometer mean, whose calibration and vibration bias tilts
    the rig frame (issue 27)."""
    up = np.asarray(up_ref, dtype=float)
    up /= np.linalg.norm(up)
    m = np.asarray(f.m_ref, dtype=float)
    h = m - (m @ up) * up
    f.up = tuple(up.tolist())
    f.e1 = tuple((h / np.linalg.norm(h)).tolist())
    f.e2 = tuple(np.cross(up, f.e1).tolist())


def level_tilt_from_joints(f, up_ref: Sequence[float]) -> None:
    """``eskf.level_reference``: the filter's initial tilt is the window's accelerometer mean; make it the
    joints' (rotate the estimate so that its vertical in board axes is ``up_ref``), and the reference field
    with it. Else a tilt difference beyond the gate (a board mounting the accelerometer sees and the joints'
    ``joints.mount_rpy`` corrects: 2.9 deg in the node test) rejects every tilt update for good."""
    u = np.asarray(f.up_body(), dtype=float)
    uj = np.asarray(up_ref, dtype=float)
    uj = uj / np.linalg.norm(uj)
    c = np.cross(uj, u)  # body-frame rotation delta with Exp(-delta) u = uj
    sn = float(np.linalg.norm(c))
    if sn < 1e-12:
        return
    delta = c * (math.atan2(sn, float(u @ uj)) / sn)
    m_body = np.asarray(_quat_matrix(f.q).T @ np.asarray(f.m_ref, dtype=float))  # the window's field in board axes
    dx = [0.0] * f.n
    dx[0:3] = delta.tolist()
    f._inject(dx)
    f.m_ref = tuple((_quat_matrix(f.q) @ m_body).tolist())
    set_up_reference(f, f.up)  # e1, e2 from the new reference field


def apply(est, up_meas: Sequence[float]) -> None:
    """The update on an EskfEstimator's filter, counted in its counters (joint_aided / joint_rejected).
    In the rig frame the first measurement after an alignment sets the filter's reference vertical; with
    ``eskf.level_reference`` (the frame's vertical gravity's, as the joints') the filter's initial tilt instead."""
    if est.joint_ref_filter is not est.eskf:
        est.joint_ref_filter = est.eskf
        level = getattr(est.config, "level_reference", False)
        f = est.eskf
        if est.common.reference_frame == "rig" and level:
            level_tilt_from_joints(f, up_meas)  # this sample's joints: the estimate's time
        elif est.common.reference_frame == "rig" and est.joint_window and est.joint_window[1] > 0:
            set_up_reference(f, est.joint_window[0])
        elif est.common.reference_frame == "rig":  # no joints in the window (they came later): the frame's
            set_up_reference(f, (_quat_matrix(f.q) @ np.asarray(up_meas, dtype=float)).tolist())  # vertical from this sample's
        est.joint_rot_ref = yaw_reference(est) if est.joint_window else None
        if est.joint_rot_ref is None and est.joint_rot is not None and est.common.reference_frame == "rig":
            est.joint_rot_ref = _frame_in_base(f, np.asarray(est.joint_rot, dtype=float), level)
    res, chi2 = tilt_update(est.eskf, up_meas, est.joint_std, est.joint_chi2)
    if res == "ok":
        est.counters["joint_aided"] += 1
    else:
        est._count("joint_rejected", f"joint tilt innovation chi2 {chi2:.1f} > {est.joint_chi2}")
    rot, r0 = est.joint_rot, est.joint_rot_ref
    est.joint_rot = None
    if rot is None or r0 is None:
        return
    res, chi2 = yaw_update(est.eskf, r0.T @ rot, est.joint_yaw_std, est.joint_yaw_chi2)
    if res == "ok":
        est.counters["joint_yaw_aided"] += 1
    else:
        est._count("joint_yaw_rejected", f"joint heading innovation chi2 {chi2:.1f} > {est.joint_yaw_chi2}")
