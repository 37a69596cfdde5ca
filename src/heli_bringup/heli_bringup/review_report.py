"""The review's verdict and report: the checks of an analysed run (review_analysis.Results),
the notes they rest on, the '[review] ...' lines and summary.md.

    ok, why = checks(res, max_ess_deg, max_rms_deg)   # criterion -> pass; criterion -> reason
    lines = verdict_lines(res)                         # after res["checks"] / ["reasons"] / ["notes"]
    md = summary_md(res, figures, ok, why)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from heli_bringup import joint_reference, spec_review
from heli_bringup.review_analysis import HW_START_S, TAIL_SAMPLES, Results, duration_tolerance
from heli_bringup.review_load import A
from heli_msgs_py import topics as T


def _f(v: Any, fmt: str = ".3f") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def _longest(lp: dict[str, Any]) -> str:
    """' (longest X s, ending at Y s)' of the loop's longest stamp gap, '' without one."""
    g = lp.get("longest_stamp_gap")
    return f" (longest {g['s']:.2f} s of sample stamps, ending {g['at_s']:.1f} s after the first)" if g else ""


def checks(res: Results, max_ess_deg: float, max_rms_deg: float, rate_hz: float = 50.0) -> tuple[dict[str, bool], dict[str, str]]:
    """Pass/fail of the issue's criteria (absent data -> not in the dict), and the reason of
    every failed one."""
    out: dict[str, bool] = {}
    why: dict[str, str] = {}

    def check(name: str, ok: bool, reason: str) -> None:
        out[name] = bool(ok)
        if not ok:
            why[name] = reason

    ig = res.get("integrity", {})
    check("bag readable", not ig.get("read_error") and ig.get("messages", 0) > 0,
          ig.get("read_error") or "no messages in the bag")
    check("sensor samples recorded", res.get("samples", 0) > 0, f"no {A(T.IMU_RAW)} samples in the bag")
    if ig.get("planned_s"):
        planned, covered = ig["planned_s"], ig.get("covered_s", 0.0)
        tol = duration_tolerance(planned, ig.get("clock", "sim"), rate_hz)
        check("run covers its planned duration", covered >= planned - tol,
              f"run cut short: sensor stamps span {covered:.2f} s of the {planned:g} s planned")
    rec = ig.get("recorder")
    if rec is not None:
        problems = "; ".join(rec.get("problems") or []) or "see the recorder's health record"
        check("no samples lost before the bag", not rec.get("lost_total") and not rec.get("several_writers"),
              f"recorder: {problems}")
        closed = bool(rec.get("closed")) and not rec.get("write_error")
        check("bag closed by the recorder", closed,
              f"recorder: {rec['write_error']}" if rec.get("write_error")
              else "the recorder did not close the bag (killed?): messages after its last flush are missing")
    if not res.get("samples"):
        return out, why  # nothing recorded: "finite", "no ERROR", "zero missed" would pass on no data
    nf = ig.get("nonfinite") or {}
    check("all values finite", not nf and not ig.get("undecodable"),
          "non-finite values: " + ", ".join(f"{t} {n} samples" for t, n in nf.items()) if nf
          else f"{ig.get('undecodable')} messages do not decode as their type")
    errs = ig.get("diagnostics_errors") or []
    check("no node ERROR in /diagnostics", not errs,
          "; ".join(f"{e['name']}: ERROR x{e['count']} from {e['first_s']:.1f} s: {e['message']}" for e in errs))
    check("one sensor source", not ig.get("duplicate_samples"),
          f"{ig.get('duplicate_samples')} repeated {A(T.IMU_RAW)} stamps: two sources (another graph in this ROS domain) "
          "or a restarted plant")
    steady = [s for s in res["steps"] if s["steady"]]
    prof = res.get("profile_steps") or {}
    missing = prof.get("missing") or []
    if steady or missing:
        name = f"every step: abs(e_ss) < {max_ess_deg} deg"
        bad = [s for s in steady if not abs(s["ess"]) < max_ess_deg]
        out[name] = not bad and not missing
        parts = []
        if missing:  # the criterion says nothing about steps that never happened: they fail it
            parts.append(f"{len(missing)} of {prof['profile']}'s {len(prof['planned'])} planned steps not flown: "
                         + ", ".join(f"{m['axis']} at {m['t']:g} s" + (" (cut short)" if m["why"] == "cut short" else "")
                                     for m in missing))
        if bad:
            exc = res.get("excitation")
            parts.append(", ".join(f"{s['axis']} #{s['index']} at {s['t_start']:.1f} s: e_ss {_f(s['ess'], '+.3f')} deg" for s in bad)
                         + (f" (excitation '{exc}' was on: the input is disturbed by design)" if exc and exc != "none" else ""))
        if parts:
            why[name] = "; ".join(parts)
    cekf = res["estimator"].get("cekf")
    if cekf and cekf["angle"]["rms"] is not None:
        out[f"estimator RMS < {max_rms_deg} deg"] = cekf["angle"]["rms"] < max_rms_deg
    if "missed_samples" in res["loop"]:
        lp = res["loop"]
        check("zero missed samples", lp["missed_samples"] == 0,
              f"{lp['missed_samples']} missed: {lp.get('sample_gaps', 0)} stamp gaps{_longest(lp)}, "
              f"{lp.get('unanswered_samples', 0)} unanswered, "
              f"{lp.get('late_commands', 0)} late commands")
        if ig.get("clock") == "wall" and ig.get("planned_s") and "answered_until_s" in ig:
            # hardware: the launcher stops the controller first, --duration after the interface
            # started publishing; the recorder may have missed the first samples (discovery)
            need = ig["planned_s"] - HW_START_S
            check("controller answered to the end", ig["answered_until_s"] >= need,
                  f"last command {ig['answered_until_s']:.1f} s after the first sample (at least {need:.1f} s)")
        if ig.get("clock") == "sim" and "command_tail_s" in lp:
            # simulation: the plant stops at the scenario's end, so the controller answers up to
            # the last samples; a controller that stopped early leaves samples unanswered at the end
            tail_max = TAIL_SAMPLES / rate_hz
            check("controller answered to the end", lp["command_tail_s"] <= tail_max + 1e-9,
                  f"last command {lp['command_tail_s']:.2f} s before the last sample (at most {tail_max:.2f} s)")
    for name, ok, reason in spec_review.checks(res):  # review --spec (issue 24): one per judged axis
        check(name, ok, reason)
    for name, ok in out.items():
        if not ok and name not in why:
            why[name] = "criterion not met (see the tables)"
    return out, why


