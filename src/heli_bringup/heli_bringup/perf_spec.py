"""Performance specification of the closed loop (issue 24) — pure: no rclpy, no messages.

A spec file (YAML) holds, per attitude axis, the thesis 2.7 step criteria, and the loop margins:

    roll:  {overshoot_pct: 10.0, settling_s: 2.5, settling_band_pct: 5.0, ess_deg: 0.3}
    pitch: {overshoot_pct: 10.0, settling_s: 2.5, settling_band_pct: 5.0, ess_deg: 0.3}
    yaw:   {overshoot_pct: 10.0, settling_s: 2.5, settling_band_pct: 5.0, ess_deg: 0.3}
    gain_margin_db: 6.0
    phase_margin_deg: 45.0

- ``overshoot_pct``: peak beyond the final value y_ss, in % of the step |A| (at most);
- ``settling_s``: s from the step until the response stays within +-``settling_band_pct`` % of
  |A| around y_ss (at most; thesis 2.7, heli_bringup.metrics);
- ``ess_deg``: |e_ss| = |ref - y_ss| (at most), y_ss the mean of the step's last second;
- ``coupling_deg`` (optional, per axis): peak |y - ref| of this axis while it holds its reference
  and another axis steps (at most; over that step's window), see below;
- ``gain_margin_db`` / ``phase_margin_deg``: of every loop, on the linearisation (at least).

**The step's window (a deviation from a per-axis reading).** A step response is the answer to one
input change, and the thesis 2.7 criteria are per step: a step's window runs from its reference
change to the next reference change of ANY axis (or the run's end), not to this axis' own next
change. Its y_ss (the last second of the window), e_ss, overshoot and settling are taken there; on
fig. 4.13 the pitch step at 20 s is judged up to the roll step at 30 s, not to pitch's next change at
40 s. What a later step of another axis does to an axis that holds its reference is a separate,
reported figure: the peak deviation from the held reference over that step's window
(heli_bringup.metrics.coupling_peaks; the review's spec section and the tune report list it per
step), judged only where a spec gives ``coupling_deg`` (spec_default.yaml does not).

An axis left out is not judged; ``description`` (a string) is allowed. Every limit is a finite
number >= 0 (``settling_band_pct`` in (0, 100]). :func:`load_spec` refuses anything else with a
ValueError naming the file and the key (CLIs: one line, exit 2). :func:`evaluate` judges the
reference steps of a run measured with :func:`axis_steps` (the spec's band); which attitude the
steps are measured on is the caller's choice: the review and the tuner use the attitude the
controller sees (the estimate), so e_ss is the error the gains can remove.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from heli_bringup import metrics as M

AXIS_NAMES = ("roll", "pitch", "yaw")
AXIS_KEYS = ("overshoot_pct", "settling_s", "settling_band_pct", "ess_deg")
OPTIONAL_AXIS_KEYS = ("coupling_deg",)  # judged only when given
MARGIN_KEYS = ("gain_margin_db", "phase_margin_deg")
OTHER_KEYS = ("description",)
MAX_FILE_BYTES = 64 * 1024  # a spec is a few lines


@dataclass(frozen=True)
class AxisSpec:
    """Step criteria of one axis (limits; a response meets one when its value is <= it)."""

    overshoot_pct: float  # % of the step |A|
    settling_s: float  # s after the step
    settling_band_pct: float  # % of |A| around the final value
    ess_deg: float  # deg, |ref - y_ss|
    coupling_deg: float | None = None  # deg, peak |y - ref| while another axis steps (None: not judged)

    @property
    def band(self) -> float:
        """The settling band as a fraction of |A| (metrics.step_metrics' ``band``)."""
        return self.settling_band_pct / 100.0


@dataclass(frozen=True)
class PerfSpec:
    """A loaded spec: the judged axes and the margins every loop must keep."""

    axes: dict[str, AxisSpec]
    gain_margin_db: float
    phase_margin_deg: float
    description: str = ""
    source: str = ""  # the file it came from ('' when built in code)

    def to_dict(self) -> dict[str, Any]:
        """The file's form (YAML-ready)."""
        d: dict[str, Any] = {a: {k: getattr(s, k) for k in (*AXIS_KEYS, *OPTIONAL_AXIS_KEYS) if getattr(s, k) is not None}
                             for a, s in self.axes.items()}
        d.update(gain_margin_db=self.gain_margin_db, phase_margin_deg=self.phase_margin_deg)
        if self.description:
            d["description"] = self.description
        return d


@dataclass(frozen=True)
class Miss:
    """One criterion a step (or a loop, ``t_step`` nan) does not meet."""

    axis: str
    t_step: float  # s, the step's time as in the steps given (nan: a loop margin)
    criterion: str  # an AXIS_KEYS or MARGIN_KEYS name ('settling_s' also when it never settled)
    value: float  # measured (nan: never settled / not measurable)
    limit: float
    band_pct: float = float("nan")  # settling: the band it was measured into
    cause: str = ""  # coupling_deg: the axes whose step disturbed this one

    @property
    def excess(self) -> float:
        """How far past its limit, in the criterion's unit (> 0; inf: never settled / not measurable):
        value - limit for the at-most criteria (|e_ss| for ess_deg), limit - value for the margins."""
        v = abs(self.value) if self.criterion == "ess_deg" else self.value
        if math.isnan(v):
            return math.inf
        return self.limit - v if self.criterion in MARGIN_KEYS else v - self.limit

    def __str__(self) -> str:
        where = f"{self.axis} loop" if math.isnan(self.t_step) else f"{self.axis} step at {self.t_step:.1f} s"
        c, v, lim = self.criterion, self.value, self.limit
        if c == "overshoot_pct":
            return f"{where}: overshoot {v:.1f} % > {lim:g} %"
        if c == "settling_s":
            band = f"+-{self.band_pct:g} %"
            if not math.isfinite(v):
                return f"{where}: did not settle into {band} (limit {lim:g} s)"
            return f"{where}: settling into {band} {v:.2f} s > {lim:g} s"
        if c == "ess_deg":
            return f"{where}: |e_ss| {abs(v):.3f} deg > {lim:g} deg"
        if c == "coupling_deg":
            return f"{self.axis} held while {self.cause} stepped at {self.t_step:.1f} s: peak deviation {v:.2f} deg > {lim:g} deg"
        if c == "gain_margin_db":
            return f"{where}: gain margin {v:.1f} dB < {lim:g} dB"
        if c == "phase_margin_deg":
            return f"{where}: phase margin {v:.1f} deg < {lim:g} deg"
        return f"{where}: {c} {v:g} (limit {lim:g})"


def _number(where: str, v: Any, lo_open: bool = False, hi: float | None = None) -> float:
    """A finite float >= 0 (> 0 with ``lo_open``, <= ``hi``), else ValueError naming ``where``."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{where}: expected a number, got {type(v).__name__} {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ValueError(f"{where}: must be finite, got {v!r}")
    if x < 0 or (lo_open and x == 0):
        raise ValueError(f"{where}: must be {'> 0' if lo_open else '>= 0'}, got {v!r}")
    if hi is not None and x > hi:
        raise ValueError(f"{where}: must be <= {hi:g}, got {v!r}")
    return x


def spec_from_dict(doc: Any, source: str = "") -> PerfSpec:
    """A PerfSpec from the file's mapping; ValueError ('<source>: <key>: why') for unknown keys,
    missing keys, wrong types, negative or non-finite values."""
    pre = f"{source}: " if source else ""
    if not isinstance(doc, dict):
        raise ValueError(f"{pre}a spec is a mapping (roll/pitch/yaw, {', '.join(MARGIN_KEYS)}), got {type(doc).__name__}")
    known = (*AXIS_NAMES, *MARGIN_KEYS, *OTHER_KEYS)
    for k in doc:
        if k not in known:
            raise ValueError(f"{pre}{k}: unknown key (known: {', '.join(known)})")
    axes: dict[str, AxisSpec] = {}
    for a in AXIS_NAMES:
        if a not in doc:
            continue
        block = doc[a]
        if not isinstance(block, dict):
            raise ValueError(f"{pre}{a}: expected a mapping of {', '.join(AXIS_KEYS)}, got {type(block).__name__}")
        for k in block:
            if k not in AXIS_KEYS and k not in OPTIONAL_AXIS_KEYS:
                raise ValueError(f"{pre}{a}.{k}: unknown key (known: {', '.join((*AXIS_KEYS, *OPTIONAL_AXIS_KEYS))})")
        missing = [k for k in AXIS_KEYS if k not in block]
        if missing:
            raise ValueError(f"{pre}{a}.{missing[0]}: missing (an axis needs {', '.join(AXIS_KEYS)})")
        vals = {k: _number(f"{pre}{a}.{k}", block[k], lo_open=(k == "settling_band_pct"), hi=100.0 if k == "settling_band_pct" else None)
                for k in AXIS_KEYS}
        vals.update({k: _number(f"{pre}{a}.{k}", block[k]) for k in OPTIONAL_AXIS_KEYS if k in block})
        axes[a] = AxisSpec(**vals)
    if not axes:
        raise ValueError(f"{pre}no axis: give at least one of {', '.join(AXIS_NAMES)}")
    for k in MARGIN_KEYS:
        if k not in doc:
            raise ValueError(f"{pre}{k}: missing")
    desc = doc.get("description", "")
    if not isinstance(desc, str):
        raise ValueError(f"{pre}description: expected a string, got {type(desc).__name__}")
    return PerfSpec(axes, _number(f"{pre}gain_margin_db", doc["gain_margin_db"]),
                    _number(f"{pre}phase_margin_deg", doc["phase_margin_deg"], hi=180.0), desc, source)


def load_spec(path: str | Path) -> PerfSpec:
    """Read and validate a spec file (safe YAML loader without aliases, at most 64 KiB:
    heli_msgs_py.yaml_file); ValueError (one line naming the file, and the key) otherwise, a
    missing or unreadable file included."""
    from heli_msgs_py.yaml_file import load_mapping

    return spec_from_dict(load_mapping(path, MAX_FILE_BYTES), str(path))


def default_spec_path() -> Path:
    """share/heli_bringup/config/spec_default.yaml (installed), else the source tree copy: every
    axis overshoot <= 10 %, settling into +-5 % <= 2.5 s, |e_ss| <= 0.3 deg; GM >= 6 dB, PM >= 45 deg."""
    try:
        from ament_index_python.packages import get_package_share_directory

        p = Path(get_package_share_directory("heli_bringup")) / "config" / "spec_default.yaml"
        if p.exists():
            return p
    except Exception:  # noqa: BLE001 - not installed / no ament index: the source tree
        pass
    return Path(__file__).resolve().parents[1] / "config" / "spec_default.yaml"


def load_default_spec() -> PerfSpec:
    """The default spec (:func:`default_spec_path`)."""
    return load_spec(default_spec_path())


def axis_steps(axis: str, t: np.ndarray, r: np.ndarray, y: np.ndarray, spec: PerfSpec, u: np.ndarray | None = None,
               ss_window: float = 1.0, ends: np.ndarray | None = None) -> list[M.StepMetrics]:
    """metrics.axis_steps of one axis (rad in, deg out) with the spec's settling band for it (5 %
    for an axis the spec does not judge); ``ends``: every axis' reference change times (a step's
    window ends at the next change of any axis: module docstring)."""
    s = spec.axes.get(axis)
    return M.axis_steps(axis, t, r, y, u, ss_window=ss_window, band=s.band if s else 0.05, ends=ends)


def judged(s: M.StepMetrics) -> bool:
    """A reference step the spec judges: a change of the reference (not the first segment, a hold
    from the start), large enough to have an overshoot, held past its steady-state window."""
    return s.index > 0 and math.isfinite(s.overshoot) and s.steady


def evaluate(steps: list[M.StepMetrics], spec: PerfSpec) -> list[Miss]:
    """Every criterion of ``spec`` that a judged step (:func:`judged`) of a judged axis misses, in
    the order of ``steps``. The steps must be measured into the spec's settling band
    (:func:`axis_steps`): a step measured into another band raises ValueError. A value equal to its
    limit meets it; a step that never settled misses ``settling_s`` with value nan."""
    out: list[Miss] = []
    for s in steps:
        a = spec.axes.get(s.axis)
        if a is None or not judged(s):
            continue
        if not math.isclose(s.band, a.band, rel_tol=1e-9, abs_tol=1e-12):
            raise ValueError(f"{s.axis} step at {s.t_start:.1f} s measured into +-{100 * s.band:g} %, "
                             f"the spec's band is +-{a.settling_band_pct:g} % (perf_spec.axis_steps)")
        if not s.overshoot_pct <= a.overshoot_pct:
            out.append(Miss(s.axis, s.t_start, "overshoot_pct", s.overshoot_pct, a.overshoot_pct))
        if not s.settling_time <= a.settling_s:
            out.append(Miss(s.axis, s.t_start, "settling_s", s.settling_time, a.settling_s, a.settling_band_pct))
        if not abs(s.ess) <= a.ess_deg:
            out.append(Miss(s.axis, s.t_start, "ess_deg", s.ess, a.ess_deg))
    return out


def axis_coupling(axis: str, t: np.ndarray, r: np.ndarray, y: np.ndarray,
                  changes: list[tuple[float, tuple[str, ...]]]) -> list[M.Coupling]:
    """metrics.axis_coupling (rad in, deg out): per step of other axes while ``axis`` holds its
    reference, the peak deviation of ``axis`` from it until the next change of any axis."""
    return M.axis_coupling(axis, t, r, y, changes)


def evaluate_coupling(coupling: list[M.Coupling], spec: PerfSpec) -> list[Miss]:
    """Misses of the optional per-axis ``coupling_deg`` (peak deviation while another axis steps,
    at most): [] for axes without it."""
    out: list[Miss] = []
    for c in coupling:
        a = spec.axes.get(c.axis)
        if a is None or a.coupling_deg is None:
            continue
        if not c.peak_dev <= a.coupling_deg:
            out.append(Miss(c.axis, c.t_start, "coupling_deg", c.peak_dev, a.coupling_deg, cause=c.cause))
    return out


def evaluate_margins(margins: dict[str, tuple[float, float]], spec: PerfSpec) -> list[Miss]:
    """Misses of the loop margins: ``margins`` axis -> (gain margin dB, phase margin deg) of that
    loop (inf: no crossing, met); nan is not met. Axes the spec does not judge are not checked."""
    out: list[Miss] = []
    for axis, (gm, pm) in margins.items():
        if axis not in spec.axes:
            continue
        if not gm >= spec.gain_margin_db:
            out.append(Miss(axis, float("nan"), "gain_margin_db", float(gm), spec.gain_margin_db))
        if not pm >= spec.phase_margin_deg:
            out.append(Miss(axis, float("nan"), "phase_margin_deg", float(pm), spec.phase_margin_deg))
    return out
