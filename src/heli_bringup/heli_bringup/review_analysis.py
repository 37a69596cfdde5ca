"""The review's second stage: a loaded Run's figures of merit (no rclpy, no plotting).

    res = analyse(run)   # Results (a JSON-ready TypedDict: the keys of metrics.json)

- per reference step and axis the criteria of thesis 2.7 (steady-state error, overshoot,
  5 % settling time; metrics.step_metrics) from pid_state's ``<axis>.reference`` and the
  response (ground_truth when recorded, else pid_state's ``<axis>.measurement``), and the
  built-in reference profile's planned steps matched to them;
- estimator error against ground_truth by stamp (rotation angle RMS / max, deg; and per
  Euler axis for the estimator node's attitude, TRIAD imu/rpy/raw and gyro-only imu/rpy/gyro);
- loop figures: sensor-to-command latency (send time of actuator_cmd stamped k minus send
  time of imu/data_raw stamped k: the DDS source timestamps the recorder stores as MCAP
  publish_time, wall clock, so the recorder's own delays do not count); missed samples =
  sample-stamp gaps + samples never answered + commands sent after the next sample, counted
  from the first answered sample (the loop closed); the misses the plant / interface count in
  /diagnostics (cumulative, start-up included) are reported beside it;
- the bag's integrity: length against the plan, the recorder's health record, non-finite
  values, node ERRORs in /diagnostics, repeated sensor stamps.
Angles in deg, times in s, latency in ms.
"""

from __future__ import annotations

from typing import Any, TypedDict

import numpy as np

from heli_bringup import joint_reference, spec_review
from heli_bringup import metrics as M
from heli_bringup.graph import SINGLE_SOURCE
from heli_bringup.recorder_health import foreign_recorder
from heli_bringup.review_load import A, Run, estimator_type, seconds, status_value, truth_rpy
from heli_controller.driver import AXIS_CHANNEL
from heli_msgs_py import topics as T
from heli_msgs_py.channels import ACTUATOR_CHANNELS, AXES
from heli_msgs_py.quaternion import angle_between, to_euler_zyx
from heli_msgs_py.units import DEG_PER_RAD, wrap_angle

ERROR_LEVEL = 2  # diagnostic_msgs/DiagnosticStatus.ERROR (STALE = 3 counts too)
HW_START_S = 1.0  # hardware: s of the planned run the bag may lack at the start (the recorder's discovery)
TAIL_SAMPLES = 5  # simulation: samples after the controller's last answer still counted as the run's end
STEP_MATCH_S = 0.5  # s: a detected reference change this close to a profile step time is that step
WALL_CLOCK_NS = 1_000_000_000 * 86_400 * 365  # stamps beyond a year: wall clock (hardware), not sim time


class ProfileSteps(TypedDict):
    """The reference profile's planned steps (axis, t s) and those not flown to steady state."""

    profile: str
    planned: list[dict[str, Any]]
    missing: list[dict[str, Any]]
    basis: str
    horizon_s: float


class Latency(TypedDict):
    """Sensor-to-command latency, ms (p50 / p99 / max None without commands)."""

    n: int
    p50: float | None
    p99: float | None
    max: float | None


class Loop(TypedDict, total=False):
    """Loop figures; the command figures only when both samples and commands were recorded."""

    commands: int
    latency_ms: Latency
    late_commands: int
    unanswered_samples: int
    command_tail_s: float
    sample_gaps: int
    longest_stamp_gap: dict[str, float]  # only when samples are missing: {"s": length, "at_s": where it ends}
    reported_misses: dict[str, int]
    missed_samples: int


class ErrorWindow(TypedDict):
    """Where the node-ERROR window ends (s after the first sample; None: never reached) and why."""

    end_s: float | None
    basis: str


class Integrity(TypedDict, total=False):
    """Is the bag a whole, honest record of the run (see :func:`integrity`)."""

    read_error: str
    messages: int
    undecodable: int
    nonfinite: dict[str, int]
    recorder: dict[str, Any]
    planned_s: float | None
    covered_s: float
    clock: str  # "sim" or "wall"
    duplicate_samples: int
    answered_until_s: float
    error_window: ErrorWindow
    diagnostics_errors: list[dict[str, Any]]
    errors_after_end: list[dict[str, Any]]