def notes(res: Results) -> list[str]:
    """What the checks rest on that the reader must know: no planned duration in the bag (the
    windows then end at the last sample), ERRORs after the planned end (expected: the design
    stops the graph there), with their time."""
    ig = res.get("integrity") or {}
    out = [n] if (n := joint_reference.note(res.get("vs_joints"))) else []
    if not ig.get("planned_s") and res.get("samples"):
        out.append("no planned duration in the bag (the recorder's planned_duration is 0, or no health record): node ERRORs "
                   "are counted to the last sample and the profile's steps over the recorded span only (review --duration S)")
    for e in ig.get("errors_after_end") or []:
        when = "planned end" if ig.get("planned_s") else "last sample"
        what = "expected (the graph is stopped there)" if ig.get("planned_s") else "not checked"
        out.append(f"after the {when}, {what}: {e['name']}: ERROR x{e['count']} from {e['after_end_s']:.2f} s after it: {e['message']}")
    return out + spec_review.notes(res)


def verdict_lines(res: Results) -> list[str]:
    """'[review] PASS  name' / '[review] FAIL  name: reason' for every check, the notes
    ('[review] NOTE  ...'), then the verdict."""
    reasons = res.get("reasons", {})
    lines = [f"[review] {'PASS' if ok else 'FAIL'}  {k}" + (f": {reasons[k]}" if not ok and k in reasons else "")
             for k, ok in res["checks"].items()]
    lines += [f"[review] NOTE  {n}" for n in res.get("notes") or []]
    lines.append(f"[review] {'PASS' if res['checks'] and all(res['checks'].values()) else 'FAIL'}: "
                 f"{sum(res['checks'].values())} of {len(res['checks'])} checks passed")
    return lines


