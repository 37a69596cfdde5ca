"""The rig as a Foxglove 3D scene (pure: no rclpy, no messages, no foxglove import).

Frames (FLU, z up, REP-103), as the 3-DOF gimbal is built: the outer ring turns in yaw,
the middle one in pitch, the body in roll (ZYX Euler, thesis eq. 3.21):

    rig --Rz(psi)--> gimbal_yaw --Ry(theta)--> gimbal_pitch --Rx(phi)--> heli_body
    rig --R(q_truth)--> heli_truth        rig --R(q_ref)--> heli_reference

so ``Rz Ry Rx = R(q)`` of /heli/attitude (q maps body -> rig) and a point fixed in the
body appears in the rig frame at ``R(q) p`` (the body's x axis at ``R(q) x``). The
ghosts (ground truth in simulation, the reference) hang directly under ``rig``.

Messages are the JSON forms of ``foxglove.FrameTransforms`` and ``foxglove.SceneUpdate``
(plain dicts, ``json.dumps``-able), so the served bytes are exactly what the tests read.
Sizes in m; the rotor radius and hub positions come from the plant's model file.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from heli_msgs_py.quaternion import conjugate, from_euler_zyx, multiply, to_euler_zyx

RIG = "rig"
GIMBAL_YAW = "gimbal_yaw"
GIMBAL_PITCH = "gimbal_pitch"
BODY = "heli_body"
TRUTH = "heli_truth"
REFERENCE = "heli_reference"

FRAME_TRANSFORMS_SCHEMA = "foxglove.FrameTransforms"
SCENE_UPDATE_SCHEMA = "foxglove.SceneUpdate"
RPY_SCHEMA = "heli_rig.RollPitchYawDegrees"


@dataclass(frozen=True)
class RigGeometry:
    """Display sizes of the rig and helicopter, m, body FLU from the pivot."""

    rotor_radius: float = 0.30  # R, main rotor (model file main_rotor.radius)
    main_hub: tuple[float, float, float] = (0.03, 0.0, 0.20)  # pivot -> main hub
    tail_hub: tuple[float, float, float] = (-0.36, 0.0, 0.003)  # pivot -> tail rotor hub
    tail_rotor_radius: float = 0.06  # Belt CPX tail rotor ~120 mm diameter
    body_size: tuple[float, float, float] = (0.24, 0.08, 0.12)  # canopy + frame box
    ring_radius: float = 0.45  # gimbal rings (display only)
    post_height: float = 0.6  # stand below the pivot

    @classmethod
    def from_frd(cls, rotor_radius: float, main_hub_frd: Sequence[float], tail_hub_frd: Sequence[float]) -> RigGeometry:
        """From the model's values (body FRD, z down): y and z change sign into FLU."""
        def flu(v: Sequence[float]) -> tuple[float, float, float]:
            return (float(v[0]), -float(v[1]), -float(v[2]))

        return cls(rotor_radius=float(rotor_radius), main_hub=flu(main_hub_frd), tail_hub=flu(tail_hub_frd))


def stamp(ns: int) -> dict[str, int]:
    """foxglove Time (sec, nsec) of ``ns`` nanoseconds."""
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def _xyzw(q_wxyz: Sequence[float]) -> dict[str, float]:
    return {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]), "w": float(q_wxyz[0])}


