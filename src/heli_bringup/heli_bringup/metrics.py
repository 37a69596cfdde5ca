"""Closed-loop and estimator figures of merit — pure numpy, no ROS.

Step criteria of the thesis, section 2.7 (fig. 2.5):
- steady-state error e_ss = Ref - y_ss, with y_ss the mean output over the last
  ``ss_window`` s of the step's window (the output "em regime permanente");
- overshoot = peak of the output beyond y_ss, in the direction of the step (>= 0),
  also given in % of the reference step |A|;
- settling time (5 %) = time from the step until the output stays within
  +-``band`` * |A| of y_ss for the rest of the window (nan unless it stays there for
  at least ``ss_window`` before the window ends).
- control effort of a step's window: RMS of the input that axis drives (U_lat roll, U_lon pitch,
  U_ped yaw; model units) and its total variation sum |u[k] - u[k-1]| (servo travel).
A *segment* of an axis runs from one change of its reference to the next (or to the
end of the run); its step is A = r_new - r_old (for the first segment, r - y(t0)).
*Window* of a step (issue 24, the lead's decision of session 9): a step response is the answer
to one input change, so its window ends at the next reference change of ANY axis (``ends``: the
times of every axis' reference changes, :func:`reference_changes`), not only at this axis' next
change; y_ss, e_ss, overshoot, settling and effort are all taken over the window. Without
``ends`` the window is the segment (one axis alone). What another axis' later step does to this
axis while it holds its reference is a separate figure: :func:`coupling_peaks` (peak deviation
from the held reference, per step of another axis).
Angles in, angles out (the caller picks rad or deg); times in s. :func:`axis_steps` is the
one call of the offline closed loop (heli_bringup.closed_loop) and the review: rad in, deg out.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass

import numpy as np

from heli_msgs_py.units import wrap_angle


@dataclass(frozen=True)
class StepMetrics:
    """Criteria of section 2.7 for one reference segment of one axis."""

    axis: str
    index: int
    t_start: float  # s, time of the reference change
    t_end: float  # s, end of the step's window (the next reference change of any axis given in ``ends``)
    ref_before: float
    ref: float
    step: float  # A = ref - ref_before (first segment: ref - y(t_start))
    y_ss: float  # mean output over the last ss_window s
    ess: float  # ref - y_ss
    overshoot: float  # >= 0, same unit as the angles; nan when |A| < min_step
    overshoot_pct: float  # 100 * overshoot / |A|; nan when |A| < min_step
    settling_time: float  # s after t_start; nan if never settled or |A| < min_step
    steady: bool  # True if the window is longer than ss_window (y_ss is meaningful)
    effort_rms: float = float("nan")  # RMS of the driven input over the window (nan: no input given)
    effort_tv: float = float("nan")  # sum |u[k] - u[k-1]| over the window
    band: float = 0.05  # the settling band settling_time was measured into, fraction of |A|

    @property
    def settled(self) -> bool:
        """Inside the band around y_ss for good, for at least ss_window before the window ends."""
        return math.isfinite(self.settling_time)

    def meets(self, max_ess: float) -> bool:
        """The closed-loop criterion of a real step: settled and |e_ss| < max_ess."""
        return self.settled and abs(self.ess) < max_ess

    def as_dict(self) -> dict:
        """Plain dict (JSON-ready: nan -> None)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def segments(r: np.ndarray, tol: float) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) where the reference ``r`` is constant (changes > ``tol`` split)."""
    r = np.asarray(r, dtype=float)
    if r.size == 0:
        return []
    cuts = np.flatnonzero(np.abs(np.diff(r)) > tol) + 1
    bounds = np.concatenate([[0], cuts, [r.size]])
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds) if b > a]


def settling_time(t: np.ndarray, y: np.ndarray, y_final: float, tol: float) -> float:
    """Time from t[0] after which |y - y_final| <= tol holds to the end; nan if it never does."""
    outside = np.flatnonzero(np.abs(np.asarray(y) - y_final) > tol)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == len(t) - 1:
        return float("nan")
    return float(t[last + 1] - t[0])


def step_metrics(
    axis: str,
    t: np.ndarray,
    r: np.ndarray,
    y: np.ndarray,
    ss_window: float = 1.0,
    band: float = 0.05,
    ref_tol: float = 1e-6,
    min_step: float | None = None,
    u: np.ndarray | None = None,
    ends: np.ndarray | None = None,
) -> list[StepMetrics]:
    """Per-segment criteria for reference ``r`` and output ``y`` sampled at times ``t`` (s).

    ``ref_tol``: reference changes smaller than this are not steps. ``min_step``: steps
    smaller than this get no overshoot / settling time (default 10 * ref_tol). ``u``: the
    input this axis drives, same samples (control effort). ``ends``: times (s) at which a
    step's window ends (every axis' reference changes, :func:`reference_changes`): the window
    of a segment starting at t0 ends at the first of them after t0, or at the segment's end.
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    y = np.asarray(y, dtype=float)
    if not (t.shape == r.shape == y.shape):
        raise ValueError(f"t, r, y shapes differ: {t.shape} {r.shape} {y.shape}")
    min_step = 10.0 * ref_tol if min_step is None else min_step
    cut = np.sort(np.asarray(ends, dtype=float)) if ends is not None else np.zeros(0)
    out: list[StepMetrics] = []
    for idx, (i0, seg_end) in enumerate(segments(r, ref_tol)):
        i1 = seg_end
        later = cut[cut > t[i0] + 1e-9]
        if later.size:  # the window ends at the first sample at or after the next change of any axis
            i1 = min(i1, max(i0 + 1, int(np.searchsorted(t, later[0] - 1e-9))))
        ts, ys = t[i0:i1], y[i0:i1]
        ref = float(r[i0])
        ref_before = float(r[i0 - 1]) if i0 > 0 else float(y[i0])
        A = ref - ref_before
        t_end = float(t[i1]) if i1 < t.size else float(t[-1])
        tail = ts >= ts[-1] - ss_window
        steady = bool(ts[-1] - ts[0] > ss_window)
        y_ss = float(np.mean(ys[tail]))
        if abs(A) >= min_step:
            ov = max(0.0, float(np.max(np.sign(A) * (ys - y_ss))))
            pct = 100.0 * ov / abs(A)
            st = settling_time(ts, ys, y_ss, band * abs(A))
            if not ts[-1] - (ts[0] + st) >= ss_window:
                st = float("nan")  # not shown to stay in the band for ss_window before the window ends
        else:
            ov = pct = st = float("nan")
        eff = control_effort(u[i0:i1]) if u is not None else (float("nan"), float("nan"))
        out.append(StepMetrics(axis, idx, float(ts[0]), t_end, ref_before, ref, A, y_ss, ref - y_ss, ov, pct, st, steady, *eff, band=band))
    return out