class Results(TypedDict, total=False):
    """All figures of the report (metrics.json's keys); review.review adds the verdict keys."""

    bag: str
    bag_closed: bool
    message_counts: dict[str, int]
    samples: int
    sim_duration_s: float
    response_source: str
    steps: list[dict[str, Any]]  # metrics.StepMetrics.as_dict()
    profile_steps: ProfileSteps | None
    ss_window_s: float
    settling_band: float
    estimator: dict[str, dict[str, Any]]  # name -> quantity -> metrics.ErrorStats.as_dict()
    vs_joints: dict[str, Any] | None  # joint_reference.score
    estimator_type: str | None
    excitation: str | None
    loop: Loop
    integrity: Integrity
    spec: dict[str, Any]  # with a spec (review --spec): heli_bringup.spec_review.analyse
    # added by review.review (heli_bringup.review_report):
    checks: dict[str, bool]
    reasons: dict[str, str]
    failures: list[str]
    notes: list[str]
    figures: list[str]
    unwritten: dict[str, str]
    compare: dict[str, str]


def analyse(run: Run, ss_window: float = 1.0, band: float = 0.05, rate_hz: float = 50.0, skip_s: float = 0.0,
            planned_s: float | None = None, spec: Any = None) -> Results:
    """All figures of the report (angles in deg, times in s, latency in ms).
    ``planned_s``: the run's planned length (default: the recorder's health record's). ``spec``:
    a perf_spec.PerfSpec whose figures go under 'spec' (heli_bringup.spec_review)."""
    out: Results = {"bag": str(run.bag), "bag_closed": run.closed, "message_counts": dict(sorted(run.counts.items()))}
    imu = run.series.get(A(T.IMU_RAW))
    if imu and len(imu):
        st, _, _ = imu.arrays()
        out["samples"] = len(imu)
        out["sim_duration_s"] = float((st.max() - st.min()) * 1e-9)
    tr = truth_rpy(run)
    ps = run.series.get(A(T.PID_STATE))
    if ps and len(ps):
        out["response_source"], steps = step_results(run, tr, ss_window, band)
    else:
        steps = []
    out["steps"] = steps
    if ps and len(ps):
        out["profile_steps"] = profile_steps(run, steps, float(seconds(ps.arrays()[0]).min()), planned_duration(run, planned_s),
                                             ss_window)
    out["ss_window_s"], out["settling_band"] = ss_window, band
    if spec is not None:  # issue 24: the spec's criteria on the estimate, e_ss vs ground truth beside
        out["spec"] = spec_review.analyse(ps, tr, spec, ss_window)
    out["estimator"] = estimator_errors(run, tr, skip_s)
    out["vs_joints"] = joint_reference.score(run, skip_s)  # issue 23: None without joint_states
    out["estimator_type"] = estimator_type(run)
    out["excitation"] = status_value(run, "excitation")
    out["loop"] = loop_figures(run, rate_hz)
    out["integrity"] = integrity(run, rate_hz, planned_s)
    return out


def step_results(run: Run, tr: tuple[np.ndarray, np.ndarray] | None, ss_window: float = 1.0,
                 band: float = 0.05) -> tuple[str, list[dict[str, Any]]]:
    """(response source, thesis 2.7 criteria of every reference segment of every axis) from
    pid_state; the response is ground truth where it covers 90 % of pid_state's stamps."""
    ps = run.series[A(T.PID_STATE)]
    pst, _, pv = ps.arrays()
    idx = {n: i for i, n in enumerate(ps.names)}
    t = seconds(pst)
    source = "pid_state measurement"
    ytrue = None
    sel = np.arange(pst.size)
    if tr is not None:
        ia, ib = M.match_stamps(pst, tr[0])
        if ia.size >= 0.9 * pst.size:
            sel, ytrue = ia, tr[1][ib]
            source = "ground_truth"
    u_cmd = _commands_at(run, pst[sel])  # (n, 4) actuator_cmd answering each sample (nan: none recorded)
    steps: list[dict[str, Any]] = []
    for k, axis in enumerate(AXES):
        rname, mname = f"{axis}.reference", f"{axis}.measurement"
        if rname not in idx:
            continue
        if ytrue is not None:
            y = ytrue[:, k]
        elif mname in idx:
            y = pv[:, idx[mname]]
        else:
            continue
        u = u_cmd[:, AXIS_CHANNEL[axis]] if u_cmd is not None else None
        for sm in M.axis_steps(axis, t[sel], pv[sel, idx[rname]], y, u, ss_window=ss_window, band=band):
            steps.append(sm.as_dict())
    return source, steps


