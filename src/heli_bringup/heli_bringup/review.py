"""review: offline report of a recorded run — `review BAG --out DIR`.

Reads a rosbag2 MCAP bag (closed, or without metadata.yaml after a SIGKILL), computes
- per reference step and axis the criteria of thesis 2.7 (steady-state error, overshoot,
  5 % settling time; metrics.step_metrics) from pid_state's ``<axis>.reference`` and the
  response (ground_truth when recorded, else pid_state's ``<axis>.measurement``);
- estimator error against ground_truth by stamp (rotation angle RMS / max, deg; and per
  Euler axis for CEKF attitude, TRIAD imu/rpy/raw and gyro-only imu/rpy/gyro);
- loop figures: sensor-to-command latency (send time of actuator_cmd stamped k minus send
  time of imu/data_raw stamped k: the DDS source timestamps the recorder stores as MCAP
  publish_time, wall clock, so the recorder's own delays do not count); missed samples = sample-stamp
  gaps + samples never answered + commands sent after the next sample, counted from
  the first answered sample (the loop closed); the misses the plant / interface count in
  /diagnostics (cumulative, start-up included) are reported beside it;
and writes DIR/summary.md, DIR/metrics.json and PNG plots in the spirit of figs.
4.13-4.16 (references, responses, rotor state, commands) and 4.3-4.5 (gyro-only vs TRIAD
vs CEKF vs truth). No rclpy: messages are decoded with the rosbags typestore.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from heli_bringup import bagio, joint_reference, recorder_health
from heli_bringup import metrics as M
from heli_bringup.graph import SINGLE_SOURCE
from heli_controller.driver import AXIS_CHANNEL
from heli_msgs_py import cli
from heli_msgs_py import topics as T
from heli_msgs_py.channels import ACTUATOR_CHANNELS, AXES
from heli_msgs_py.quaternion import angle_between, to_euler_zyx
from heli_msgs_py.units import DEG_PER_RAD, wrap_angle

A = T.absolute


@dataclass
class Series:
    """One topic's samples: header stamps (ns), send times (ns, DDS source timestamp =
    MCAP publish_time, wall clock), values (N, k)."""

    stamp: list[int] = field(default_factory=list)
    log: list[int] = field(default_factory=list)
    values: list[list[float]] = field(default_factory=list)
    names: list[str] = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(stamp ns int64, log ns int64, values float (N, k))."""
        v = np.asarray(self.values, dtype=float) if self.values else np.zeros((0, max(len(self.names), 1)))
        return np.asarray(self.stamp, dtype=np.int64), np.asarray(self.log, dtype=np.int64), v

    def __len__(self) -> int:
        return len(self.stamp)


@dataclass
class Run:
    """Everything the review needs from a bag."""

    bag: Path
    series: dict[str, Series] = field(default_factory=lambda: defaultdict(Series))
    counts: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    diagnostics: list[tuple[int, list[dict[str, Any]]]] = field(default_factory=list)
    clock_ns: list[int] = field(default_factory=list)
    closed: bool = True
    nonfinite: dict[str, int] = field(default_factory=lambda: defaultdict(int))  # samples with NaN/inf, left out
    health: dict[str, Any] | None = None  # the recorder's health record (recorder_health.read)
    read_error: str = ""  # why the bag could not be read (from its start)


def _stamp(h) -> int:
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)


def _vec(v) -> list[float]:
    return [float(v.x), float(v.y), float(v.z)]


def _total_messages(bag: Path) -> int | None:
    if not bagio.has_metadata(bag):
        return None
    import yaml

    meta = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())
    return int(meta["rosbag2_bagfile_information"]["message_count"])


SKIP = {A(T.MAG), A(T.IMU_DATA)}  # not needed by the report


