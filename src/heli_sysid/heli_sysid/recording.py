"""What the fit needs from one run, as arrays, and the offline closed loop that makes such runs.

:class:`Recording` holds, per 20 ms sample k (stamp t_k): the applied command u_k (actuator_cmd,
held over [t_k, t_k+1]), the gyro (imu/data_raw), the estimator's attitude (attitude) and,
when the source is the simulator, the ground truth (used only for scoring). When the run recorded
the gimbal joint sensors (/heli/joint_states, issue 23), :func:`heli_sysid.bags.load` puts their
board attitude in ``attitude`` (the measurement the fit and the replay use) and keeps the
estimator's in ``estimator_q``; ``meta["attitude_source"]`` says which.

:func:`closed_loop` produces a Recording without ROS, as the lockstep graph does: plant core
(HeliModel) -> simulated SEN-10724 -> calibration raw_to_si -> attitude estimator (heli_estimator's
default Estimator, eskf, the core of cekf_node) -> PIDs + driver (control_step, the core of pid_node)
+ excitation (heli_controller.excitation, as pid_node injects it) -> actuator limits -> plant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from heli_model_sim.model_params import ModelParams


@dataclass
class Recording:
    """One run: times (N,) s, u (N, 4) ACTUATOR_CHANNELS order, gyro (N, 3) rad/s FLU body,
    attitude (N, 4) wxyz FLU (body in the rig frame, the measurement), truth_q / truth_w optional
    (scoring only); joints: gimbal_* -> (N,) rad (NaN where that sample has no reading) when the
    run has joint sensors; estimator_q (N, 4): the estimator's attitude when ``attitude`` is not it."""

    t: np.ndarray
    u: np.ndarray
    gyro: np.ndarray
    attitude: np.ndarray
    truth_q: np.ndarray | None = None
    truth_w: np.ndarray | None = None
    source: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    joints: dict[str, np.ndarray] | None = None
    estimator_q: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])


def closed_loop(truth: ModelParams, excitation: Any, duration: float = 60.0, seed: int = 0, hold_s: float = 2.0,
                delay_s: float = 3.0, ts: float = 0.02, pid_values: dict[str, Any] | None = None,
                noise: bool = True, reference: Any = None, vibration: bool = False, joints: Any = None) -> Recording:
    """Closed-loop run of ``duration`` s on the plant core with ``truth`` parameters.

    The gimbal is held for ``hold_s`` s (the estimator aligns, as sim_plant.yaml / sim_cekf.yaml),
    the reference is hover (zero), the ``excitation`` (heli_controller.excitation.Excitation) starts
    ``delay_s`` s after the first sample. ``seed``: sensor noise sequence. ``reference``: None (hover) or
    a function t (s) -> [roll, pitch, yaw] (rad, FLU ZYX), e.g. :func:`steps`. ``vibration``: the rotor's
    vibration on the simulated board, as plant_node does (rotor speed passed to the sensor model).
    ``joints``: the rig's gimbal pots, as plant_node reads them (heli_msgs_py.joint_reader.SimulatedJoints:
    raw counts of the true attitude -> calibration -> fault checks), recorded in ``joints`` (NaN where a
    reading was left out) with their chain and mounting in ``meta``; the loop itself never sees them
    (aiding off). None: no joint sensors, the run as before.
    """
    from heli_controller.config import driver_of, gains_of, tuned_params
    from heli_controller.control import control_step
    from heli_controller.excitation import add_and_saturate
    from heli_controller.pid import Pid
    from heli_estimator.registry import make_estimator
    from heli_model_sim.model import HeliModel
    from heli_model_sim.model_params import default_sensor_file
    from heli_msgs_py import actuator_limits
    from heli_msgs_py.channels import AXES
    from heli_msgs_py.quaternion import to_euler_zyx
    from heli_msgs_py.sen10724_sim import SimulatedSen10724, load_sensor_config

    # U_col held at the model's hover collective, as launch_rig sets pid_node's driver.collective
    values = {**(pid_values if pid_values is not None else tuned_params()), "driver.collective": truth.hover_collective}
    drv = driver_of(values)
    pids = {a: Pid(gains_of(values, a, drv)) for a in AXES}
    lim = actuator_limits.load()
    board, sn = load_sensor_config(default_sensor_file())
    sensor = SimulatedSen10724(board, sn, seed=seed, noise_enabled=noise)
    est = make_estimator({"alignment_samples": round(hold_s / ts)})
    m = HeliModel(truth)
    m.reset()
    n = round(duration / ts)
    t = np.arange(n) * ts
    u = np.zeros((n, 4))
    gyro = np.zeros((n, 3))
    att = np.zeros((n, 4))
    tq = np.zeros((n, 4))
    tw = np.zeros((n, 3))
    ref = np.zeros(3)
    present = tuple(joints.cfg.present) if joints is not None else ()
    jang = {name: np.full(n, np.nan) for name in present}
    for k in range(n):
        m.held = t[k] < hold_s - 1e-9
        tq[k], tw[k] = m.quaternion, m.rates
        raw = sensor.sample(ts, m.rates, m.specific_force, m.magnetic_field, rotor_speed=truth.rotor_speed if vibration else 0.0)
        g, a, mg = board.raw_to_si(raw)
        gyro[k] = g
        if joints is not None:  # read with this sample, at the true attitude (as plant_node)
            for name, angle in zip(*joints.sample(float(t[k]), m.rpy, g), strict=True):
                jang[name][k] = angle
        q, _, _ = est.step(float(t[k]), g.tolist(), a.tolist(), mg.tolist())
        att[k] = q
        if reference is not None:
            ref = np.asarray(reference(float(t[k])), dtype=float)
        uk, _ = control_step(pids, drv, ref, to_euler_zyx(q, check=False), ts)
        du = excitation.at(t[k] - delay_s)
        uk, _ = add_and_saturate(uk, du, lim.lo, lim.hi)
        u[k] = uk
        m.step(uk, ts)
    meta: dict[str, Any] = {"hold_s": hold_s, "excitation": getattr(excitation, "profile", "")}
    if joints is not None:
        meta["joints.chain"] = ",".join(joints.cfg.chain)
        meta["joints.mount_rpy"] = tuple(joints.cfg.mount_rpy)
    return Recording(t, u, gyro, att, tq, tw, source=f"closed_loop(seed={seed})", meta=meta,
                     joints=jang if joints is not None else None)


def steps(t: float, start: float = 5.0, dwell: float = 4.0, amp_deg: tuple[float, float, float] = (8.0, 8.0, 15.0)) -> list[float]:
    """Stepped attitude references (as the thesis' closed-loop runs, 4.6): from ``start`` s, every ``dwell`` s
    the next of +a, 0, -a, 0 per axis, the three axes a quarter cycle apart; rad, FLU [roll, pitch, yaw]."""
    if t < start:
        return [0.0, 0.0, 0.0]
    k = int((t - start) // dwell)
    pattern = (1.0, 0.0, -1.0, 0.0)
    return [float(np.radians(amp_deg[i]) * pattern[(k + i) % 4]) for i in range(3)]
