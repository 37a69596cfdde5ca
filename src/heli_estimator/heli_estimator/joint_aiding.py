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
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from heli_msgs_py.joints import DEFAULT_CHAIN, board_matrix

TILT_STD = 0.003  # rad per axis: a pot's resolution (0.085 deg RMS) + its calibration (<= 0.07 deg), rounded up
CHI2_GATE = 16.3  # 3 dof, p = 0.001


def up_from_joints(angles: Mapping[str, float], chain: Sequence[str] = DEFAULT_CHAIN,
                   mount: np.ndarray | None = None) -> tuple[float, float, float] | None:
    """The rig's up axis in board axes from the joint angles (rad, gimbal_* keys); None without pitch and roll."""
    if "gimbal_pitch" not in angles or "gimbal_roll" not in angles:
        return None
    a = {k: v for k, v in angles.items() if k != "gimbal_yaw"}
    r = board_matrix(a, chain, mount)
    return float(r[2, 0]), float(r[2, 1]), float(r[2, 2])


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
    acc, k = est.joint_window
    if k < ALIGN_SAMPLES:
        est.joint_window = (acc + np.asarray(est.joint_up, dtype=float), k + 1)
    est.joint_up = None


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


def apply(est, up_meas: Sequence[float]) -> None:
    """The update on an EskfEstimator's filter, counted in its counters (joint_aided / joint_rejected).
    In the rig frame the first measurement after an alignment sets the filter's reference vertical (not with
    ``eskf.level_reference``: the frame's vertical is then gravity's, as the joints')."""
    if est.joint_ref_filter is not est.eskf:
        est.joint_ref_filter = est.eskf
        level = getattr(est.config, "level_reference", False)  # (z along gravity already: the joints' frame)
        if est.common.reference_frame == "rig" and not level and est.joint_window and est.joint_window[1] > 0:
            set_up_reference(est.eskf, est.joint_window[0])
    res, chi2 = tilt_update(est.eskf, up_meas, est.joint_std, est.joint_chi2)
    if res == "ok":
        est.counters["joint_aided"] += 1
    else:
        est._count("joint_rejected", f"joint tilt innovation chi2 {chi2:.1f} > {est.joint_chi2}")