def reference_changes(t: np.ndarray, refs: np.ndarray, tol: float,
                      names: tuple[str, ...] | None = None) -> list[tuple[float, tuple[str, ...]]]:
    """The reference changes of several axes: ``refs`` (N, k) sampled at ``t`` -> [(time of the
    first sample with the new reference, names of the axes that changed there)] in time order
    (changes > ``tol``; ``names`` default '0', '1', ...). The times are the ``ends`` of
    :func:`step_metrics` and the causes of :func:`coupling_peaks`."""
    t = np.asarray(t, dtype=float)
    refs = np.asarray(refs, dtype=float).reshape(t.size, -1)
    names = names or tuple(str(j) for j in range(refs.shape[1]))
    moved = np.abs(np.diff(refs, axis=0)) > tol  # (N-1, k)
    return [(float(t[i + 1]), tuple(n for n, m in zip(names, moved[i], strict=True) if m)) for i in np.flatnonzero(moved.any(axis=1))]


@dataclass(frozen=True)
class Coupling:
    """What a step of other axes did to this axis while it held its reference: the peak deviation
    of the output from the held reference over that step's window (to the next change of any axis)."""

    axis: str  # the disturbed axis
    cause: str  # the axes that stepped ('+'-joined)
    t_start: float  # s, the other axes' step
    t_end: float  # s, the next reference change of any axis (or the run's end)
    ref: float  # the held reference
    peak_dev: float  # max |y - ref| over [t_start, t_end), same unit as the angles
    t_peak: float  # s, when it was reached

    def as_dict(self) -> dict:
        return asdict(self)


