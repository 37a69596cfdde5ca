"""Recorded runs (rosbag2 MCAP) -> :class:`heli_sysid.recording.Recording`, with the checks the fit needs.

Read with heli_bringup.review.load (rosbags, no rclpy). Used topics: actuator_cmd (the applied
U, JointState in ACTUATOR_CHANNELS order), imu/data_raw (gyro), attitude (the estimator);
ground_truth and ground_truth/rates when present (scoring only, never fitted).

Gimbal joint sensors (issue 23): when the bag has joint_states with the pitch and roll pots, the
attitude measurement is the board attitude of the joint angles (heli_msgs_py.joints: the chain and
the board mounting, from the sensor source's /diagnostics ``joints.chain`` / ``joints.mount_rpy``,
as the review's "vs gimbal sensors"), not the estimator's, whose slowly varying biases would bend
the twin. With the yaw pot too it is the whole attitude; without it the tilt (roll, pitch) only,
the heading taken from the estimator (the yaw bearing must then be the chain's base joint, else
the pots cannot give the tilt and the estimator stays the measurement). Samples whose joint
reading was left out (a fault) are interpolated (slerp) between their neighbours, at most
:data:`MAX_JOINT_GAP_S`; a longer gap keeps the estimator as the measurement. ``rec.meta``
``attitude_source`` says which was used and why.

Every problem is a :class:`BagInputError` with one line naming the bag and what is missing:
a required topic absent or empty, non-finite samples, a gap in the 50 Hz samples, a command
layout or sample period that is not this rig's, commands outside its actuator limits.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from heli_msgs_py import actuator_limits
from heli_msgs_py import topics as T
from heli_msgs_py.channels import ACTUATOR_CHANNELS
from heli_sysid.recording import Recording

A = T.absolute
REQUIRED = {A(T.ACTUATOR_CMD): "the applied command U", A(T.IMU_RAW): "the gyro rates", A(T.ATTITUDE): "the estimator's attitude"}
OPTIONAL = (A(T.GROUND_TRUTH), A(T.GROUND_TRUTH_RATES), A(T.JOINT_STATES), T.DIAGNOSTICS)
MAX_JOINT_GAP_S = 0.2  # s: the longest run of samples without a joint reading that is interpolated (10 samples)


# The least part of the run a bag may hold for sysid to use it: the samples the fit can use
# (command, gyro and attitude all present) over the samples the bag promises (metadata.yaml's
# imu/data_raw count; without metadata.yaml the planned duration of the recorder's health
# record). A run's reference steps and excitation are laid out over its whole length (fig.
# 4.13's steps from 10 to 54 s, a multisine's 20 s period, a chirp's sweep): from less than half
# of it the fit and its identifiability verdicts describe another experiment than the one
# recorded. A judgement, not a measurement (README "Data used").
MIN_COVERAGE = 0.5


class BagInputError(ValueError):
    """A bag sysid cannot use; the message is one line naming the bag and what is wrong."""


def load(bag: str | Path, ts: float = 0.02, progress: bool = False, min_coverage: float = MIN_COVERAGE) -> Recording:
    """Read ``bag`` into a Recording on the samples where command, gyro and attitude all exist.

    ``rec.meta``: ``samples`` / ``duration_s`` used, ``promised_samples`` / ``promised_by`` (what
    metadata.yaml or the planned duration promised; None if neither is known), ``coverage``,
    ``planned_s``, ``torn`` ('' or why) and ``data`` (one line saying all that). Refused
    (BagInputError) below ``min_coverage`` of the promised samples; a torn bag's other errors
    say that it is torn."""
    from heli_bringup import bagio, review

    bag = Path(bag)
    if not bag.exists():
        raise BagInputError(f"{bag}: no such bag")
    run = review.load(bag, progress=progress, topics=[*REQUIRED, *OPTIONAL])
    tear = bagio.torn(bag, dict(run.counts), [*REQUIRED, *OPTIONAL]) if not run.read_error else ""
    try:
        rec = _recording(bag, run, ts)
        _account(bag, run, rec, tear, ts, min_coverage)
    except BagInputError as e:
        if tear and "torn" not in str(e):
            raise BagInputError(f"{e} (the bag is torn: {tear})") from None
        raise
    return rec


def _account(bag: Path, run, rec: Recording, tear: str, ts: float, min_coverage: float) -> None:
    """How much of the run ``rec`` holds against what the bag promised (rec.meta); refuse below ``min_coverage``."""
    from heli_bringup import bagio, review

    listed = (bagio.metadata_counts(bag) or {}).get(A(T.IMU_RAW), 0)
    planned = review.planned_duration(run)
    if listed > 0:
        promised, by, short = listed, f"the {listed} {A(T.IMU_RAW)} samples ({listed * ts:.1f} s) metadata.yaml lists", \
            f"{listed} ({listed * ts:.1f} s) metadata.yaml lists"
    elif planned:
        promised, by = round(planned / ts), f"the {planned:g} s planned (recorder health record)"
        short = f"{promised} ({planned:g} s) the planned duration promises"
    else:
        promised, by, short = None, "nothing: no metadata.yaml and no planned duration, so the run's length is unknown", ""
    used = int(rec.meta["samples"])
    cov = used / promised if promised else None
    line = f"{used} samples ({used * ts:.1f} s) used of {by}" + (f" ({100 * cov:.0f} %)" if cov is not None else "")
    if planned and listed > 0:
        line += f"; run planned for {planned:g} s"
    line += f"; attitude measurement: {rec.meta.get('attitude_source', 'estimator (attitude)')}"
    rec.meta.update(promised_samples=promised, promised_by=by, coverage=cov, planned_s=planned, torn=tear,
                    data=line + (f"; TORN: {tear}" if tear else ""))
    if cov is not None and cov < min_coverage:  # (one line, kept short: the CLI cuts lines at 300 characters)
        raise BagInputError(f"{bag}: {'torn, ' if tear else ''}{used} samples ({used * ts:.1f} s) usable of the {short} "
                            f"({100 * cov:.0f} %), below sysid's minimum of {100 * min_coverage:.0f} % (README 'Data used')"
                            + (f": {tear}" if tear else ""))


def _recording(bag: Path, run, ts: float) -> Recording:
    """The fit's samples of a loaded run, with the input checks (module doc)."""
    if run.read_error:
        raise BagInputError(f"{bag}: {run.read_error}")
    for topic, what in REQUIRED.items():
        if run.nonfinite.get(topic):
            raise BagInputError(f"{bag}: {run.nonfinite[topic]} non-finite (NaN/inf) samples in {topic} ({what})")
        if topic not in run.series or not len(run.series[topic]):
            raise BagInputError(f"{bag}: no {topic} ({what}) in the bag")
    cmd = run.series[A(T.ACTUATOR_CMD)]
    if tuple(cmd.names) != ACTUATOR_CHANNELS:
        raise BagInputError(f"{bag}: {A(T.ACTUATOR_CMD)} channels {cmd.names} are not this rig's {list(ACTUATOR_CHANNELS)} "
                            "(a different rig?)")
    series = {k: run.series[k].arrays() for k in REQUIRED}
    st_u, _, u = series[A(T.ACTUATOR_CMD)]
    st_i, _, imu = series[A(T.IMU_RAW)]
    st_a, _, att = series[A(T.ATTITUDE)]
    if imu.shape[0] > 2:
        period = float(np.median(np.diff(st_i))) * 1e-9
        if not abs(period - ts) < 0.05 * ts:
            raise BagInputError(f"{bag}: {A(T.IMU_RAW)} sample period {period * 1e3:.2f} ms, this rig samples at {ts * 1e3:.0f} ms "
                                "(a different rig?)")
    common, iu, ii = np.intersect1d(st_u, st_i, return_indices=True)
    common, ja, jb = np.intersect1d(common, st_a, return_indices=True)
    iu, ii = iu[ja], ii[ja]
    if common.size < 100:
        raise BagInputError(f"{bag}: only {common.size} samples carry a command, a gyro sample and an attitude (need >= 100)")
    d = np.diff(common) * 1e-9
    gap = np.nonzero(d > 1.5 * ts)[0]
    if gap.size:
        k = int(gap[0])
        raise BagInputError(f"{bag}: gap of {d[k]:.3f} s at t = {common[k] * 1e-9:.3f} s (a sample without command, gyro or attitude; "
                            f"{gap.size} gap(s) in all)")
    u = u[iu]
    lim = actuator_limits.load()
    lo, hi = np.array(lim.lo), np.array(lim.hi)
    out = np.nonzero(np.any((u < lo - 1e-9) | (u > hi + 1e-9), axis=0))[0]
    if out.size:
        c = ACTUATOR_CHANNELS[int(out[0])]
        raise BagInputError(f"{bag}: {A(T.ACTUATOR_CMD)} {c} outside this rig's actuator limits {lim.as_dict()[c]} (a different rig?)")
    q = att[jb]
    n = np.linalg.norm(q, axis=1)
    if not np.all(np.abs(n - 1.0) < 1e-3):
        raise BagInputError(f"{bag}: {A(T.ATTITUDE)} has non-unit quaternions")
    rec = Recording(t=(common - common[0]) * 1e-9, u=u, gyro=imu[ii, :3], attitude=q / n[:, None], source=str(bag))
    gt = run.series.get(A(T.GROUND_TRUTH))
    if gt is not None and len(gt):
        st_g, _, qg = gt.arrays()
        pos = {int(s): i for i, s in enumerate(st_g)}
        if all(int(s) in pos for s in common):
            rec.truth_q = qg[[pos[int(s)] for s in common]]
    _joint_attitude(run, rec, common, ts)
    rec.meta["t0_ns"] = int(common[0])
    rec.meta["samples"] = int(common.size)
    rec.meta["duration_s"] = float(common.size * ts)
    if not math.isfinite(float(np.sum(rec.gyro))):
        raise BagInputError(f"{bag}: non-finite gyro")
    return rec


