"""The review's spec checks (``review --spec FILE``, ``launch_rig --spec FILE``; issue 24), no rclpy.

Every reference step of a judged axis (heli_bringup.perf_spec) is measured on pid_state's
``<axis>.measurement``, the attitude the controller saw (the estimate), into the spec's settling
band; e_ss against ground truth (when the bag has it, matched by stamp) is given beside it: it
also holds the estimator's bias, which no gains remove. One check per judged axis; a failed
one names the step (its time from the profile's start, as in fig. 4.13) and the criterion
missed. A planned step of the profile that was not flown fails its axis too. Loop margins are
not measurable from a bag (``tune`` checks them on the linearisation): a note says so.
A step's window ends at the next reference change of any axis (heli_bringup.perf_spec); per step
of other axes, the peak deviation of each held axis from its reference (coupling) is listed, and
judged where the spec gives ``coupling_deg``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from heli_bringup import metrics as M
from heli_bringup import perf_spec as P
from heli_msgs_py.channels import AXES


def _fmt(v: Any, f: str = ".3f") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, f)


def analyse(pid_state: Any, truth: tuple[np.ndarray, np.ndarray] | None, spec: P.PerfSpec, ss_window: float = 1.0) -> dict[str, Any]:
    """The spec's figures of a run: ``pid_state`` = the review's pid_state series (``.arrays()`` ->
    (stamps ns, send times, values (N, k)), ``.names``) or None, ``truth`` = (stamps ns, rpy rad
    (N, 3)) or None. -> {'file', 'steps': per judged axis step
    dicts (StepMetrics.as_dict() + 't_profile' s from the first pid_state sample + 'ess_truth'
    deg or None + 'misses' lines), 'coupling': per judged axis and step of other axes
    metrics.Coupling.as_dict() + 't_profile' + 'misses', 'misses': [Miss.__str__ ...], 'axes': judged axes}."""
    out: dict[str, Any] = {"file": spec.source, "spec": spec.to_dict(), "axes": list(spec.axes), "steps": [], "coupling": [],
                           "misses": []}
    if pid_state is None or not len(pid_state):
        return out
    st, _, v = pid_state.arrays()
    names = pid_state.names
    idx = {n: i for i, n in enumerate(names)}
    t = np.asarray(st, dtype=np.int64) * 1e-9
    t0 = float(t.min())
    raxes = tuple(a for a in AXES if f"{a}.reference" in idx)
    changes = M.attitude_changes(t, v[:, [idx[f"{a}.reference"] for a in raxes]], raxes) if raxes else []
    ends = M.change_times(changes)  # a step's window ends at the next change of any axis
    ytrue = None
    if truth is not None:
        ia, ib = M.match_stamps(st, truth[0])
        ytrue = np.full((len(st), 3), np.nan)
        ytrue[ia] = truth[1][ib]
    for k, axis in enumerate(AXES):
        rname, mname = f"{axis}.reference", f"{axis}.measurement"
        if axis not in spec.axes or rname not in idx or mname not in idx:
            continue
        steps = P.axis_steps(axis, t, v[:, idx[rname]], v[:, idx[mname]], spec, ss_window=ss_window, ends=ends)
        tsteps = {}
        if ytrue is not None:
            ok = np.isfinite(ytrue[:, k])
            if ok.sum() >= 0.9 * len(st):
                tsteps = {round(s.t_start, 3): s for s in P.axis_steps(axis, t[ok], v[ok, idx[rname]], ytrue[ok, k], spec,
                                                                        ss_window=ss_window, ends=ends)}
        for s in steps:
            if not P.judged(s):
                continue
            misses = P.evaluate([s], spec)
            gt = tsteps.get(round(s.t_start, 3))
            ess_truth = gt.ess if gt is not None else None
            lines = []
            for m in misses:
                m = P.Miss(m.axis, s.t_start - t0, m.criterion, m.value, m.limit, m.band_pct)  # time on the profile
                line = str(m)
                if m.criterion == "ess_deg":
                    line += f" (estimate; vs ground truth {_fmt(ess_truth, '+.3f')} deg)" if ess_truth is not None else " (estimate)"
                lines.append(line)
            out["steps"].append({**s.as_dict(), "t_profile": s.t_start - t0, "ess_truth": ess_truth, "misses": lines})
            out["misses"] += lines
        for c in P.axis_coupling(axis, t, v[:, idx[rname]], v[:, idx[mname]], changes):
            lines = [str(P.Miss(m.axis, c.t_start - t0, m.criterion, m.value, m.limit, cause=m.cause))
                     for m in P.evaluate_coupling([c], spec)]
            out["coupling"].append({**c.as_dict(), "t_profile": c.t_start - t0, "misses": lines})
            out["misses"] += lines
    out["coupling"].sort(key=lambda c: (c["t_start"], AXES.index(c["axis"])))
    return out


def check_name(spec: P.PerfSpec, axis: str) -> str:
    """The review check of one judged axis: 'spec pitch: every step meets spec_default.yaml' (the
    reason of a failed one gives each value against its limit)."""
    return f"spec {axis}: every step meets {Path(spec.source).name if spec.source else 'the spec'}"


def checks(res: dict[str, Any]) -> list[tuple[str, bool, str]]:
    """(name, passed, reason) per axis the results' spec (``res['spec']``, :func:`analyse`) judges:
    every step of it meets the spec, at least one step was flown, and none of the profile's
    planned steps of it is missing. [] without a spec."""
    sr = res.get("spec")
    if not sr:
        return []
    spec = P.spec_from_dict(sr["spec"], sr.get("file", ""))
    missing = (res.get("profile_steps") or {}).get("missing") or []
    out = []
    for axis in spec.axes:
        steps = [s for s in sr.get("steps", []) if s["axis"] == axis]
        parts = [m for s in steps for m in s["misses"]]
        parts += [m for c in sr.get("coupling", []) if c["axis"] == axis for m in c["misses"]]
        parts += [f"{axis} step at {m['t']:g} s: " + ("cut short" if m["why"] == "cut short" else "not flown")
                  for m in missing if m["axis"] == axis]
        if not steps and not parts:
            parts.append(f"no {axis} reference step recorded (pid_state's {axis}.reference / .measurement)")
        out.append((check_name(spec, axis), not parts, "; ".join(parts)))
    return out


def notes(res: dict[str, Any]) -> list[str]:
    """The note of a spec review (what a bag cannot show); [] without a spec."""
    if not res.get("spec"):
        return []
    return ["spec: gain_margin_db / phase_margin_deg are not judged from a recorded run (tune checks them on the "
            "linearisation); steps measured on the estimate (pid_state), e_ss against ground truth beside it"]


def summary_lines(sr: dict[str, Any] | None) -> list[str]:
    """The report's 'Spec' section (markdown lines; [] without a spec)."""
    if not sr:
        return []
    L = ["", f"## Spec ({sr.get('file') or 'built in'})", "",
         "Measured on the attitude the controller saw (pid_state measurement = the estimate), each into the spec's band; "
         "e_ss vs ground truth also holds the estimator's bias. t: s from the profile's start.", "",
         "| axis | t (s) | ref (deg) | overshoot (%) | settling (s) | e_ss estimate (deg) | e_ss ground truth (deg) | missed |",
         "|---|---|---|---|---|---|---|---|"]
    for s in sr["steps"]:
        L.append(f"| {s['axis']} | {_fmt(s['t_profile'], '.1f')} | {_fmt(s['ref_before'], '+.1f')} -> {_fmt(s['ref'], '+.1f')} | "
                 f"{_fmt(s['overshoot_pct'], '.1f')} | {_fmt(s['settling_time'], '.2f')} | {_fmt(s['ess'], '+.3f')} | "
                 f"{_fmt(s['ess_truth'], '+.3f')} | {'; '.join(m.split(': ', 1)[1] for m in s['misses']) or 'none'} |")
    L += coupling_lines(sr)
    return L


def coupling_lines(sr: dict[str, Any]) -> list[str]:
    """The 'coupling' table of the spec section: per step of other axes, the peak deviation of each
    held axis from its reference (deg) over that step's window, against ``coupling_deg`` if given."""
    rows = sr.get("coupling") or []
    if not rows:
        return []
    lim = {a: b.get("coupling_deg") for a, b in (sr.get("spec") or {}).items() if isinstance(b, dict)}
    L = ["", "Coupling: a held axis' peak deviation from its reference while other axes step (until the next reference "
         "change of any axis; a step's own criteria above end there too). Judged only against a spec's coupling_deg.", "",
         "| axis (held) | stepped | t (s) | held ref (deg) | peak deviation (deg) | limit (deg) |", "|---|---|---|---|---|---|"]
    for c in rows:
        L.append(f"| {c['axis']} | {c['cause']} | {_fmt(c['t_profile'], '.1f')} | {_fmt(c['ref'], '+.1f')} | "
                 f"{_fmt(c['peak_dev'], '.2f')} | {_fmt(lim.get(c['axis']), 'g')} |")
    return L