def _vec(v: Sequence[float]) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _tf(stamp_ns: int, parent: str, child: str, q_wxyz: Sequence[float]) -> dict:
    return {"timestamp": stamp(stamp_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": _vec((0.0, 0.0, 0.0)), "rotation": _xyzw(q_wxyz)}


def gimbal_quaternions(q_wxyz: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three joint rotations (wxyz) of attitude q: Rz(psi), Ry(theta), Rx(phi) (ZYX).

    The roll joint is the remainder (Rz Ry)^-1 R(q), so the chain gives R(q) to rounding
    even at gimbal lock (where the Euler split itself is only defined up to yaw -+ roll)."""
    q = np.asarray(q_wxyz, dtype=float) / np.linalg.norm(q_wxyz)
    _roll, pitch, yaw = to_euler_zyx(q, check=False)
    qz, qy = from_euler_zyx(0.0, 0.0, yaw), from_euler_zyx(0.0, pitch, 0.0)
    return qz, qy, multiply(conjugate(multiply(qz, qy)), q)


def frame_transforms(stamp_ns: int, attitude: Sequence[float], truth: Sequence[float] | None = None,
                     reference_rpy: Sequence[float] | None = None) -> dict:
    """foxglove.FrameTransforms (JSON) for the estimate (through the gimbal joints) and ghosts.

    ``attitude`` and ``truth``: quaternions wxyz (body -> rig); ``reference_rpy``: roll,
    pitch, yaw (rad, FLU ZYX) of /heli/attitude_ref or the controller's profile.
    """
    qz, qy, qx = gimbal_quaternions(attitude)
    tfs = [_tf(stamp_ns, RIG, GIMBAL_YAW, qz), _tf(stamp_ns, GIMBAL_YAW, GIMBAL_PITCH, qy), _tf(stamp_ns, GIMBAL_PITCH, BODY, qx)]
    if truth is not None:
        t = np.asarray(truth, dtype=float)
        tfs.append(_tf(stamp_ns, RIG, TRUTH, t / np.linalg.norm(t)))
    if reference_rpy is not None:
        r = reference_rpy
        tfs.append(_tf(stamp_ns, RIG, REFERENCE, from_euler_zyx(r[0], r[1], r[2])))
    return {"transforms": tfs}


def compose(transforms: dict, child: str, root: str = RIG) -> np.ndarray:
    """Rotation (wxyz) of ``child`` in ``root`` from a FrameTransforms dict (walks the parents)."""
    by_child = {t["child_frame_id"]: t for t in transforms["transforms"]}
    q = np.array([1.0, 0.0, 0.0, 0.0])
    frame = child
    while frame != root:
        t = by_child[frame]
        r = t["rotation"]
        q = multiply(np.array([r["w"], r["x"], r["y"], r["z"]]), q)
        frame = t["parent_frame_id"]
    return q


# ----------------------------------------------------------------------------- entities

_IDENTITY = (1.0, 0.0, 0.0, 0.0)
_DISC = from_euler_zyx(0.0, math.pi / 2, 0.0)  # tail rotor disc: cylinder axis z -> body y


def _pose(p: Sequence[float], q_wxyz: Sequence[float] = _IDENTITY) -> dict:
    return {"position": _vec(p), "orientation": _xyzw(q_wxyz)}


def _rgba(r: float, g: float, b: float, a: float) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


def _cube(p: Sequence[float], size: Sequence[float], color: dict, q: Sequence[float] = _IDENTITY) -> dict:
    return {"pose": _pose(p, q), "size": _vec(size), "color": color}


def _cylinder(p: Sequence[float], diameter: float, height: float, color: dict, q: Sequence[float] = _IDENTITY) -> dict:
    return {"pose": _pose(p, q), "size": _vec((diameter, diameter, height)), "bottom_scale": 1.0, "top_scale": 1.0, "color": color}


def _ring(radius: float, axis: str, color: dict, n: int = 48) -> dict:
    """A circle of ``radius`` about ``axis`` ('x', 'y' or 'z') as a line loop."""
    pts = []
    for k in range(n + 1):
        a = 2.0 * math.pi * k / n
        c, s = radius * math.cos(a), radius * math.sin(a)
        pts.append(_vec({"x": (0.0, c, s), "y": (c, 0.0, s), "z": (c, s, 0.0)}[axis]))
    return {"type": 0, "pose": _pose((0.0, 0.0, 0.0)), "thickness": 0.01, "scale_invariant": False, "points": pts,
            "color": color, "colors": [], "indices": []}


def _entity(stamp_ns: int, frame: str, ident: str, cubes=(), cylinders=(), lines=(), arrows=()) -> dict:
    return {"timestamp": stamp(stamp_ns), "frame_id": frame, "id": ident, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": True, "metadata": [], "arrows": list(arrows), "cubes": list(cubes), "spheres": [],
            "cylinders": list(cylinders), "lines": list(lines), "triangles": [], "texts": [], "models": []}


def _helicopter(g: RigGeometry, stamp_ns: int, frame: str, ident: str, alpha: float, tint: tuple[float, float, float]) -> dict:
    """Body box, rotor disc at the main hub, tail boom to the tail hub, tail rotor disc, nose arrow."""
    r, gr, b = tint
    body = _rgba(r, gr, b, alpha)
    dark = _rgba(0.2 * r + 0.1, 0.2 * gr + 0.1, 0.2 * b + 0.1, alpha)
    disc = _rgba(r, gr, b, 0.35 * alpha)
    hx, hy, hz = g.main_hub
    tx, ty, tz = g.tail_hub
    boom_start = -0.5 * g.body_size[0]
    boom_len = max(boom_start - tx, 0.01)
    cubes = [_cube((0.0, 0.0, 0.0), g.body_size, body),
             _cube((boom_start - 0.5 * boom_len, 0.0, tz), (boom_len, 0.015, 0.015), dark),
             _cube((hx, hy, 0.5 * (hz + 0.5 * g.body_size[2])), (0.01, 0.01, max(hz - 0.5 * g.body_size[2], 0.01)), dark)]
    cylinders = [_cylinder((hx, hy, hz), 2.0 * g.rotor_radius, 0.004, disc),
                 _cylinder((tx, ty + 0.02, tz), 2.0 * g.tail_rotor_radius, 0.003, disc, _DISC)]
    arrows = [{"pose": _pose((0.5 * g.body_size[0], 0.0, 0.0)), "shaft_length": 0.12, "shaft_diameter": 0.01,
               "head_length": 0.04, "head_diameter": 0.025, "color": _rgba(1.0, 0.3, 0.1, alpha)}]
    return _entity(stamp_ns, frame, ident, cubes=cubes, cylinders=cylinders, arrows=arrows)


def scene_update(g: RigGeometry, stamp_ns: int, truth: bool, reference: bool) -> dict:
    """foxglove.SceneUpdate (JSON): the gimbal stand and rings, the helicopter (estimate,
    solid) and its ghosts (ground truth green, reference blue, translucent). Entities are
    frame-locked: they follow the transforms of :func:`frame_transforms`."""
    grey = _rgba(0.6, 0.6, 0.65, 1.0)
    stand = _entity(stamp_ns, RIG, "gimbal_stand",
                    cubes=[_cube((0.0, 0.0, -g.post_height - 0.01), (0.5, 0.5, 0.02), grey),
                           _cube((0.0, 0.0, -0.5 * g.post_height - 0.03), (0.03, 0.03, g.post_height - 0.06), grey)],
                    lines=[_ring(0.15, "z", _rgba(0.5, 0.5, 0.5, 1.0))])
    yaw_ring = _entity(stamp_ns, GIMBAL_YAW, "gimbal_yaw_ring", lines=[_ring(g.ring_radius, "x", _rgba(0.9, 0.7, 0.2, 1.0))])
    pitch_ring = _entity(stamp_ns, GIMBAL_PITCH, "gimbal_pitch_ring",
                         lines=[_ring(0.9 * g.ring_radius, "y", _rgba(0.3, 0.8, 0.9, 1.0))])
    entities = [stand, yaw_ring, pitch_ring, _helicopter(g, stamp_ns, BODY, "helicopter", 1.0, (0.85, 0.15, 0.15))]
    if truth:
        entities.append(_helicopter(g, stamp_ns, TRUTH, "ground_truth_ghost", 0.3, (0.2, 0.9, 0.3)))
    if reference:
        entities.append(_helicopter(g, stamp_ns, REFERENCE, "reference_ghost", 0.25, (0.3, 0.4, 1.0)))
    return {"deletions": [], "entities": entities}


def json_schema(title: str) -> dict:
    """A minimal JSON schema naming a foxglove schema (the app picks panels by the title)."""
    return {"title": title, "type": "object"}


# ----------------------------------------------------------------------------- angle plots


def reference_from_pid_state(names: Sequence[str], values: Sequence[float]) -> tuple[float, float, float] | None:
    """roll, pitch, yaw references (rad) from a pid_state message (``<axis>.reference``)."""
    try:
        return tuple(float(values[list(names).index(f"{a}.reference")]) for a in ("roll", "pitch", "yaw"))  # type: ignore[return-value]
    except (ValueError, IndexError):
        return None


def _deg(rpy: Sequence[float]) -> dict[str, float]:
    return {k: math.degrees(float(v)) for k, v in zip(("roll", "pitch", "yaw"), rpy, strict=True)}


def rpy_degrees(stamp_ns: int, attitude: Sequence[float], truth: Sequence[float] | None = None,
                reference_rpy: Sequence[float] | None = None) -> dict:
    """One sample for the roll/pitch/yaw plots (deg, FLU ZYX): estimate, truth, reference, and the
    estimate's error against the truth; ``header.stamp`` = the attitude's stamp."""
    est = to_euler_zyx(np.asarray(attitude, dtype=float) / np.linalg.norm(attitude), check=False)
    out: dict = {"header": {"stamp": stamp(stamp_ns)}, "estimate": _deg(est)}
    if truth is not None:
        tr = to_euler_zyx(np.asarray(truth, dtype=float) / np.linalg.norm(truth), check=False)
        out["truth"] = _deg(tr)
        err = (est - tr + math.pi) % (2.0 * math.pi) - math.pi
        out["estimate_error"] = _deg(err)
    if reference_rpy is not None:
        out["reference"] = _deg(reference_rpy)
    return out