def _joint_attitude(run, rec: Recording, stamps: np.ndarray, ts: float) -> None:
    """Replace ``rec.attitude`` by the joint sensors' board attitude at ``stamps`` (module docstring)."""
    from scipy.spatial.transform import Rotation, Slerp

    from heli_bringup import joint_reference, review
    from heli_msgs_py import joints as J
    from heli_msgs_py import quaternion as quat

    rec.meta["attitude_source"] = "estimator (attitude)"
    ref = joint_reference.reference(run)
    if ref is None:
        return
    jst, r_board, full = ref
    chain = J.parse_chain(review.status_value(run, "joints.chain") or ",".join(J.DEFAULT_CHAIN))
    if not full and chain[0] != "yaw":
        rec.meta["attitude_source"] = (f"estimator (attitude): joint_states without a yaw pot on chain {','.join(chain)} "
                                       "(yaw not the base joint) cannot give the tilt")
        return
    jst = np.asarray(jst, dtype=np.int64)
    order = np.argsort(jst, kind="stable")
    jst, r_board = jst[order], r_board[order]
    keep = np.concatenate([[True], np.diff(jst) > 0])
    jst, r_board = jst[keep], r_board[keep]
    have = np.isin(stamps, jst)
    if have.sum() < 2:
        return
    # longest run of stamps without a reading (inside or at the ends)
    gaps = np.diff(np.flatnonzero(np.concatenate([[True], have, [True]]))) - 1
    longest = int(gaps.max()) if gaps.size else 0
    if longest * ts > MAX_JOINT_GAP_S + 1e-9:
        rec.meta["attitude_source"] = (f"estimator (attitude): joint_states miss {longest} consecutive samples "
                                       f"({longest * ts:.2f} s > {MAX_JOINT_GAP_S} s)")
        return
    rot = Rotation.from_matrix(r_board)
    tq = np.clip(stamps, jst[0], jst[-1]).astype(float)
    q = Slerp(jst.astype(float), rot)(tq).as_quat()  # x, y, z, w
    q = np.stack([q[:, 3], q[:, 0], q[:, 1], q[:, 2]], axis=1)
    if not full:  # tilt from the pots; the heading (ZYX yaw) from the estimator, yaw being the base joint
        half = 0.5 * (quat.to_euler_zyx(rec.attitude, check=False)[:, 2] - quat.to_euler_zyx(q, check=False)[:, 2])
        qz = np.stack([np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)], axis=1)
        q = quat.multiply(qz, q)  # Rz(psi_e - psi_j) R: the same tilt, the estimator's ZYX yaw
    q = q * np.where(np.sum(q * rec.attitude, axis=1) < 0, -1.0, 1.0)[:, None]  # the estimator's hemisphere
    rec.estimator_q = rec.attitude
    rec.attitude = q / np.linalg.norm(q, axis=1, keepdims=True)
    n_fill = int((~have).sum())
    what = "pitch, roll, yaw" if full else "tilt only (roll, pitch): no yaw pot, heading from the estimator"
    filled = f"; {n_fill} samples without a reading interpolated, longest {longest}" if n_fill else ""
    rec.meta["attitude_source"] = f"{A(T.JOINT_STATES)} ({what}; chain {','.join(chain)}{filled})"


