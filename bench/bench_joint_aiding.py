"""Joint-aided eskf (issue 23) on the main job's vibrating board, offline, with PASS/FAIL lines; exit 1 on a miss.

    source scripts/env.sh && python bench/bench_joint_aiding.py [--bag runs/<run>/bag] [--duration 60] [--graph]

Without ``--bag`` it first runs ``launch_rig --joints --duration D --no-review`` (the main job: the
default profile on the plant with the rotor's vibration, the simulated pots read by plant_node) into
a temporary folder. From the bag (imu/data_raw, imu/mag or the plant's field, joint_states,
ground_truth) it replays the samples through the run's estimator settings (sim_cekf.yaml:
alignment_samples 100):

- unaided: ``estimate()`` (heli_estimator.batch), and this bench's loop without joint measurements:
  must be bit-identical (the aiding hook is inert when off);
- aided: the same loop with each sample's recorded joint_states tilt (heli_estimator.joint_aiding)
  handed in before its step. Goal: angle RMS against ground truth <= 0.25 deg;
- faults: the true joint angles through simulated pots (all three) with wiper dropouts (2 % of samples), an
  open roll pot for 3 s, an open yaw pot for 3 s, a noise burst for 2 s, through the same JointReader as the nodes; every
  dropout and open-pot sample must be flagged, and the aided estimate with these faults must stay
  within 0.5 deg of the fault-free aided one.

The replay's magnetometer: the bag's imu/mag (estimator_main_job.synthetic_mag, which prints which); a bag
without it (older runs) gets the plant's field through the truth plus white noise, without the node's heading
bias: the offline aided yaw is optimistic there. ``--graph`` also runs the real
graph (launch_rig without pots, with ``--joint-aiding``, and with the aiding on but no pots): the aided node's
own RMS, and --joints' and the pot-less aided run's /heli/attitude and /heli/actuator_cmd bit-identical to the
run without pots.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from estimator_main_job import RUN_CONFIG, synthetic_mag  # noqa: E402

from heli_bringup.review import A, load  # noqa: E402
from heli_estimator import joint_aiding  # noqa: E402
from heli_estimator.batch import estimate  # noqa: E402
from heli_estimator.registry import EstimatorSettings, make_estimator  # noqa: E402
from heli_msgs_py import joints as J  # noqa: E402
from heli_msgs_py import quaternion as quat  # noqa: E402
from heli_msgs_py import topics as T  # noqa: E402
from heli_msgs_py.joint_reader import JointReader  # noqa: E402
from heli_msgs_py.pot_sim import PotFaults, PotTruth, SimulatedPots  # noqa: E402
from heli_msgs_py.units import DEG_PER_RAD  # noqa: E402

GOAL_RMS, GOAL_JUMP = 0.25, 0.5


def replay(t: np.ndarray, g: np.ndarray, a: np.ndarray, m: np.ndarray, ups: list) -> np.ndarray:
    """The estimator over the samples, ``ups[k]`` = (tilt, board rotation or None), or None, handed in before sample k."""
    est = make_estimator(EstimatorSettings.from_params(dict(RUN_CONFIG)))
    q = np.empty((len(t), 4))
    mrows = [None if np.all(np.isnan(r)) else r for r in m.tolist()]
    gl, al, tl = g.tolist(), a.tolist(), t.tolist()
    for k in range(len(t)):
        if ups[k] is not None:
            est.joint_up, est.joint_rot = ups[k]
        q[k] = est.step(tl[k], gl[k], al[k], mrows[k])[0]
    return q


def rms_deg(q: np.ndarray, q_true: np.ndarray) -> float:
    return float(np.sqrt(np.mean((quat.angle_between(q, q_true) * DEG_PER_RAD) ** 2)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bag", default="")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--graph", action="store_true",
                    help="also the real graph: launch_rig without pots, with --joint-aiding, and aiding on without pots (lockstep, "
                         "same seed); --joints' and the pot-less aided run's attitude and commands must equal the run "
                         "without pots, the aided one's RMS meet the goal")
    a = ap.parse_args(argv)
    bag = a.bag
    launch = Path(__file__).resolve().parents[1] / "install" / "heli_bringup" / "lib" / "heli_bringup" / "launch_rig"
    tmp: list[Path] = []

    def launch_rig(name: str, *opts: str) -> str:
        if not tmp:  # a folder for the runs, made when the first one starts
            tmp.append(Path(tempfile.mkdtemp(prefix="bench_joint_aiding_")))
        out = tmp[0]
        cmd = [str(launch), *opts, "--duration", str(a.duration), "--no-review", "--out", str(out / name)]
        print("running:", " ".join(cmd), flush=True)
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        return str(out / name / "bag")

    if not bag:
        bag = launch_rig("run", "--joints")
    run = load(bag, progress=False)
    graph_ok = True
    if a.graph:
        plain, aided = launch_rig("no_pots"), launch_rig("aided", "--joint-aiding")
        on_no_pots = launch_rig("aiding_no_pots", "--set", "cekf:estimator.joint_aiding:=true")
        graph_ok = graph_figures(run, load(plain, progress=False), load(aided, progress=False), load(on_no_pots, progress=False))
    st, _, imu = run.series[A(T.IMU_RAW)].arrays()
    gst, _, gq = run.series[A(T.GROUND_TRUTH)].arrays()
    tidx = {int(s): i for i, s in enumerate(gst)}
    keep = np.array([int(s) in tidx for s in st])
    st, imu = st[keep], imu[keep]
    q_true = gq[[tidx[int(s)] for s in st]]
    q_true /= np.linalg.norm(q_true, axis=1, keepdims=True)
    mag = synthetic_mag(run, st, q_true)
    t = st * 1e-9
    js = run.series[A(T.JOINT_STATES)]
    jst, _, jv = js.arrays()
    jidx = {int(s): i for i, s in enumerate(jst)}

    def pair(angles: dict, yaw: bool = True) -> tuple | None:
        up = joint_aiding.up_from_joints(angles)
        return None if up is None else (up, joint_aiding.board_from_joints(angles) if yaw else None)

    ups = [pair(dict(zip(js.names, jv[jidx[int(s)]], strict=True))) if int(s) in jidx else None for s in st]
    ups_tilt = [pair(dict(zip(js.names, jv[jidx[int(s)]], strict=True)), False) if int(s) in jidx else None for s in st]
    print(f"bag {bag}: {st.size} samples, joint_states for {sum(u is not None for u in ups)}")
    ok = True

    def verdict(what: str, good: bool, figure: str) -> None:
        nonlocal ok
        ok &= good
        print(f"{'PASS' if good else 'FAIL'} {what}: {figure}")

    q_batch, _ = estimate(t, imu[:, 0:3], imu[:, 3:6], mag, config=dict(RUN_CONFIG))
    q_off = replay(t, imu[:, 0:3], imu[:, 3:6], mag, [None] * st.size)
    verdict("aiding off is bit-identical to estimate()", bool(np.array_equal(q_batch, q_off)),
            f"max |dq| {float(np.max(np.abs(q_batch - q_off))):.1e}")
    q_aid = replay(t, imu[:, 0:3], imu[:, 3:6], mag, ups)
    e_off, e_aid = rms_deg(q_off, q_true), rms_deg(q_aid, q_true)
    e_rp = np.degrees(quat.to_euler_zyx(q_aid, check=False) - quat.to_euler_zyx(q_true, check=False))
    yaw = np.degrees(np.angle(np.exp(1j * np.radians(e_rp[:, 2]))))
    print(f"unaided angle RMS {e_off:.3f} deg; aided {e_aid:.3f} deg (roll {np.sqrt(np.mean(e_rp[:, 0] ** 2)):.3f}, pitch "
          f"{np.sqrt(np.mean(e_rp[:, 1] ** 2)):.3f}, yaw {np.sqrt(np.mean(yaw**2)):.3f} deg RMS)")
    verdict("aided angle RMS vs ground truth", e_aid <= GOAL_RMS, f"{e_aid:.3f} deg (goal <= {GOAL_RMS}; unaided {e_off:.3f})")
    print(f"INFO tilt only (the yaw pot not used): angle RMS {rms_deg(replay(t, imu[:, 0:3], imu[:, 3:6], mag, ups_tilt), q_true):.3f} deg")

    # faults: true joints through the pots (with and without faults) and the nodes' reader
    rpy = quat.to_euler_zyx(q_true, check=False)
    t0 = float(t[0])
    faults = {"gimbal_pitch": PotFaults(dropout_prob=0.02, bursts=((t0 + 20.0, t0 + 22.0),)),
              "gimbal_roll": PotFaults(dropout_prob=0.02, open_from_s=t0 + 30.0),
              "gimbal_yaw": PotFaults(dropout_prob=0.02, open_from_s=t0 + 45.0)}
    mended = {**faults, "gimbal_roll": PotFaults(dropout_prob=0.02)}  # the open roll pot mended after 3 s
    mended2 = {**mended, "gimbal_yaw": PotFaults(dropout_prob=0.02)}  # the open yaw pot mended after 3 s

    def pot_ups(with_faults: bool) -> tuple[list, set, list]:
        pots = SimulatedPots({n: PotTruth() for n in J.ADC_JOINTS}, seed=23, faults=faults if with_faults else {})
        cfg = J.config_from_values({s.name: s.default for s in J.specs()}, 3)
        reader = JointReader(cfg)
        flagged: set[tuple[float, str]] = set()
        out = []
        for k in range(st.size):
            tk = float(t[k])
            if with_faults and tk >= t0 + 33.0:
                pots.faults = mended2 if tk >= t0 + 48.0 else mended
            counts = pots.read(tk, {"gimbal_pitch": float(rpy[k, 1]), "gimbal_roll": float(rpy[k, 0]), "gimbal_yaw": float(rpy[k, 2])})
            names, vals = reader.read(counts, imu[k, 0:3])
            flagged |= {(tk, n) for n in cfg.present if n not in names}
            out.append(pair(dict(zip(names, vals, strict=True))))
        return out, flagged, list(pots.fault_log)

    ups_f, flagged, log = pot_ups(True)
    ups_c, _, _ = pot_ups(False)
    must = {(tk, n) for tk, n, kind in log if kind in ("dropout", "open")}
    hit = len(must & flagged)
    verdict("dropouts and open pot detected", hit == len(must), f"{hit} of {len(must)} fault samples flagged")
    bursts = {(tk, n) for tk, n, kind in log if kind == "burst"}
    print(f"INFO noise burst samples flagged: {len(bursts & flagged)} of {len(bursts)} (the rest pass the checks and the chi2 gate)")
    q_clean = replay(t, imu[:, 0:3], imu[:, 3:6], mag, ups_c)
    q_fault = replay(t, imu[:, 0:3], imu[:, 3:6], mag, ups_f)
    jump = float(np.max(quat.angle_between(q_fault, q_clean)) * DEG_PER_RAD)
    print(f"INFO aided (pots without faults): angle RMS vs ground truth {rms_deg(q_clean, q_true):.3f} deg")
    verdict("aided estimate with faults vs without", jump <= GOAL_JUMP, f"max {jump:.3f} deg (goal <= {GOAL_JUMP})")
    print(f"INFO aided with faults: angle RMS vs ground truth {rms_deg(q_fault, q_true):.3f} deg")
    return 0 if ok and graph_ok else 1


def identical(run, today) -> tuple[bool, str]:
    """``run``'s outputs (the estimate and the controller's commands) bit for bit those of ``today``'s run."""
    ok, parts = True, []
    for topic in (T.ATTITUDE, T.ACTUATOR_CMD):
        sa, _, va = run.series[A(topic)].arrays()
        sb, _, vb = today.series[A(topic)].arrays()
        same = bool(len(sa) > 0 and np.array_equal(sa, sb) and np.array_equal(va, vb))
        ok &= same
        parts.append(f"{A(topic)} {len(sa)} and {len(sb)} samples{'' if same else ', DIFFER'}")
    return ok, "; ".join(parts)