def summary_md(res: Results, figs: list[str], ok: dict[str, bool], reasons: dict[str, str] | None = None) -> str:
    """The markdown report."""
    reasons = reasons or {}
    L = ["# heli rig run review", "", f"- bag: `{res['bag']}`" + ("" if res["bag_closed"] else " (no metadata.yaml: read from the .mcap)")]
    if "sim_duration_s" in res:
        L.append(f"- samples: {res['samples']} over {res['sim_duration_s']:.2f} s (sensor stamps)")
    L.append(f"- step response from: {res.get('response_source', '—')}")
    L.append(f"- verdict: **{'PASS' if ok and all(ok.values()) else 'FAIL'}**")
    L += ["", "## Checks", "", "| criterion | result | reason |", "|---|---|---|"]
    L += [f"| {k} | {'PASS' if v else 'FAIL'} | {'' if v else reasons.get(k, '').replace('|', '/')} |" for k, v in ok.items()]
    if res.get("notes"):
        L += [""] + [f"- note: {n}" for n in res["notes"]]
    L += ["", "## Reference steps (thesis 2.7)", "",
          "| axis | # | t (s) | ref before → ref (deg) | e_ss (deg) | overshoot (deg) | overshoot (%) | "
          f"settling {_f(100 * res.get('settling_band', 0.05), 'g')} % (s) | "
          "effort RMS (U) | effort TV (U) |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for s in res["steps"]:
        L.append(f"| {s['axis']} | {s['index']} | {_f(s['t_start'], '.2f')} | {_f(s['ref_before'], '.2f')} → {_f(s['ref'], '.2f')} | "
                 f"{_f(s['ess'])}{'' if s['steady'] else ' (short)'} | {_f(s['overshoot'])} | {_f(s['overshoot_pct'], '.1f')} | "
                 f"{_f(s['settling_time'], '.2f')} | {_f(s.get('effort_rms'), '.4f')} | {_f(s.get('effort_tv'))} |")
    L += ["", "Row 0 of each axis is the hold from the start to its first reference change (no step: e_ss only). "
          f"e_ss = ref - y_ss, y_ss the mean of the segment's last {_f(res.get('ss_window_s'), 'g')} s; overshoot "
          f"beyond y_ss; settling into +-{_f(100 * res.get('settling_band', 0.05), 'g')} % of the step. "
          "Effort: the input the axis drives "
          "(roll U_lat, pitch U_lon, yaw U_ped: the dimensionless model input U, limits in "
          "heli_msgs_py/config/actuator_limits.yaml): "
          "RMS over the segment and total variation sum |u[k] - u[k-1]| (servo travel)."]
    L += spec_review.summary_lines(res.get("spec"))
    L += ["", "## Estimators vs ground truth (deg)", ""]
    et = res.get("estimator_type")
    label = {"cekf": f"estimator ({et or 'type not in /diagnostics'})", "cekf_rpy": f"estimator rpy ({et or '?'})"}
    L += [f"{label['cekf']}: the estimator node's attitude ({A(T.ATTITUDE)}; metrics.json key 'cekf'), "
          f"{label['cekf_rpy']}: its roll/pitch/yaw ({A(T.ATTITUDE_RPY)}; key 'cekf_rpy'), triad: accelerometer + magnetometer only "
          f"({A(T.TRIAD_RPY)}), gyro_only: integrated rates ({A(T.GYRO_RPY)}, or computed here from "
          f"{A(T.IMU_RAW)} when not recorded). angle: the rotation between estimate and truth; n: samples compared.", ""]
    L += ["| estimator | quantity | RMS (deg) | max (deg) | n |", "|---|---|---|---|---|"]
    for name, d in res["estimator"].items():
        for q, st in d.items():
            if isinstance(st, dict):
                L.append(f"| {label.get(name, name)} | {q} | {_f(st['rms'])} | {_f(st['max'])} | {st['n']} |")
    L += joint_reference.summary_lines(res.get("vs_joints"))
    lp = res["loop"]
    L += ["", "## Loop", ""]
    if "latency_ms" in lp:
        la = lp["latency_ms"]
        L.append(f"- sensor-to-command latency (DDS send times): p50 {_f(la['p50'])} ms, p99 {_f(la['p99'])} ms, "
                 f"max {_f(la['max'])} ms over {la['n']} commands")
        L.append(f"- commands sent after the next sample: {lp['late_commands']}; samples never answered: {lp['unanswered_samples']}")
    L.append(f"- sensor stamp gaps (missing samples): {lp.get('sample_gaps', '—')}; misses reported in /diagnostics: "
             f"{format_misses(lp['reported_misses'])}")
    L.append(f"- missed samples (gaps + unanswered + late, from the loop's first answered sample): {lp['missed_samples']}")
    L += ["", "## Messages", "", "| topic | messages |", "|---|---|"]
    L += [f"| {k} | {v} |" for k, v in res["message_counts"].items()]
    L += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figs]
    if res.get("unwritten"):
        L += ["", "Not written: " + "; ".join(f"{k}: {v}" for k, v in res["unwritten"].items())]
    return "\n".join(L) + "\n"


def format_misses(misses: dict[str, int]) -> str:
    """'plant: plant: misses' -> 'misses 0 (plant: plant)', joined; 'none reported' when empty."""
    if not misses:
        return "none reported"
    parts = []
    for key, n in misses.items():
        who, _, what = key.rpartition(": ")
        parts.append(f"{what} {n}" + (f" ({who})" if who else ""))
    return ", ".join(parts)


def _clean(x: Any) -> Any:
    """JSON-ready copy: nan/inf -> None, numpy scalars -> Python."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    return x



def unwritten_lines(res: Results) -> list[str]:
    """'[review] NOT WRITTEN  file: why' for every output the review could not write ([] if none)."""
    return [f"[review] NOT WRITTEN  {name}: {why}" for name, why in (res.get("unwritten") or {}).items()]