def write(rec: Recording, path: str | Path, channels: tuple[str, ...] = ACTUATOR_CHANNELS, t0_ns: int = 0,
          topics: tuple[str, ...] | None = None) -> Path:
    """A synthetic run as a rosbag2 MCAP bag with the graph's topics and types (tests, bench).

    ``channels``: the actuator_cmd names (a different rig's layout to test rejection);
    ``topics``: which of actuator_cmd / imu/data_raw / attitude / ground_truth / joint_states to write
    (default all). joint_states (when ``rec.joints``): the joints read at each sample (a NaN one absent,
    as plant_node), with one /diagnostics status first carrying ``joints.chain`` / ``joints.mount_rpy``
    from ``rec.meta`` (as the sensor source reports them).
    """
    from heli_bringup import bagio

    ts = bagio.typestore()
    Time = ts.types["builtin_interfaces/msg/Time"]
    Header = ts.types["std_msgs/msg/Header"]
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Imu = ts.types["sensor_msgs/msg/Imu"]
    Quat = ts.types["geometry_msgs/msg/Quaternion"]
    QuatSt = ts.types["geometry_msgs/msg/QuaternionStamped"]
    Vec = ts.types["geometry_msgs/msg/Vector3"]
    types = {A(T.ACTUATOR_CMD): "sensor_msgs/msg/JointState", A(T.IMU_RAW): "sensor_msgs/msg/Imu",
             A(T.ATTITUDE): "geometry_msgs/msg/QuaternionStamped", A(T.GROUND_TRUTH): "geometry_msgs/msg/QuaternionStamped",
             A(T.JOINT_STATES): "sensor_msgs/msg/JointState"}
    want = [t for t in types if topics is None or t in topics]
    if rec.truth_q is None and A(T.GROUND_TRUTH) in want:
        want.remove(A(T.GROUND_TRUTH))
    if rec.joints is None and A(T.JOINT_STATES) in want:
        want.remove(A(T.JOINT_STATES))
    w = bagio.BagWriter(path, sync=False)
    for t in want:
        w.add_topic(t, types[t], [bagio.QosSpec()])
    if A(T.JOINT_STATES) in want:
        _write_joint_diagnostics(w, rec, t0_ns)
    z9 = np.zeros(9)
    for k in range(len(rec)):
        ns = t0_ns + round(float(rec.t[k]) * 1e9)
        hdr = Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id="base_link")
        for t in want:
            if t == A(T.ACTUATOR_CMD):
                m = JointState(header=hdr, name=list(channels), position=np.asarray(rec.u[k], float),
                               velocity=np.zeros(0), effort=np.zeros(0))
            elif t == A(T.JOINT_STATES):
                names = [n for n, v in rec.joints.items() if np.isfinite(v[k])]  # type: ignore[union-attr]
                if not names:
                    continue
                m = JointState(header=hdr, name=names, position=np.array([rec.joints[n][k] for n in names]),  # type: ignore[index]
                               velocity=np.zeros(0), effort=np.zeros(0))
            elif t == A(T.IMU_RAW):
                g = rec.gyro[k]
                m = Imu(header=hdr, orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=z9,
                        angular_velocity=Vec(x=float(g[0]), y=float(g[1]), z=float(g[2])), angular_velocity_covariance=z9,
                        linear_acceleration=Vec(x=0.0, y=0.0, z=9.80665), linear_acceleration_covariance=z9)
            else:
                q = rec.attitude[k] if t == A(T.ATTITUDE) else rec.truth_q[k]  # type: ignore[index]
                m = QuatSt(header=hdr, quaternion=Quat(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3])))
            w.write(t, ns, bagio.serialize(m, types[t]))
    w.close()
    return Path(path)


