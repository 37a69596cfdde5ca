"""The model parameters sysid may fit: ModelParams field, YAML key, physical bounds; no ROS.

Each candidate is fitted as a dimensionless factor x = value / prior (parameter scaling:
every column of the Jacobian in the same units), bounded by physics: the factor range keeps
the sign and stays within [LO, HI] x prior, and never past a hard physical limit.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from heli_model_sim.model_params import ModelParams, bounds


@dataclass(frozen=True)
class Candidate:
    """One fittable parameter: ``key`` (BatchModel column, e.g. 'cg.2'), YAML section/key/index."""

    key: str
    section: str
    yaml_key: str
    index: int | None
    unit: str
    what: str
    lo: float = 0.2  # factor bounds (x prior)
    hi: float = 5.0


CANDIDATES: tuple[Candidate, ...] = (
    Candidate("inertia_cg.0", "body", "inertia_cg", 0, "kg m^2", "Ixx about the CG (pivot inertia = this + m r^2 terms + rig)"),
    Candidate("inertia_cg.1", "body", "inertia_cg", 1, "kg m^2", "Iyy about the CG"),
    Candidate("inertia_cg.2", "body", "inertia_cg", 2, "kg m^2", "Izz about the CG"),
    Candidate("cg.0", "body", "cg", 0, "m", "CG x (forward of the pivot)"),
    Candidate("cg.2", "body", "cg", 2, "m", "CG z (down; negative = above the pivot)"),
    Candidate("coulomb.0", "friction", "coulomb", 0, "N m", "Coulomb friction, roll"),
    Candidate("coulomb.1", "friction", "coulomb", 1, "N m", "Coulomb friction, pitch"),
    Candidate("coulomb.2", "friction", "coulomb", 2, "N m", "Coulomb friction, yaw"),
    Candidate("viscous.0", "friction", "viscous", 0, "N m s/rad", "viscous friction, roll"),
    Candidate("viscous.1", "friction", "viscous", 1, "N m s/rad", "viscous friction, pitch"),
    Candidate("viscous.2", "friction", "viscous", 2, "N m s/rad", "viscous friction, yaw"),
    Candidate("tau_f", "flapping", "tau_f", None, "s", "main-rotor flapping time constant"),
    Candidate("tau_s", "flapping", "tau_s", None, "s", "flybar time constant"),
    Candidate("a_lon", "flapping", "A_lon", None, "rad/unit", "direct longitudinal cyclic gain"),
    Candidate("a_c", "flapping", "A_c", None, "rad/rad", "flybar -> rotor, longitudinal"),
    Candidate("b_lat", "flapping", "B_lat", None, "rad/unit", "direct lateral cyclic gain"),
    Candidate("b_d", "flapping", "B_d", None, "rad/rad", "flybar -> rotor, lateral"),
    Candidate("c_lon", "flapping", "C_lon", None, "rad/unit", "cyclic -> flybar, longitudinal"),
    Candidate("d_lat", "flapping", "D_lat", None, "rad/unit", "cyclic -> flybar, lateral"),
    Candidate("hub_stiffness", "main_rotor", "hub_stiffness", None, "N m/rad", "hub spring K_beta"),
    Candidate("lift_slope", "main_rotor", "lift_slope", None, "1/rad", "thrust coefficient (lift slope a of K = rho Omega R^2 a B c / 4)"),
    Candidate("drag_a", "main_rotor", "drag_a", None, "N m / N^1.5", "drag coefficient A_Q (eq. 3.26)"),
    Candidate("drag_b", "main_rotor", "drag_b", None, "N m", "profile drag torque B_Q (eq. 3.26)"),
    Candidate("spin_inertia", "main_rotor", "spin_inertia", None, "kg m^2", "rigidly spinning parts (gyroscopic momentum)"),
    Candidate("tail_hub.0", "tail_rotor", "hub", 0, "m", "tail lever x (pedal authority, N of U_ped -> yaw torque)"),
)
BY_KEY = {c.key: c for c in CANDIDATES}
# the default fitted set: every candidate but the tail lever (geometry, measured with a ruler:
# it fixes the absolute scale of the yaw axis, where U_ped is a thrust in N)
DEFAULT_SET: tuple[str, ...] = tuple(c.key for c in CANDIDATES if c.key != "tail_hub.0")
# the model has no heading-hold gain: its heading hold cancels the yaw acceleration exactly
# (eq. 3.19, erratum 10); the pedal's authority is the tail lever (tail_hub.0) over Izz.
NOT_IN_MODEL = {"tail heading-hold gain": "ideal heading hold (eq. 3.19, erratum 10): no gain in the model; "
                                          "pedal authority = tail lever tail_hub.0 / Izz"}


def value_of(p: ModelParams, key: str) -> float:
    """Value of candidate ``key`` in ``p``."""
    name, _, idx = key.partition(".")
    v = getattr(p, name)
    return float(v[int(idx)]) if idx else float(v)


def with_values(p: ModelParams, values: Mapping[str, float]) -> ModelParams:
    """``p`` with candidate values replaced."""
    kw: dict[str, Any] = {}
    for key, v in values.items():
        name, _, idx = key.partition(".")
        if idx:
            cur = list(kw.get(name, getattr(p, name)))
            cur[int(idx)] = float(v)
            kw[name] = tuple(cur)
        else:
            kw[name] = float(v)
    return replace(p, **kw)


def yaml_with_values(doc: Mapping[str, Any], values: Mapping[str, float]) -> dict[str, Any]:
    """The model YAML mapping (belt_cpx.yaml schema) with candidate values written in."""
    out = copy.deepcopy(dict(doc))
    for key, v in values.items():
        c = BY_KEY[key]
        sec = out[c.section]
        if c.index is None:
            sec[c.yaml_key] = float(v)
        else:
            lst = list(sec[c.yaml_key])
            lst[c.index] = float(v)
            sec[c.yaml_key] = lst
    return out


def factor_bounds(keys: Sequence[str], prior: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(lb, ub) of the fitted factors value / prior of ``keys``: the candidate's [lo, hi] cut to the
    physical bounds of heli_model_sim.model_params (so the fit never leaves them; an open bound at
    0 stays open: lo >= 0.2 keeps the sign)."""
    lb, ub = [], []
    for k in keys:
        c = BY_KEY[k]
        plo, phi, _ = bounds(c.section, c.yaml_key)
        v = prior[k]
        f_lo, f_hi = (plo / v, phi / v) if v > 0 else (phi / v, plo / v) if v < 0 else (c.lo, c.hi)
        lo, hi = max(c.lo, f_lo), min(c.hi, f_hi)
        if lo > hi:  # the prior itself is outside the bounds (load_model_params refuses such a file)
            raise ValueError(f"{k}: prior {v:g} outside the physical bounds [{plo:g}, {phi:g}] {c.unit}")
        lb.append(lo)
        ub.append(hi)
    return np.array(lb), np.array(ub)


def check_keys(keys: Sequence[str]) -> None:
    """ValueError naming unknown candidate keys."""
    bad = [k for k in keys if k not in BY_KEY]
    if bad:
        raise ValueError(f"unknown parameter(s) {bad}; candidates: {[c.key for c in CANDIDATES]}")