def coupling_peaks(axis: str, t: np.ndarray, r: np.ndarray, y: np.ndarray, changes: list[tuple[float, tuple[str, ...]]],
                   ref_tol: float = 1e-6) -> list[Coupling]:
    """Per change of :func:`reference_changes` where ``axis`` did not change its own reference
    (``axis`` not among the changed ones, reference held within ``ref_tol``): the peak |y - r|
    from that change to the next one (or the end of the samples)."""
    t, r, y = (np.asarray(a, dtype=float) for a in (t, r, y))
    out: list[Coupling] = []
    times = [c[0] for c in changes]
    for k, (tc, who) in enumerate(changes):
        if axis in who or not who:
            continue
        te = times[k + 1] if k + 1 < len(times) else float(t[-1]) + 1e-9
        sel = (t >= tc - 1e-9) & (t < te - 1e-9)
        if not sel.any() or np.ptp(r[sel]) > ref_tol:
            continue
        e = np.abs(y[sel] - r[sel])
        if not np.any(np.isfinite(e)):
            continue
        j = int(np.nanargmax(e))
        out.append(Coupling(axis, "+".join(who), float(tc), float(min(te, t[-1])), float(r[sel][0]), float(e[j]), float(t[sel][j])))
    return out


def control_effort(u: np.ndarray) -> tuple[float, float]:
    """(RMS of u, total variation sum |u[k] - u[k-1]|) of one segment's input samples (nan = no command recorded: skipped)."""
    u = np.asarray(u, dtype=float)
    u = u[np.isfinite(u)]
    if u.size == 0:
        return float("nan"), float("nan")
    return float(np.sqrt(np.mean(u**2))), float(np.sum(np.abs(np.diff(u))))


REF_TOL_DEG = 1e-3  # reference changes below this (deg) are not steps


def axis_steps(axis: str, t: np.ndarray, r: np.ndarray, y: np.ndarray, u: np.ndarray | None = None, ss_window: float = 1.0,
               band: float = 0.05, ends: np.ndarray | None = None) -> list[StepMetrics]:
    """:func:`step_metrics` of one attitude axis from radians (yaw unwrapped onto the
    reference: no 2 pi jumps), reported in degrees; the one definition of the closed-loop
    criteria for the offline loop and the review. ``ends``: :func:`change_times` of every
    axis' reference changes (a step's window ends at the next change of any axis)."""
    r_deg, y_deg = _unwrapped_deg(r, y)
    return step_metrics(axis, t, r_deg, y_deg, ss_window=ss_window, band=band, ref_tol=REF_TOL_DEG, u=u, ends=ends)