def _write_joint_diagnostics(w, rec: Recording, t0_ns: int) -> None:
    """One /diagnostics array with the joints' chain and mounting (what plant_node / interface_node report)."""
    from heli_bringup import bagio

    ts = bagio.typestore()
    Time = ts.types["builtin_interfaces/msg/Time"]
    Header = ts.types["std_msgs/msg/Header"]
    Arr, St, KV = (ts.types[f"diagnostic_msgs/msg/{n}"] for n in ("DiagnosticArray", "DiagnosticStatus", "KeyValue"))
    mount = rec.meta.get("joints.mount_rpy", (0.0, 0.0, 0.0))
    values = {"joints": ",".join(rec.joints or {}), "joints.chain": str(rec.meta.get("joints.chain", "yaw,pitch,roll")),
              "joints.mount_rpy": ",".join(f"{float(x):.6g}" for x in mount)}
    st = St(level=0, name="sysid recording: joints", message="simulated pots", hardware_id="heli_sysid/closed_loop",
            values=[KV(key=k, value=v) for k, v in values.items()])
    msg = Arr(header=Header(stamp=Time(sec=t0_ns // 1_000_000_000, nanosec=t0_ns % 1_000_000_000), frame_id=""), status=[st])
    w.add_topic(T.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", [bagio.QosSpec()])
    w.write(T.DIAGNOSTICS, t0_ns, bagio.serialize(msg, "diagnostic_msgs/msg/DiagnosticArray"))