def estimator_errors(run: Run, tr: tuple[np.ndarray, np.ndarray] | None, skip_s: float = 0.0) -> dict[str, dict[str, Any]]:
    """Error against ground truth (deg) from ``skip_s`` after its first stamp: 'cekf' (the
    estimator node's attitude: rotation angle and per Euler axis, whatever filter it ran),
    'cekf_rpy', 'triad', 'gyro_only' (per axis and all_axes_rms); {} without ground truth."""
    est: dict[str, dict[str, Any]] = {}
    if tr is None:
        return est
    gst, _, gq = run.series[A(T.GROUND_TRUTH)].arrays()
    gq = gq / np.linalg.norm(gq, axis=1, keepdims=True)
    t0 = gst.min() + int(skip_s * 1e9)
    att = run.series.get(A(T.ATTITUDE))
    if att and len(att):
        ast, _, aq = att.arrays()
        ia, ib = M.match_stamps(ast, gst)
        ok = ast[ia] >= t0
        ia, ib = ia[ok], ib[ok]
        aqn = aq[ia] / np.linalg.norm(aq[ia], axis=1, keepdims=True)
        ang = angle_between(aqn, gq[ib]) * DEG_PER_RAD
        e_rpy = wrap_angle(to_euler_zyx(aqn, check=False) - tr[1][ib]) * DEG_PER_RAD
        est["cekf"] = {"angle": M.error_stats(ang).as_dict(),
                       **{axis: M.error_stats(e_rpy[:, k]).as_dict() for k, axis in enumerate(AXES)}}
    for name, topic in (("cekf_rpy", T.ATTITUDE_RPY), ("triad", T.TRIAD_RPY), ("gyro_only", T.GYRO_RPY)):
        s = run.series.get(A(topic))
        if not s or not len(s):
            continue
        sst, _, sv = s.arrays()
        ia, ib = M.match_stamps(sst, gst)
        ok = sst[ia] >= t0
        e = wrap_angle(sv[ia[ok]] - tr[1][ib[ok]]) * DEG_PER_RAD
        est[name] = {axis: M.error_stats(e[:, k]).as_dict() for k, axis in enumerate(AXES)}
        est[name]["all_axes_rms"] = float(np.sqrt(np.mean(e**2))) if e.size else None
    return est


def loop_figures(run: Run, rate_hz: float = 50.0) -> Loop:
    """Latency, late / unanswered samples, stamp gaps, the sources' own miss counters."""
    loop: Loop = {}
    imu = run.series.get(A(T.IMU_RAW))
    cmd = run.series.get(A(T.ACTUATOR_CMD))
    if imu and len(imu) and cmd and len(cmd):
        sst, sl, _ = imu.arrays()
        cst, cl, _ = cmd.arrays()
        lat = M.latencies(cst, cl, sst, sl) * 1e3
        loop["commands"] = len(cmd)
        loop["latency_ms"] = {"n": int(lat.size), "p50": M.percentile(lat, 50), "p99": M.percentile(lat, 99),
                              "max": float(lat.max()) if lat.size else None}
        loop["late_commands"] = M.late_commands(cst, cl, sst, sl)
        loop["unanswered_samples"] = M.unanswered(sst, cst)
        loop["command_tail_s"] = M.command_tail(sst, cst)
    if imu and len(imu):
        loop["sample_gaps"] = M.stamp_gaps(imu.arrays()[0], 1e9 / rate_hz)
        gap = M.longest_stamp_gap(imu.arrays()[0], 1e9 / rate_hz) if loop["sample_gaps"] else None
        if gap is not None:  # a link cut or a lost stretch of samples, named with its length
            loop["longest_stamp_gap"] = {"s": gap[0], "at_s": gap[1]}
    loop["reported_misses"] = reported_misses(run)
    # missed = samples lost (stamp gaps) + samples the loop did not answer once it was closed
    # (no command stamped with them, or the command recorded after the next sample). The
    # source's own counters (cumulative, including before the graph was connected) are
    # reported next to it, not added.
    loop["missed_samples"] = int(loop.get("sample_gaps", 0) + loop.get("unanswered_samples", 0) + loop.get("late_commands", 0))
    return loop


