"""The review's score of the estimator against the gimbal joint sensors (issue 23), no rclpy.

    vs = score(run, skip_s)        # None without joint_states or attitude in the bag
    lines = summary_lines(vs)      # markdown section of summary.md

The reference attitude of the board is ``R_gimbal(joints) @ R_mount`` (heli_msgs_py.joints; chain
and mount from the sensor source's /diagnostics ``joints.chain`` / ``joints.mount_rpy``). With all
three joints: the rotation angle between estimate and reference and the per-axis ZYX errors; without
the yaw sensor: the tilt only (angle between the up axes; roll and pitch errors), said so. The
sensors' own calibrated accuracy (``joints.<joint>.accuracy_deg``, -1 unknown) and the ADC's
resolution stand beside the score. Where ground truth was recorded too, the reference itself is
scored against it (the sensors' actual error in that run). With the estimator's joint aiding on
(``estimator.joint_aiding`` true in its /diagnostics) the reference is not independent: said so.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from heli_bringup import metrics as M
from heli_bringup.review_load import status_value
from heli_msgs_py import joints as J
from heli_msgs_py import topics as T
from heli_msgs_py.channels import AXES
from heli_msgs_py.pot_sim import NOMINAL_TRAVEL_RAD
from heli_msgs_py.quaternion import to_matrix
from heli_msgs_py.units import DEG_PER_RAD, wrap_angle

RESOLUTION_DEG = math.degrees(NOMINAL_TRAVEL_RAD) / (J.ADC_MAX + 1)  # one count of the nominal 300 deg pot


def _status(run: Any, key: str) -> str | None:
    return status_value(run, key)


def reference(run: Any) -> tuple[np.ndarray, np.ndarray, bool] | None:
    """(stamps ns, board attitude matrices (N, 3, 3), yaw present) from joint_states, or None."""
    js = run.series.get(T.absolute(T.JOINT_STATES))
    if not js or not len(js) or not {"gimbal_pitch", "gimbal_roll"} <= set(js.names):
        return None
    st, _, v = js.arrays()
    chain = J.parse_chain(_status(run, "joints.chain") or ",".join(J.DEFAULT_CHAIN))
    mount_txt = _status(run, "joints.mount_rpy")
    mount = J.rpy_matrix([float(x) for x in mount_txt.split(",")]) if mount_txt else None
    ang = {n: v[:, i] for i, n in enumerate(js.names)}
    return st, J.board_matrix(ang, chain, mount), "gimbal_yaw" in js.names


def _errors(r_est: np.ndarray, r_ref: np.ndarray, full: bool) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if full:
        d = np.einsum("nji,njk->nik", r_ref, r_est)  # R_ref^T R_est
        ang = np.arccos(np.clip((np.trace(d, axis1=1, axis2=2) - 1.0) * 0.5, -1.0, 1.0))
        out["angle"] = M.error_stats(ang * DEG_PER_RAD).as_dict()
    else:
        out["tilt"] = M.error_stats(J.tilt_error(r_est, r_ref) * DEG_PER_RAD).as_dict()
    e = wrap_angle(_rpy(r_est) - _rpy(r_ref)) * DEG_PER_RAD
    for k, axis in enumerate(AXES):
        if full or axis != "yaw":
            out[axis] = M.error_stats(e[:, k]).as_dict()
    return out


def _rpy(r: np.ndarray) -> np.ndarray:
    """ZYX [roll, pitch, yaw] of matrices (N, 3, 3) (roll, pitch from the third row: yaw-free)."""
    roll = np.arctan2(r[:, 2, 1], r[:, 2, 2])
    pitch = -np.arcsin(np.clip(r[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(r[:, 1, 0], r[:, 0, 0])
    return np.stack([roll, pitch, yaw], axis=1)


def score(run: Any, skip_s: float = 0.0) -> dict[str, Any] | None:
    """The module docstring's figures (deg), or None without joint_states / attitude."""
    ref = reference(run)
    att = run.series.get(T.absolute(T.ATTITUDE))
    if ref is None or not att or not len(att):
        return None
    rst, rr, full = ref
    ast, _, aq = att.arrays()
    t0 = rst.min() + int(skip_s * 1e9)
    ia, ib = M.match_stamps(ast, rst)
    ok = ast[ia] >= t0
    ia, ib = ia[ok], ib[ok]
    r_est = to_matrix(aq[ia] / np.linalg.norm(aq[ia], axis=1, keepdims=True))
    out: dict[str, Any] = {"mode": "attitude" if full else "tilt only (no yaw sensor)", "estimator": _errors(r_est, rr[ib], full)}
    acc = {}
    for n in J.JOINT_NAMES:
        v = _status(run, f"joints.{J.short(n)}.accuracy_deg")
        if v is not None:
            acc[J.short(n)] = float(v)
    out["sensor_accuracy_deg"] = acc  # -1: not known (an uncalibrated rig or the simulated nominal pots)
    out["sensor_resolution_deg"] = RESOLUTION_DEG
    aiding = (_status(run, "estimator.joint_aiding") or "").lower() in ("true", "1")
    out["independent"] = not aiding
    gt = run.series.get(T.absolute(T.GROUND_TRUTH))
    if gt and len(gt):
        gst, _, gq = gt.arrays()
        ja, jb = M.match_stamps(rst, gst)
        keep = rst[ja] >= t0
        r_gt = to_matrix(gq[jb[keep]] / np.linalg.norm(gq[jb[keep]], axis=1, keepdims=True))
        out["sensors_vs_truth"] = _errors(rr[ja[keep]], r_gt, full)
    return out


def note(vs: dict[str, Any] | None) -> str | None:
    """The review's note on the reference (not independent; tilt only), or None."""
    if not vs:
        return None
    parts = []
    if not vs["independent"]:
        parts.append("the estimator's joint aiding was on: the score vs gimbal sensors is not independent of them")
    if vs["mode"] != "attitude":
        parts.append("no yaw sensor: the estimator is scored vs gimbal sensors on tilt (roll, pitch) only")
    return "; ".join(parts) or None


def summary_lines(vs: dict[str, Any] | None) -> list[str]:
    """Markdown section of the score (empty without joint_states)."""
    if not vs:
        return []
    acc = ", ".join(f"{k} {'unknown' if v < 0 else f'{v:.3f} deg'}" for k, v in vs["sensor_accuracy_deg"].items()) or "not reported"
    L = ["", "## Estimator vs gimbal sensors (deg)", "",
         f"Reference: {T.absolute(T.JOINT_STATES)} through the kinematic chain and the board mounting ({vs['mode']}). "
         f"Sensors' calibrated accuracy: {acc}; ADC resolution {vs['sensor_resolution_deg']:.3f} deg/count."
         + ("" if vs["independent"] else " **Not independent: the estimator's joint aiding was on.**"), "",
         "| compared | quantity | RMS (deg) | max (deg) | n |", "|---|---|---|---|---|"]
    rows = [("estimator vs gimbal sensors", vs["estimator"])]
    if "sensors_vs_truth" in vs:
        rows.append(("gimbal sensors vs ground truth", vs["sensors_vs_truth"]))
    for name, d in rows:
        for q, st in d.items():
            L.append(f"| {name} | {q} | {st['rms']:.3f} | {st['max']:.3f} | {st['n']} |")
    return L