def _unwrapped_deg(r: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference and measurement (rad) in degrees, the measurement unwrapped onto the reference
    (yaw: no 2 pi jumps)."""
    r = np.asarray(r, dtype=float)
    y = r + wrap_angle(np.asarray(y, dtype=float) - r)
    deg = 180.0 / math.pi
    return r * deg, y * deg


def attitude_changes(t: np.ndarray, refs_rad: np.ndarray, axes: tuple[str, ...]) -> list[tuple[float, tuple[str, ...]]]:
    """:func:`reference_changes` of attitude references in radians ((N, len(axes)), columns named
    ``axes``), at the tolerance of :func:`axis_steps` (REF_TOL_DEG)."""
    return reference_changes(t, np.asarray(refs_rad, dtype=float) * (180.0 / math.pi), REF_TOL_DEG, axes)


def change_times(changes: list[tuple[float, tuple[str, ...]]]) -> np.ndarray:
    """The times of :func:`reference_changes` / :func:`attitude_changes` (the ``ends`` of a step's window)."""
    return np.array([c[0] for c in changes], dtype=float)


def axis_coupling(axis: str, t: np.ndarray, r: np.ndarray, y: np.ndarray,
                  changes: list[tuple[float, tuple[str, ...]]]) -> list[Coupling]:
    """:func:`coupling_peaks` of one attitude axis from radians (yaw unwrapped), in degrees."""
    r_deg, y_deg = _unwrapped_deg(r, y)
    return coupling_peaks(axis, t, r_deg, y_deg, changes, ref_tol=REF_TOL_DEG)


@dataclass(frozen=True)
class ErrorStats:
    """RMS / max / count of an error signal."""

    rms: float
    max: float
    n: int

    def as_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def error_stats(err: np.ndarray) -> ErrorStats:
    """RMS and max of |err| (nan when empty)."""
    e = np.abs(np.asarray(err, dtype=float))
    e = e[np.isfinite(e)]
    if e.size == 0:
        return ErrorStats(float("nan"), float("nan"), 0)
    return ErrorStats(float(np.sqrt(np.mean(e**2))), float(np.max(e)), int(e.size))


def match_stamps(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices (ia, ib) of equal integer stamps in ``a`` and ``b`` (first occurrence in b)."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    ub, first = np.unique(b, return_index=True)
    pos = np.searchsorted(ub, a)
    if ub.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    pos = np.clip(pos, 0, ub.size - 1)
    ok = ub[pos] == a
    ia = np.flatnonzero(ok)
    return ia, first[pos[ia]]


def latencies(cmd_stamps: np.ndarray, cmd_log: np.ndarray, sample_stamps: np.ndarray, sample_log: np.ndarray) -> np.ndarray:
    """Sensor-to-command latency (s): (send) time of the command answering sample k minus the
    time of sample k, for every command whose stamp matches a sample stamp."""
    ic, isamp = match_stamps(cmd_stamps, sample_stamps)
    return (np.asarray(cmd_log, dtype=np.int64)[ic] - np.asarray(sample_log, dtype=np.int64)[isamp]) * 1e-9


def stamp_gaps(stamps: np.ndarray, period: float) -> int:
    """Number of samples missing from a stamp sequence (s or ns consistent with ``period``):
    each gap of n periods counts n - 1."""
    s = np.sort(np.asarray(stamps, dtype=float))
    if s.size < 2:
        return 0
    n = np.rint(np.diff(s) / period)
    return int(np.sum(np.clip(n - 1, 0, None)))


def longest_stamp_gap(stamps_ns: np.ndarray, period_ns: float) -> tuple[float, float] | None:
    """The longest step between consecutive sample stamps that skips samples: (length s, s after
    the first stamp where it ends); None if no sample is missing."""
    s = np.sort(np.asarray(stamps_ns, dtype=float))
    if s.size < 2:
        return None
    d = np.diff(s)
    k = int(np.argmax(d))
    if np.rint(d[k] / period_ns) < 2:
        return None
    return float(d[k] * 1e-9), float((s[k + 1] - s[0]) * 1e-9)


def unanswered(sample_stamps: np.ndarray, cmd_stamps: np.ndarray) -> int:
    """Samples while the controller ran (from the first to the last sample it answered) with no
    command stamped with them. Samples before it started and after it stopped are the loop's
    ends, not misses: :func:`command_tail` measures the end."""
    s = np.unique(np.asarray(sample_stamps, dtype=np.int64))
    c = np.unique(np.asarray(cmd_stamps, dtype=np.int64))
    if c.size == 0 or s.size < 2:
        return 0
    s = s[(s >= c[0]) & (s <= c[-1])]
    return int(np.sum(~np.isin(s, c)))


def command_tail(sample_stamps: np.ndarray, cmd_stamps: np.ndarray) -> float:
    """Time (s) from the last command's stamp to the last sample's: how long the source kept
    sampling after the controller's last answer (0 when it answered the last sample)."""
    s = np.asarray(sample_stamps, dtype=np.int64)
    c = np.asarray(cmd_stamps, dtype=np.int64)
    if s.size == 0 or c.size == 0:
        return 0.0
    return max(float(s.max() - c.max()) * 1e-9, 0.0)


def late_commands(cmd_stamps: np.ndarray, cmd_log: np.ndarray, sample_stamps: np.ndarray, sample_log: np.ndarray) -> int:
    """Commands for sample k whose time is after sample k+1's (the k -> k+1 rule broken)."""
    s_order = np.argsort(sample_stamps)
    ss = np.asarray(sample_stamps, dtype=np.int64)[s_order]
    sl = np.asarray(sample_log, dtype=np.int64)[s_order]
    ic, isamp = match_stamps(cmd_stamps, ss)
    has_next = isamp + 1 < ss.size
    return int(np.sum(np.asarray(cmd_log, dtype=np.int64)[ic[has_next]] > sl[isamp[has_next] + 1]))


def percentile(x: np.ndarray, q: float) -> float:
    """np.percentile that returns nan on empty input."""
    x = np.asarray(x, dtype=float)
    return float(np.percentile(x, q)) if x.size else float("nan")


def compare_table(runs: dict[str, list[dict]], max_ess: float = 0.5) -> str:
    """Markdown table of the real steps (``StepMetrics.as_dict()`` rows, overshoot not None) of
    several runs side by side, matched by (axis, step time to 0.1 s): per run e_ss, overshoot %,
    5 % settling, effort RMS / TV; then a line per run: every step settled with |e_ss| < max_ess?"""
    labels = list(runs)
    keyed = {lab: {(s["axis"], round(s["t_start"], 1)): s for s in rows if s.get("overshoot") is not None} for lab, rows in runs.items()}
    keys = sorted({k for d in keyed.values() for k in d}, key=lambda k: (k[1], k[0]))

    def f(v, fmt):
        return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)

    head = "| axis | t (s) | ref (deg) | " + " | ".join(f"{lab} e_ss (deg) | {lab} OS (%) | {lab} settling (s) | {lab} effort RMS / TV (U)"
                                                     for lab in labels) + " |"
    lines = [head, "|" + "---|" * (3 + 4 * len(labels))]
    for k in keys:
        any_row = next(d[k] for d in keyed.values() if k in d)
        cells = [k[0], f"{k[1]:.1f}", f"{any_row['ref_before']:+.1f} -> {any_row['ref']:+.1f}"]
        for lab in labels:
            s = keyed[lab].get(k)
            cells += (["—"] * 4 if s is None else [f(s["ess"], "+.3f"), f(s["overshoot_pct"], ".1f"), f(s["settling_time"], ".2f"),
                                                  f"{f(s.get('effort_rms'), '.4f')} / {f(s.get('effort_tv'), '.2f')}"])
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    for lab in labels:
        rows = list(keyed[lab].values())
        bad = [s for s in rows if s["settling_time"] is None or not math.isfinite(s["settling_time"]) or not abs(s["ess"]) < max_ess]
        which = ", ".join(f"{s['axis']} {s['t_start']:.1f} s: e_ss {f(s['ess'], '+.3f')}"
                          + ("" if s["settling_time"] is not None and math.isfinite(s["settling_time"]) else ", not settled")
                          for s in bad)
        lines.append(f"- {lab}: {len(rows)} steps, all settled with abs(e_ss) < {max_ess:g} deg: "
                     + ("yes" if rows and not bad else f"NO ({which})" if bad else "NO (no steps)"))
    lines.append("")
    lines.append("OS: overshoot in % of the step; settling: into the settling band (5 % of the step by default); "
                 "effort RMS / TV: RMS and total variation of the input the axis drives (dimensionless model input U).")
    return "\n".join(lines)