def profile_steps(run: Run, steps: list[dict[str, Any]], t_profile0: float, planned_s: float | None,
                  ss_window: float) -> ProfileSteps | None:
    """The steps the run's reference profile (pid_node's ``profile`` in /diagnostics,
    heli_controller.profiles) plans within its planned duration (those with their steady-state
    window before the planned end), each matched to a recorded step of that axis (reference
    change within STEP_MATCH_S of the profile time, timed from the first pid_state sample, where
    the profile starts); ``missing``: planned steps not flown to their steady state. Without a
    planned duration: the steps within the recorded pid_state span (``basis`` says so). None
    for a profile that is not a built-in step profile (topic, unknown)."""
    from heli_controller.profiles import PROFILES

    name = status_value(run, "profile") or status_value(run, "reference.profile")
    prof = PROFILES.get(name or "")
    if prof is None:
        return None
    recorded = [s for s in steps if s["index"] >= 1]
    span = max((s["t_end"] for s in steps), default=t_profile0) - t_profile0
    horizon, basis = (planned_s, "planned duration") if planned_s else (span, "recorded span (no planned duration in the bag)")
    planned, missing = [], []
    for k, axis in enumerate(AXES):
        for ts in prof.step_times(k):
            if ts + ss_window > horizon + 1e-9:
                continue
            planned.append({"axis": axis, "t": ts})
            hit = [s for s in recorded if s["axis"] == axis and abs(s["t_start"] - t_profile0 - ts) <= STEP_MATCH_S]
            if not hit or not any(s["steady"] for s in hit):
                missing.append({"axis": axis, "t": ts, "why": "cut short" if hit else "not flown"})
    return {"profile": name, "planned": planned, "missing": missing, "basis": basis, "horizon_s": horizon}


def _commands_at(run: Run, stamps_ns: np.ndarray) -> np.ndarray | None:
    """actuator_cmd positions (U_col, U_lat, U_lon, U_ped) stamped with each of ``stamps_ns``
    (the command answering that sample; nan where none was recorded), or None without commands."""
    cmd = run.series.get(A(T.ACTUATOR_CMD))
    if not cmd or not len(cmd):
        return None
    cst, _, cv = cmd.arrays()
    out = np.full((len(stamps_ns), len(ACTUATOR_CHANNELS)), np.nan)
    ia, ib = M.match_stamps(stamps_ns, cst)
    out[ia] = cv[ib, : len(ACTUATOR_CHANNELS)]
    return out


def planned_duration(run: Run, planned_s: float | None = None) -> float | None:
    """The run's planned length (s): ``planned_s`` if given, else the recorder's health
    record's planned_duration_s (launch_rig passes --duration to the recorder); None if unknown."""
    h = run.health
    if planned_s is None and h is not None and float(h.get("planned_duration_s") or 0.0) > 0.0:
        planned_s = float(h["planned_duration_s"])
    return planned_s if planned_s and planned_s > 0 else None