def load(bag: str | Path, progress: bool | None = None, topics: list[str] | None = None) -> Run:
    """Decode the bag's messages (of ``topics``, default all) into per-topic series (tqdm bar on long bags)."""
    from tqdm import tqdm

    bag = Path(bag)
    run = Run(bag=bag, closed=bagio.has_metadata(bag), health=recorder_health.read(bag))
    try:
        total = _total_messages(bag)
    except Exception as e:  # a broken metadata.yaml: read the .mcap alone
        run.read_error = f"metadata.yaml unreadable: {e}"
        total = None
    files = bagio.mcap_files(bag)
    if not files:
        run.read_error = f"no .mcap file in {bag}"
        return run
    try:
        if files[0].stat().st_size < 8 or files[0].read_bytes()[:8] != bagio.MCAP_MAGIC:
            run.read_error = f"{files[0]} is not an MCAP file"
            return run
    except OSError as e:
        run.read_error = str(e)
        return run
    if progress is None:
        progress = sys.stderr.isatty() and (total is None or total > 20_000)
    bar = tqdm(total=total, unit="msg", desc="review", disable=not progress, file=sys.stderr)
    for topic, msgtype, log_ns, pub_ns, data in bagio.iter_raw(bag, topics):
        bar.update(1)
        run.counts[topic] += 1
        if topic in SKIP:
            continue
        try:
            m = bagio.deserialize(data, msgtype)
        except Exception:  # a message that does not decode is counted, not fatal
            run.counts["<undecodable>"] += 1
            continue
        s = run.series[topic]
        if msgtype == "rosgraph_msgs/msg/Clock":
            run.clock_ns.append(int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec))
            continue
        if msgtype == "diagnostic_msgs/msg/DiagnosticArray":
            run.diagnostics.append(
                (log_ns, [{"name": st.name, "hardware_id": st.hardware_id, "level": int(st.level), "message": st.message,
                           "values": {kv.key: kv.value for kv in st.values}} for st in m.status])
            )
            continue
        if msgtype == "sensor_msgs/msg/Imu":
            vals = _vec(m.angular_velocity) + _vec(m.linear_acceleration)
        elif msgtype == "geometry_msgs/msg/QuaternionStamped":
            q = m.quaternion
            vals = [float(q.w), float(q.x), float(q.y), float(q.z)]
        elif msgtype == "geometry_msgs/msg/Vector3Stamped":
            vals = _vec(m.vector)
        elif msgtype == "sensor_msgs/msg/JointState":
            names = list(m.name)
            if not s.names:
                s.names = names
            if names != s.names:  # reorder to the first message's order; skip foreign layouts
                if set(names) != set(s.names):
                    continue
                pos = dict(zip(names, m.position, strict=False))
                vals = [float(pos[n]) for n in s.names]
            else:
                vals = [float(x) for x in m.position]
            if len(vals) != len(s.names):
                continue
        else:
            continue
        if not all(math.isfinite(x) for x in vals):
            run.nonfinite[topic] += 1  # counted (the review fails), left out of the figures
            continue
        s.stamp.append(_stamp(m.header))
        s.log.append(int(pub_ns or log_ns))  # send time; reception time if the bag has none
        s.values.append(vals)
    bar.close()
    return run


# ----------------------------------------------------------------------------- analysis


def _t(stamp_ns: np.ndarray) -> np.ndarray:
    return np.asarray(stamp_ns, dtype=np.int64) * 1e-9


def truth_rpy(run: Run) -> tuple[np.ndarray, np.ndarray] | None:
    """(stamps ns, rpy rad (N,3)) of ground_truth, or None."""
    s = run.series.get(A(T.GROUND_TRUTH))
    if not s or not len(s):
        return None
    st, _, q = s.arrays()
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return st, to_euler_zyx(q, check=False)