def graph_figures(joints_run, plain_run, aided_run, on_no_pots_run) -> bool:
    """The real graph's verdicts (PASS/FAIL lines): aiding off, and aiding on without pots, == no pots bit for
    bit (issue 23: 'with aiding off or no pots, the outputs are bit-identical to today'); the aided node's RMS."""
    ok = True
    for what, r in (("--joints (aiding off)", joints_run), ("aiding on without pots (--set cekf:estimator.joint_aiding:=true)",
                                                           on_no_pots_run)):
        same, text = identical(r, plain_run)
        ok &= same
        print(f"{'PASS' if same else 'FAIL'} graph: {what} bit-identical to no pots: {text}")
    st, _, q = aided_run.series[A(T.ATTITUDE)].arrays()
    gst, _, gq = aided_run.series[A(T.GROUND_TRUTH)].arrays()
    tidx = {int(s): i for i, s in enumerate(gst)}
    k = [i for i, s in enumerate(st) if int(s) in tidx]
    qt = gq[[tidx[int(st[i])] for i in k]]
    e = rms_deg(q[k] / np.linalg.norm(q[k], axis=1, keepdims=True), qt / np.linalg.norm(qt, axis=1, keepdims=True))
    ok &= e <= GOAL_RMS
    print(f"{'PASS' if e <= GOAL_RMS else 'FAIL'} graph: launch_rig --joint-aiding, the node's angle RMS vs ground truth: "
          f"{e:.3f} deg over {len(k)} samples (goal <= {GOAL_RMS})")
    return ok


if __name__ == "__main__":
    sys.exit(main())