def integrity(run: Run, rate_hz: float = 50.0, planned_s: float | None = None) -> Integrity:
    """Is the bag a whole, honest record of the run? Length against the plan, what the
    recorder reported (losses, write failure, closing), non-finite values, node ERRORs in
    /diagnostics while samples flowed, repeated sensor stamps (two sources)."""
    h = run.health
    out: Integrity = {"read_error": run.read_error, "messages": int(sum(v for k, v in run.counts.items() if not k.startswith("<"))),
                           "undecodable": int(run.counts.get("<undecodable>", 0)), "nonfinite": dict(sorted(run.nonfinite.items()))}
    if h is not None:
        out["recorder"] = {k: h.get(k) for k in ("level", "problems", "lost_total", "write_error", "closed", "planned_duration_s")}
        multi = {t: d.get("max_writers", 0) for t, d in (h.get("topics") or {}).items()
                 if t in SINGLE_SOURCE and d.get("max_writers", 0) > 1}
        out["recorder"]["several_writers"] = multi
    out["planned_s"] = planned_duration(run, planned_s)
    imu = run.series.get(A(T.IMU_RAW))
    if imu and len(imu):
        st, lg, _ = imu.arrays()
        out["covered_s"] = float((st.max() - st.min()) * 1e-9)
        out["clock"] = "wall" if st.min() > WALL_CLOCK_NS else "sim"
        out["duplicate_samples"] = int(st.size - np.unique(st).size)
        t0, t1 = int(lg.min()), int(lg.max())
    else:
        out["covered_s"] = 0.0
        out["clock"] = "sim"
        out["duplicate_samples"] = 0
        t0, t1 = 0, -1
    # node ERRORs from the first sample (before it nodes wait for their inputs) to the run's
    # planned end (the recorder's planned_duration), not to the last sample: a run cut short
    # (a link loss ends the samples and the commands) keeps its ERRORs. After the planned end
    # the design stops the graph: in simulation the plant stops at end_time (the other nodes
    # then truthfully report their inputs gone); on hardware the launcher stops the controller
    # first and the interface latches its fail-safe while it still samples. Those ERRORs are
    # listed as expected, with their time. Without a planned duration the window ends at the
    # last sample (the last command on hardware), flagged.
    cmd = run.series.get(A(T.ACTUATOR_CMD))
    planned = out["planned_s"]
    t_last = t1
    if out["clock"] == "wall" and cmd and len(cmd) and t1 >= t0:
        t_last = min(t1, int(max(cmd.log)))
        out["answered_until_s"] = (t_last - t0) * 1e-9
    if t1 < t0:
        window_end, basis = t1, "no samples"
    elif planned is None:
        window_end, basis = t_last, "last sample (no planned duration in the bag)"
    elif out["clock"] == "wall":
        if out.get("answered_until_s", 0.0) >= planned - HW_START_S:
            window_end, basis = t_last, "planned end (the controller was stopped at it)"
        else:
            window_end, basis = t0 + round(planned * 1e9), "planned end (the controller stopped before it)"
    elif out["covered_s"] >= planned - duration_tolerance(planned, "sim", rate_hz):
        window_end, basis = t1, "planned end (the plant stopped at its end_time)"
    else:
        window_end, basis = None, "planned end never reached (run cut short): every ERROR from the first sample counts"
    out["error_window"] = {"end_s": None if window_end is None or t1 < t0 else (window_end - t0) * 1e-9, "basis": basis}
    errs: dict[str, dict[str, Any]] = {}
    after: dict[str, dict[str, Any]] = {}
    own_recorder = (h or {}).get("node") or "recorder"  # another recorder's status is about its own bag
    for log_ns, statuses in run.diagnostics:
        if log_ns < t0 or t1 < t0:
            continue
        late = window_end is not None and log_ns > window_end
        for st_ in statuses:
            if st_["level"] < ERROR_LEVEL or foreign_recorder(st_["name"], st_["hardware_id"], own_recorder):
                continue
            key = st_["name"] or st_["hardware_id"]
            if late:
                e = after.setdefault(key, {"name": key, "count": 0, "after_end_s": (log_ns - window_end) * 1e-9,
                                           "message": st_["message"]})
            else:
                e = errs.setdefault(key, {"name": key, "count": 0, "first_s": (log_ns - t0) * 1e-9, "message": st_["message"]})
                e["last_s"] = (log_ns - t0) * 1e-9  # sim s of the last ERROR status in the window
            e["count"] += 1
    out["diagnostics_errors"] = list(errs.values())
    out["errors_after_end"] = list(after.values())
    return out



def duration_tolerance(planned_s: float, clock: str, rate_hz: float) -> float:
    """How much shorter than planned the sensor stamps may span (s): two sample periods in
    simulation (the plant stops exactly at end_time); on hardware (wall stamps) also the
    DDS discovery of the interface by the recorder vs the launcher, max(3 s, 5 %)."""
    tol = 2.0 / rate_hz
    if clock == "wall":
        tol += max(3.0, 0.05 * planned_s)
    return tol



def reported_misses(run: Run) -> dict[str, int]:
    """Largest value of every /diagnostics key mentioning 'miss' from the sensor source
    (plant or interface), keyed 'status name: key'."""
    best: dict[str, int] = {}
    for _log, statuses in run.diagnostics:
        for st in statuses:
            who = f"{st['name']} {st['hardware_id']}".lower()
            if not any(w in who for w in ("plant", "interface", "sim")):
                continue
            for k, v in st["values"].items():
                if "miss" not in k.lower():
                    continue
                try:
                    n = int(float(v))
                except ValueError:
                    continue
                key = f"{st['name']}: {k}"
                best[key] = max(best.get(key, 0), n)
    return best


def add_offline_gyro_only(run: Run, alignment_samples: int) -> bool:
    """Gyro-only attitude (cf. fig. 4.3) from the recorded imu/data_raw when the bag has no
    imu/rpy/gyro: heli_estimator's batch API in ``gyro_only`` mode on the same samples,
    aligned on the first ``alignment_samples`` (the rig held still, as in the scenario)."""
    imu = run.series.get(A(T.IMU_RAW))
    if A(T.GYRO_RPY) in run.series or not imu or len(imu) <= alignment_samples:
        return False
    from heli_estimator.batch import estimate

    st, _, v = imu.arrays()
    order = np.argsort(st, kind="stable")
    st, v = st[order], v[order]
    q, _ = estimate(st * 1e-9, v[:, 0:3], v[:, 3:6], None, mode="gyro_only", config={"alignment_samples": alignment_samples})
    s = run.series[A(T.GYRO_RPY)]
    s.stamp, s.log = st.tolist(), st.tolist()
    s.values = to_euler_zyx(q / np.linalg.norm(q, axis=1, keepdims=True), check=False).tolist()
    return True