def analyse(run: Run, ss_window: float = 1.0, band: float = 0.05, rate_hz: float = 50.0, skip_s: float = 0.0,
            planned_s: float | None = None) -> dict[str, Any]:
    """All figures of the report as a JSON-ready dict (angles in deg, times in s, latency in ms).
    ``planned_s``: the run's planned length (default: the recorder's health record's)."""
    out: dict[str, Any] = {"bag": str(run.bag), "bag_closed": run.closed, "message_counts": dict(sorted(run.counts.items()))}
    imu = run.series.get(A(T.IMU_RAW))
    if imu and len(imu):
        st, _, _ = imu.arrays()
        out["samples"] = len(imu)
        out["sim_duration_s"] = float((st.max() - st.min()) * 1e-9)
    tr = truth_rpy(run)

    # --- steps (thesis 2.7)
    steps: list[dict] = []
    ps = run.series.get(A(T.PID_STATE))
    if ps and len(ps):
        pst, _, pv = ps.arrays()
        idx = {n: i for i, n in enumerate(ps.names)}
        t = _t(pst)
        source = "pid_state measurement"
        ytrue = None
        if tr is not None:
            ia, ib = M.match_stamps(pst, tr[0])
            if ia.size >= 0.9 * pst.size:
                keep = ia
                ytrue = tr[1][ib]
                source = "ground_truth"
        sel = keep if ytrue is not None else np.arange(pst.size)
        u_cmd = _commands_at(run, pst[sel])  # (n, 4) actuator_cmd answering each sample (nan: none recorded)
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
        out["response_source"] = source
    out["steps"] = steps
    if ps and len(ps):
        out["profile_steps"] = profile_steps(run, steps, float(_t(ps.arrays()[0]).min()), planned_duration(run, planned_s),
                                             ss_window)
    out["ss_window_s"], out["settling_band"] = ss_window, band

    # --- estimators vs truth
    est: dict[str, Any] = {}
    if tr is not None:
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
    out["estimator"] = est
    out["vs_joints"] = joint_reference.score(run, skip_s)  # issue 23: None without joint_states
    out["estimator_type"] = estimator_type(run)
    out["excitation"] = status_value(run, "excitation")

    # --- loop: latency, misses
    loop: dict[str, Any] = {}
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
    loop["reported_misses"] = reported_misses(run)
    # missed = samples lost (stamp gaps) + samples the loop did not answer once it was closed
    # (no command stamped with them, or the command recorded after the next sample). The
    # source's own counters (cumulative, including before the graph was connected) are
    # reported next to it, not added.
    loop["missed_samples"] = int(loop.get("sample_gaps", 0) + loop.get("unanswered_samples", 0) + loop.get("late_commands", 0))
    out["loop"] = loop
    out["integrity"] = integrity(run, rate_hz, planned_s)
    return out


STEP_MATCH_S = 0.5  # s: a detected reference change this close to a profile step time is that step


def profile_steps(run: Run, steps: list[dict], t_profile0: float, planned_s: float | None, ss_window: float) -> dict[str, Any] | None:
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


WALL_CLOCK_NS = 1_000_000_000 * 86_400 * 365  # stamps beyond a year: wall clock (hardware), not sim time


def integrity(run: Run, rate_hz: float = 50.0, planned_s: float | None = None) -> dict[str, Any]:
    """Is the bag a whole, honest record of the run? Length against the plan, what the
    recorder reported (losses, write failure, closing), non-finite values, node ERRORs in
    /diagnostics while samples flowed, repeated sensor stamps (two sources)."""
    h = run.health
    out: dict[str, Any] = {"read_error": run.read_error, "messages": int(sum(v for k, v in run.counts.items() if not k.startswith("<"))),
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
    for log_ns, statuses in run.diagnostics:
        if log_ns < t0 or t1 < t0:
            continue
        late = window_end is not None and log_ns > window_end
        for st_ in statuses:
            if st_["level"] < ERROR_LEVEL:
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


ERROR_LEVEL = 2  # diagnostic_msgs/DiagnosticStatus.ERROR (STALE = 3 counts too)
HW_START_S = 1.0  # hardware: s of the planned run the bag may lack at the start (the recorder's discovery)
TAIL_SAMPLES = 5  # simulation: samples after the controller's last answer still counted as the run's end


def duration_tolerance(planned_s: float, clock: str, rate_hz: float) -> float:
    """How much shorter than planned the sensor stamps may span (s): two sample periods in
    simulation (the plant stops exactly at end_time); on hardware (wall stamps) also the
    DDS discovery of the interface by the recorder vs the launcher, max(3 s, 5 %)."""
    tol = 2.0 / rate_hz
    if clock == "wall":
        tol += max(3.0, 0.05 * planned_s)
    return tol


def status_value(run: Run, key: str) -> str | None:
    """The first /diagnostics value named ``key`` (any node), or None."""
    for _log, statuses in run.diagnostics:
        for st in statuses:
            if key in st["values"]:
                return str(st["values"][key])
    return None


def estimator_type(run: Run) -> str | None:
    """The estimator node's ``estimator.type`` (eskf, cekf, ...) from its /diagnostics, or None
    (the 'cekf' rows of the report are that node's attitude, whatever filter it ran)."""
    return status_value(run, "estimator.type")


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


# ----------------------------------------------------------------------------- plots


def _drop_partial(path: Path) -> None:
    """Remove what a failed write left of ``path`` (a torn file; on a full disk it frees its
    blocks); a symlink or device is left alone."""
    with contextlib.suppress(OSError):
        if path.is_file() and not path.is_symlink():
            path.unlink()


def write_output(path: Path, write: Callable[[Path], object], unwritten: dict[str, str]) -> bool:
    """``write(path)``; an OSError (ENOSPC, EFBIG, EIO, EACCES...) is noted in ``unwritten``
    (file name -> one line, bagio.describe_os_error) instead of raised. True if written."""
    try:
        write(path)
    except OSError as e:
        unwritten[path.name] = bagio.describe_os_error(e)
        _drop_partial(path)
        return False
    return True


def plots(run: Run, out_dir: Path, unwritten: dict[str, str] | None = None) -> list[str]:
    """Write the PNG figures whose data are in the bag; return the names of those written
    (a figure that cannot be written is noted in ``unwritten``: name -> why, and skipped)."""
    est_label = f"estimator ({estimator_type(run) or '?'})"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written: list[str] = []
    unwritten = {} if unwritten is None else unwritten
    tr = truth_rpy(run)
    ps = run.series.get(A(T.PID_STATE))

    def save(fig, name: str) -> None:
        fig.tight_layout()
        try:
            if write_output(out_dir / name, lambda path: fig.savefig(path, dpi=90), unwritten):
                written.append(name)
        finally:
            plt.close(fig)

    def stacked(n: int, height: float = 6.0):
        """``n`` panels one above the other on a shared t axis."""
        fig, axs = plt.subplots(n, 1, sharex=True, figsize=(8, height))
        return fig, np.atleast_1d(axs)

    def save_stacked(fig, axs, title: str, name: str) -> None:
        """A grid on every panel, t (s) under the last one, the title; written as ``name``."""
        for ax in axs:
            ax.grid(True)
        axs[-1].set_xlabel("t (s)")
        fig.suptitle(title)
        save(fig, name)

    refs = None
    if ps and len(ps):
        pst, _, pv = ps.arrays()
        idx = {n: i for i, n in enumerate(ps.names)}
        if all(f"{a}.reference" in idx for a in AXES):
            refs = (_t(pst), np.stack([pv[:, idx[f"{a}.reference"]] for a in AXES], axis=1))
    if refs is not None:  # fig. 4.13
        fig, axs = stacked(3)
        for k, a in enumerate(AXES):
            axs[k].plot(refs[0], refs[1][:, k] * DEG_PER_RAD, "k")
            axs[k].set_ylabel(f"{a} ref (deg)")
        save_stacked(fig, axs, "Attitude references (cf. fig. 4.13)", "fig_4_13_references.png")
    att = run.series.get(A(T.ATTITUDE_RPY))
    if refs is not None or tr is not None:  # fig. 4.14
        fig, axs = stacked(3)
        for k, a in enumerate(AXES):
            if refs is not None:
                axs[k].plot(refs[0], refs[1][:, k] * DEG_PER_RAD, "k--", label="reference")
            if tr is not None:
                axs[k].plot(_t(tr[0]), tr[1][:, k] * DEG_PER_RAD, "b", label="ground truth")
            if att and len(att):
                s, _, v = att.arrays()
                axs[k].plot(_t(s), v[:, k] * DEG_PER_RAD, "r", lw=0.8, label=est_label)
            axs[k].set_ylabel(f"{a} (deg)")
        axs[0].legend(loc="best", fontsize=8)
        save_stacked(fig, axs, "Closed-loop response (cf. fig. 4.14)", "fig_4_14_response.png")
    rs = run.series.get(A(T.ROTOR_STATE))
    if rs and len(rs):  # fig. 4.15
        s, _, v = rs.arrays()
        n = v.shape[1]
        fig, axs = stacked(n, 1.6 * n + 1)
        for k in range(n):
            axs[k].plot(_t(s), v[:, k])
            axs[k].set_ylabel(rs.names[k] if k < len(rs.names) else str(k), fontsize=8)
        save_stacked(fig, axs, "Rotor state (cf. fig. 4.15)", "fig_4_15_rotor_state.png")
    cmd = run.series.get(A(T.ACTUATOR_CMD))
    if cmd and len(cmd):  # fig. 4.16
        s, _, v = cmd.arrays()
        fig, axs = stacked(v.shape[1])
        labels = {"collective": "U_col", "lateral": "U_lat", "longitudinal": "U_lon", "pedal": "U_ped"}
        for k in range(v.shape[1]):
            name = cmd.names[k] if k < len(cmd.names) else ACTUATOR_CHANNELS[k]
            axs[k].plot(_t(s), v[:, k])
            axs[k].set_ylabel(labels.get(name, name))
        save_stacked(fig, axs, "Controller commands (cf. fig. 4.16)", "fig_4_16_commands.png")
    sources = [(T.GYRO_RPY, "gyro only (cf. fig. 4.3)", "g"), (T.TRIAD_RPY, "TRIAD (cf. fig. 4.4)", "m"),
               (T.ATTITUDE_RPY, f"{est_label} (cf. fig. 4.5)", "r")]
    present = [(A(tp), lab, c) for tp, lab, c in sources if run.series.get(A(tp)) and len(run.series[A(tp)])]
    if present:  # figs. 4.3-4.5
        fig, axs = stacked(3)
        for k, a in enumerate(AXES):
            for tp, lab, c in present:
                s, _, v = run.series[tp].arrays()
                axs[k].plot(_t(s), v[:, k] * DEG_PER_RAD, c, lw=0.8, label=lab)
            if tr is not None:
                axs[k].plot(_t(tr[0]), tr[1][:, k] * DEG_PER_RAD, "k", lw=1.0, label="ground truth")
            axs[k].set_ylabel(f"{a} (deg)")
        axs[0].legend(loc="best", fontsize=7)
        save_stacked(fig, axs, "Attitude estimators vs truth (cf. figs. 4.3-4.5)", "fig_4_3_to_4_5_estimators.png")
    imu = run.series.get(A(T.IMU_RAW))
    if imu and len(imu) and cmd and len(cmd):
        sst, sl, _ = imu.arrays()
        cst, cl, _ = cmd.arrays()
        lat = M.latencies(cst, cl, sst, sl) * 1e3
        if lat.size:
            fig, ax = plt.subplots(figsize=(7, 3.5))
            ax.hist(lat, bins=60)
            ax.set_xlabel("sensor-to-command latency (ms, DDS send times)")
            ax.set_ylabel("commands")
            ax.grid(True)
            save(fig, "latency.png")
    return written


# ----------------------------------------------------------------------------- summary


def _f(v: Any, fmt: str = ".3f") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def checks(res: dict[str, Any], max_ess_deg: float, max_rms_deg: float, rate_hz: float = 50.0) -> tuple[dict[str, bool], dict[str, str]]:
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
              f"{lp['missed_samples']} missed: {lp.get('sample_gaps', 0)} stamp gaps, {lp.get('unanswered_samples', 0)} unanswered, "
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
    for name, ok in out.items():
        if not ok and name not in why:
            why[name] = "criterion not met (see the tables)"
    return out, why


def notes(res: dict[str, Any]) -> list[str]:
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
    return out


def verdict_lines(res: dict[str, Any]) -> list[str]:
    """'[review] PASS  name' / '[review] FAIL  name: reason' for every check, the notes
    ('[review] NOTE  ...'), then the verdict."""
    reasons = res.get("reasons", {})
    lines = [f"[review] {'PASS' if ok else 'FAIL'}  {k}" + (f": {reasons[k]}" if not ok and k in reasons else "")
             for k, ok in res["checks"].items()]
    lines += [f"[review] NOTE  {n}" for n in res.get("notes") or []]
    lines.append(f"[review] {'PASS' if res['checks'] and all(res['checks'].values()) else 'FAIL'}: "
                 f"{sum(res['checks'].values())} of {len(res['checks'])} checks passed")
    return lines


def summary_md(res: dict[str, Any], figs: list[str], ok: dict[str, bool], reasons: dict[str, str] | None = None) -> str:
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


def review(bag: str | Path, out_dir: str | Path, ss_window: float = 1.0, band: float = 0.05, rate_hz: float = 50.0,
           skip_s: float = 0.0, max_ess_deg: float = 1.0, max_rms_deg: float = 2.0, progress: bool | None = None,
           gyro_alignment: int = 100, planned_s: float | None = None, compare: dict[str, str | Path] | None = None,
           label: str = "this run") -> dict[str, Any]:
    """Load, analyse, plot, write the report folder; return the results dict (``checks``:
    name -> pass, ``reasons``: name -> why it failed). ``planned_s``: the run's planned
    length (default: from the recorder's health record in the bag). ``compare``: label -> other
    bag: their reference steps side by side with this run's (``label``) in the report
    (controllers compared on one profile)."""
    out = Path(out_dir)
    unwritten: dict[str, str] = {}  # output file -> why it could not be written (full disk...)
    try:
        out.mkdir(parents=True, exist_ok=True)
        folder_ok = True
    except OSError as e:
        unwritten[str(out)] = bagio.describe_os_error(e)
        folder_ok = False
    run = load(bag, progress)
    if gyro_alignment > 0:
        add_offline_gyro_only(run, gyro_alignment)
    res = analyse(run, ss_window=ss_window, band=band, rate_hz=rate_hz, skip_s=skip_s, planned_s=planned_s)
    figs = plots(run, out, unwritten) if folder_ok else []
    ok, why = checks(res, max_ess_deg, max_rms_deg, rate_hz)
    res["checks"] = ok
    res["reasons"] = why
    res["failures"] = [f"{k}: {v}" for k, v in why.items()]
    res["notes"] = notes(res)
    res["figures"] = figs
    res["unwritten"] = unwritten  # (filled further if metrics.json / summary.md fail too)
    md = summary_md(res, figs, ok, why)
    if compare:
        runs = {label: _clean(res["steps"])}
        for lab, other in compare.items():
            runs[lab] = _clean(analyse(load(other, progress), ss_window=ss_window, band=band, rate_hz=rate_hz)["steps"])
        res["compare"] = {lab: str(b) for lab, b in compare.items()}
        md += "\n## Reference steps compared (thesis 2.7, heli_bringup.metrics)\n\n" + M.compare_table(runs) + "\n"
    if folder_ok:
        write_output(out / "metrics.json", lambda path: path.write_text(json.dumps(_clean(res), indent=1)), unwritten)
        write_output(out / "summary.md", lambda path: path.write_text(md), unwritten)
    return res


def unwritten_lines(res: dict[str, Any]) -> list[str]:
    """'[review] NOT WRITTEN  file: why' for every output the review could not write ([] if none)."""
    return [f"[review] NOT WRITTEN  {name}: {why}" for name, why in (res.get("unwritten") or {}).items()]


def main(argv: list[str] | None = None) -> int:
    """CLI entry point: 0 reviewed (and, with --check, every check passed), 1 a check failed (--check)
    or the review failed, 2 a bag or option it cannot use (one line, nothing written; heli_msgs_py.cli)."""
    ap = cli.ArgumentParser(prog="review", description=__doc__.split("\n")[0])
    ap.add_argument("bag", help="rosbag2 folder (or .mcap file)")
    ap.add_argument("--out", default=None, help="report folder (default: <bag>_report)")
    ap.add_argument("--ss-window", type=float, default=1.0, help="steady-state averaging window at the end of each step, s")
    ap.add_argument("--band", type=float, default=0.05, help="settling band, fraction of the step")
    ap.add_argument("--rate", type=float, default=50.0, help="nominal sensor rate, Hz (stamp-gap check)")
    ap.add_argument("--skip", type=float, default=0.0, help="ignore the first SKIP s of estimator error")
    ap.add_argument("--max-ess", type=float, default=1.0, help="check: |steady-state error| limit, deg")
    ap.add_argument("--max-rms", type=float, default=2.0, help="check: estimator RMS limit, deg")
    ap.add_argument("--gyro-alignment", type=int, default=100,
                    help="samples the offline gyro-only estimate aligns on when imu/rpy/gyro is not recorded (0: none)")
    ap.add_argument("--duration", type=float, default=0.0,
                    help="planned run length, s (default: the recorder's planned_duration stored in the bag; 0 = unknown)")
    ap.add_argument("--label", default="this run", help="name of this run in the --compare table (e.g. lqr)")
    ap.add_argument("--compare", action="append", default=[], metavar="LABEL=BAG",
                    help="another run's bag whose reference steps go side by side with this run's (repeatable)")
    ap.add_argument("--check", action="store_true", help="exit 1 if a check fails")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--progress", dest="progress", action="store_true", default=None, help="always show the progress bar")
    g.add_argument("--no-progress", dest="progress", action="store_false", help="never show it")
    a = ap.parse_args(argv)
    return cli.guard("review", a.debug, lambda: _main(a))


def _main(a: argparse.Namespace) -> int:
    out = Path(a.out) if a.out else Path(str(Path(a.bag).resolve()).rstrip("/") + "_report")
    compare = {}
    for c in a.compare:
        lab, sep, path = c.partition("=")
        if not sep:
            raise cli.InputError(f"--compare {c!r}: expected LABEL=BAG")
        compare[lab] = path
    with cli.inputs():  # BagError names the file: refused before any report is written
        for b in [a.bag, *compare.values()]:
            bagio.check_readable(b)
    res = review(a.bag, out, a.ss_window, a.band, a.rate, a.skip, a.max_ess, a.max_rms, a.progress, a.gyro_alignment,
                 a.duration if a.duration > 0 else None, compare or None, a.label)
    for line in verdict_lines(res):
        print(line)
    lost = unwritten_lines(res)
    for line in lost:
        print(line)
    if lost:  # the verdict above is all there is of the report: exit 1 with or without --check
        print(f"[review] report incomplete: {len(lost)} output(s) of {out} not written", file=sys.stderr)
        return 1
    print(f"[review] report: {out / 'summary.md'}")
    return 1 if a.check and not all(res["checks"].values()) else 0


if __name__ == "__main__":
    sys.exit(main())
