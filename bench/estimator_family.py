"""Randomised family of synthetic SEN-10724 cases for the estimator (kinematic, no plant).

Unlike bench/estimator_scenarios.py (five fixed cases written beside the filter), every
seed draws its own conditions, so a filter can be tuned on one set of seeds and scored
on a disjoint one (``split_seeds``). Per seed, for every condition class:

- generic initial attitude (roll, pitch U(-40, 40) deg, any heading), ~1 s of rest first
  (procedure 1: 1-10 s), gimbal about a fixed pivot;
- IMU at a random offset r from the pivot, |r| U(0, 5) cm: specific force
  ``R^T g + w' x r + w x (w x r)`` (truth on a 1 kHz grid);
- earth field 20-60 uT, dip -70..70 deg (magnetic ENU: declination 0);
- the board (thesis annex III numbers) produces raw counts through heli_model_sim's
  SimulatedSen10724 (noise 0.7-1.3 x the datasheet values, gyro bias walk 1e-5..2e-4
  rad/s/sqrt(s)); the counts are converted with a calibration that is off by a few
  percent and a few counts (accel scale 2 %, bias 3 counts; gyro scale 1 %, bias 3
  counts; mag scale 2 %, cross terms 1 %, hard iron 3 counts);
- the gyro sample is the mean body rate over the last 2-20 ms (DLPF / interval mean);
- vibration class: 0-0.5 g rms per axis, split at random between rotor tones
  (25-40 Hz with +-2 % speed wander: one rotating in the rotor plane, one along a random
  axis) and broadband, sampled at 50 Hz with or without the ADXL345's own output filter
  (2-pole low-pass at ODR/2 = 25 Hz, on the 1 kHz grid before sampling: else aliased);
  the airframe rocks about the pivot with tone 1 (0-20 rad/s^2): the gyro sees the rate,
  the accelerometer ``alpha x r`` at the board's offset;
- magnetic disturbance class: 1-3 events of 20-80 % of the earth field, 1-10 s each,
  0.2-1 s ramps, world-fixed (steel) or body-fixed (current), random direction.

Condition classes (CLASSES): static (120 s), procedure1 (+-45..90 deg moves about the
three axes), oscillation (roll/pitch/yaw each 0-45 deg at 0.1-2 Hz, 60 s), vibration
(same + vibration), mag_disturbance (same + disturbances). Scored in ENU from
``SCORE_FROM`` s (after a 50-sample alignment window).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from estimator_scenarios import BOARD, smooth  # the board truth (thesis annex III), the raised cosine
from scipy import signal

from heli_msgs_py import quaternion as quat
from heli_msgs_py.kinematics import body_rates
from heli_msgs_py.sen10724 import Sen10724Calibration, SensorCalibration
from heli_msgs_py.sen10724_sim import SensorNoise, SimulatedSen10724
from heli_msgs_py.units import G0, RAD_PER_DEG

DT = 0.02  # s, 50 Hz sensor
SUB = 20  # fine steps per sample (1 kHz truth grid)
DTF = DT / SUB
SCORE_FROM = 1.0  # s: errors after the 50-sample alignment window
ALIGN_SAMPLES = 50
CLASSES = ("static", "procedure1", "oscillation", "vibration", "mag_disturbance")
TUNE_BASE, HELDOUT_BASE = 0, 10_000  # tuning seeds 0.., held-out seeds 10000.. (disjoint)


def split_seeds(split: str, n: int) -> list[int]:
    """Seeds of a split: ``tune`` (0..n-1) or ``heldout`` (10000..10000+n-1), never shared."""
    if split not in ("tune", "heldout"):
        raise ValueError(f"split must be tune or heldout, got {split!r}")
    base = TUNE_BASE if split == "tune" else HELDOUT_BASE
    return list(range(base, base + n))


@dataclass
class Case:
    """One data set (SI, body FLU, as the estimator receives it) and its truth."""

    cls: str
    seed: int
    t: np.ndarray  # (N,) s
    gyro: np.ndarray  # (N, 3) rad/s
    accel: np.ndarray  # (N, 3) m/s^2
    mag: np.ndarray  # (N, 3) T
    q_true: np.ndarray  # (N, 4) body -> magnetic ENU
    m_enu: np.ndarray  # (3,) T, undisturbed earth field in ENU
    imu_position: np.ndarray  # (3,) m, IMU offset from the pivot (body FLU)
    conditions: dict[str, object] = field(default_factory=dict)
    score_from: float = SCORE_FROM


def _random_unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _perturbed_calibration(rng: np.random.Generator, k: float = 1.0) -> Sen10724Calibration:
    """The board truth off by a few percent and a few counts (what a real calibration leaves), x ``k``."""

    def off(sc: SensorCalibration, scale: float, cross: float, counts: float) -> SensorCalibration:
        scale, cross, counts = k * scale, k * cross, k * counts
        e = np.diag(1.0 + rng.uniform(-scale, scale, 3)) + (rng.uniform(-cross, cross, (3, 3)) * (1 - np.eye(3)))
        return SensorCalibration(bias=sc.bias + rng.uniform(-counts, counts, 3), matrix=sc.matrix @ e, axis_map=sc.axis_map)

    return Sen10724Calibration(
        accel=off(BOARD.accel, 0.02, 0.005, 3.0), gyro=off(BOARD.gyro, 0.01, 0.005, 3.0), mag=off(BOARD.mag, 0.02, 0.01, 3.0)
    )


def _motion(cls: str, tf: np.ndarray, rng: np.random.Generator, cond: dict[str, object]) -> tuple[np.ndarray, float]:
    """ZYX Euler angles (Nf, 3) of the motion relative to the initial attitude, and the rest time."""
    e = np.zeros((tf.size, 3))
    if cls == "static":
        return e, float(tf[-1])
    if cls == "procedure1":
        rest = float(rng.uniform(1.0, 10.0))
        t0 = rest
        order = rng.permutation(3)
        moves = []
        for ax in order:
            amp = float(rng.uniform(45.0, 90.0)) * float(rng.choice([-1.0, 1.0])) * RAD_PER_DEG
            move, hold = float(rng.uniform(1.5, 4.0)), float(rng.uniform(2.0, 5.0))
            e[:, ax] += amp * (smooth((tf - t0) / move) - smooth((tf - t0 - move - hold) / move))
            moves.append((int(ax), round(amp / RAD_PER_DEG, 1), round(move, 2)))
            t0 += 2 * move + hold + float(rng.uniform(0.5, 2.0))
        cond["moves (axis, deg, s)"] = moves
        return e, rest
    rest = float(rng.uniform(0.9, 1.3))
    ramp = float(rng.uniform(1.0, 3.0))
    env = smooth((tf - rest) / ramp)
    amps = rng.uniform(0.0, 45.0, 3)
    amps[rng.integers(3)] = rng.uniform(15.0, 45.0)  # at least one axis clearly moving
    freqs = np.exp(rng.uniform(np.log(0.1), np.log(2.0), 3))
    ph = rng.uniform(0, 2 * np.pi, 3)
    for i in range(3):
        e[:, i] = amps[i] * RAD_PER_DEG * env * np.sin(2 * np.pi * freqs[i] * (tf - rest) + ph[i])
    cond["osc amp deg"] = np.round(amps, 1).tolist()
    cond["osc f Hz"] = np.round(freqs, 2).tolist()
    return e, rest


def _vibration(tf: np.ndarray, rng: np.random.Generator, t_on: float, cond: dict[str, object],
               force: dict[str, float] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vibration on the fine grid: linear at the board (Nf, 3) m/s^2 (rotor tones + broadband), and
    the airframe's angular vibration at tone 1 about the pivot, rate (rad/s) and acceleration (rad/s^2).
    ``force``: ``g_rms``, ``tone_share``, ``angular`` instead of the draws."""
    force = force or {}
    sigma = float(rng.uniform(0.0, 0.5)) * G0  # rms per axis
    frac = float(rng.uniform(0.0, 1.0))  # share of the tones in the variance
    sigma = float(force.get("g_rms", sigma / G0)) * G0
    frac = float(force.get("tone_share", frac))
    st, sb = sigma * math.sqrt(frac), sigma * math.sqrt(1.0 - frac)
    env = smooth((tf - t_on) / 0.5)  # rotors spin up at the end of the rest
    f1, f2 = rng.uniform(25.0, 40.0, 2)
    wander = 1.0 + 0.02 * np.sin(2 * np.pi * tf / float(rng.uniform(5.0, 20.0)) + rng.uniform(0, 2 * np.pi))
    ph1 = 2 * np.pi * np.cumsum(f1 * wander) * DTF + rng.uniform(0, 2 * np.pi)
    ph2 = 2 * np.pi * np.cumsum(f2 * wander) * DTF + rng.uniform(0, 2 * np.pi)
    # tone 1 rotates in the rotor plane (x, y), tone 2 along a random axis; together st rms per
    # axis on average (variance sum a1^2 + a2^2/2 = 3 st^2, two thirds in tone 1)
    a1 = a2 = st * math.sqrt(2.0)
    ax2 = _random_unit(rng)
    v = np.zeros((tf.size, 3))
    v[:, 0] = a1 * np.cos(ph1)
    v[:, 1] = a1 * np.sin(ph1)
    v += (a2 * np.sin(ph2))[:, None] * ax2[None, :]
    v += rng.normal(0.0, sb, v.shape)
    # angular: the imbalance rocks the airframe about the pivot in the rotor plane, coherent with tone 1
    alpha = float(rng.uniform(0.0, 20.0))  # rad/s^2 amplitude
    alpha = float(force.get("angular", alpha))
    acc = np.zeros((tf.size, 3))
    rate = np.zeros((tf.size, 3))
    acc[:, 0], acc[:, 1] = alpha * np.cos(ph1), alpha * np.sin(ph1)
    w1 = 2 * np.pi * f1 * wander
    rate[:, 0], rate[:, 1] = alpha / w1 * np.sin(ph1), -alpha / w1 * np.cos(ph1)
    cond["vib g rms"] = round(sigma / G0, 3)
    cond["tone share"] = round(frac, 2)
    cond["tones Hz"] = [round(float(f1), 1), round(float(f2), 1)]
    cond["angular rad/s2"] = round(alpha, 1)
    e = env[:, None]
    return v * e, rate * e, acc * e


def _disturbances(tf: np.ndarray, rng: np.random.Generator, t_from: float, t_end: float, b: float, cond: dict[str, object]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """World-fixed and body-fixed extra fields (Nf, 3) T of 1-3 events."""
    dw = np.zeros((tf.size, 3))
    db = np.zeros((tf.size, 3))
    n = int(rng.integers(1, 4))
    span = (t_end - t_from) / n
    ev = []
    for i in range(n):
        dur, ramp = float(rng.uniform(1.0, 10.0)), float(rng.uniform(0.2, 1.0))
        t0 = t_from + i * span + float(rng.uniform(0.0, max(span - dur - 2 * ramp - 3.0, 0.1)))
        frac = float(rng.uniform(0.2, 0.8))
        env = smooth((tf - t0) / ramp) - smooth((tf - t0 - dur - ramp) / ramp)
        body = bool(rng.uniform() < 0.3)
        (db if body else dw)[:] += env[:, None] * (frac * b * _random_unit(rng))[None, :]
        ev.append((round(t0, 1), round(dur, 1), round(frac, 2), "body" if body else "world"))
    cond["mag events (t, s, frac, frame)"] = ev
    return dw, db


def make(cls: str, seed: int, force: dict[str, object] | None = None) -> Case:
    """Case of condition class ``cls`` for ``seed`` (deterministic).

    ``force`` overrides drawn conditions (diagnostics, :func:`make_issue`): ``gyro_avg_s``,
    ``adxl_filter``, ``lever_m`` (3-vector), ``calibration_exact`` (bool), ``calibration_scale``
    (x the calibration errors), ``motion`` (tf -> (euler (Nf, 3), rest s)), ``rpy0_deg``,
    ``field`` ((T, dip rad)), ``vibration`` (dict of _vibration's draws), ``vibration_on`` (vibration in
    any class, drawn as the vibration class draws it), ``mag_events``
    (list of (t0, dur, ramp, world vector T)).
    """
    force = force or {}
    if cls not in CLASSES:
        raise ValueError(f"class must be one of {CLASSES}")
    rng = np.random.default_rng([seed, CLASSES.index(cls)])
    cond: dict[str, object] = {}
    dur = {"static": 120.0, "procedure1": 0.0, "oscillation": 60.0, "vibration": 60.0, "mag_disturbance": 60.0}[cls]
    if cls == "procedure1":
        dur = 60.0  # long enough for 3 moves after up to 10 s rest
    n = round(dur / DT) + 1
    tf = np.arange((n - 1) * SUB + 1) * DTF
    e, rest = _motion(cls, tf, rng, cond)
    if "motion" in force:
        e, rest = force["motion"](tf)  # type: ignore[operator]
        for key in ("osc amp deg", "osc f Hz", "moves (axis, deg, s)"):
            cond.pop(key, None)
    de = np.gradient(e, DTF, axis=0)
    q_rel = quat.from_euler_zyx(e[:, 0], e[:, 1], e[:, 2])
    rpy0 = np.array([rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-180, 180)]) * RAD_PER_DEG
    if "rpy0_deg" in force:
        rpy0 = np.asarray(force["rpy0_deg"], dtype=float) * RAD_PER_DEG
    q0 = quat.from_euler_zyx(*rpy0)
    qf = quat.multiply(q0[None, :], q_rel)
    w = body_rates(e, de)  # q0 constant: body rates of the relative motion
    wd = np.gradient(w, DTF, axis=0)
    r = _random_unit(rng) * float(rng.uniform(0.0, 0.05))
    if "lever_m" in force:
        r = np.asarray(force["lever_m"], dtype=float)
    Rt = np.transpose(quat.to_matrix(qf), (0, 2, 1))  # ENU -> body
    f = Rt @ np.array([0.0, 0.0, G0]) + np.cross(wd, r) + np.cross(w, np.cross(w, r))
    b_earth = float(rng.uniform(20e-6, 60e-6))
    dip = float(rng.uniform(-70.0, 70.0)) * RAD_PER_DEG  # NED inclination: > 0 points down
    if "field" in force:
        b_earth, dip = force["field"]  # type: ignore[misc]
    m_enu = b_earth * np.array([0.0, math.cos(dip), -math.sin(dip)])
    mw = np.tile(m_enu, (tf.size, 1))
    mb_extra = np.zeros_like(mw)
    w_gyro = w
    if cls == "vibration" or force.get("vibration_on"):
        vib, vib_rate, vib_acc = _vibration(tf, rng, rest, cond, force.get("vibration"))  # type: ignore[arg-type]
        filt = bool(rng.uniform() < 0.5)
        filt = bool(force.get("adxl_filter", filt))
        cond["adxl345 filter"] = filt
        f = f + vib + np.cross(vib_acc, r)  # (the attitude's own 0.03 deg of vibration is left out of the truth)
        w_gyro = w + vib_rate
        if filt:
            b, a = signal.butter(2, 25.0, fs=1.0 / DTF)
            f = signal.lfilter(b, a, f - f[0], axis=0) + f[0]
    if cls == "mag_disturbance":
        dw, mb_extra = _disturbances(tf, rng, rest + 3.0, dur - 2.0, b_earth, cond)
        if "mag_events" in force:
            dw, mb_extra = np.zeros_like(dw), np.zeros_like(dw)
            for t0, dlen, ramp, vec in force["mag_events"]:  # type: ignore[attr-defined]
                env = smooth((tf - t0) / ramp) - smooth((tf - t0 - dlen - ramp) / ramp)
                dw += env[:, None] * np.asarray(vec)[None, :]
            cond["mag events (t, s, frac, frame)"] = [(t0, dlen, round(float(np.linalg.norm(v)) / b_earth, 2), "world")
                                                      for t0, dlen, _, v in force["mag_events"]]  # type: ignore[attr-defined]
        mw = mw + dw
    mb = np.einsum("nij,nj->ni", Rt, mw) + mb_extra
    # samples at t_k; gyro = mean rate over the last t_avg (DLPF-like .. interval mean)
    k = np.arange(n) * SUB
    t_avg = float(rng.uniform(0.002, DT))
    t_avg = float(force.get("gyro_avg_s", t_avg))  # type: ignore[arg-type]
    m_avg = max(1, round(t_avg / DTF))
    cw = np.vstack([np.zeros((1, 3)), np.cumsum(w_gyro, axis=0)])
    lo = np.maximum(k - m_avg + 1, 0)
    gyro_true = (cw[k + 1] - cw[lo]) / (k + 1 - lo)[:, None]
    rel = rng.uniform(0.7, 1.3, 3)
    noise = SensorNoise(accel_std=0.04 * rel[0], gyro_std=0.0066 * rel[1], mag_std=3.0e-7 * rel[2],
                        gyro_bias_walk=float(np.exp(rng.uniform(np.log(1e-5), np.log(2e-4)))))
    sensor = SimulatedSen10724(BOARD, noise, seed=int(rng.integers(2**31)))
    raw = sensor.sample_batch(DT, gyro_true, f[k], mb[k])
    cal = _perturbed_calibration(rng, float(force.get("calibration_scale", 1.0)))  # type: ignore[arg-type]
    if force.get("calibration_exact"):
        cal = BOARD
    gyro, accel, mag = cal.raw_to_si(raw)
    cond.update({"rpy0 deg": np.round(rpy0 / RAD_PER_DEG, 1).tolist(), "lever cm": round(float(np.linalg.norm(r)) * 100, 2),
                 "B uT": round(b_earth * 1e6, 1), "dip deg": round(dip / RAD_PER_DEG, 1), "gyro avg ms": round(m_avg * DTF * 1e3, 1),
                 "bias walk": float(f"{noise.gyro_bias_walk:.2g}"), "rest s": round(rest, 2)})
    return Case(cls, seed, np.arange(n) * DT, gyro, accel, mag, qf[k], m_enu, r, cond)


ISSUE_CASES = ("static", "procedure1", "oscillation", "vibration", "mag_disturbance")


def make_issue(name: str, seed: int) -> Case:
    """The five scenarios of issue 14's table, rebuilt from their description (for the report only,
    never for tuning): generic tilted start, IMU 3.7 cm from the pivot in the moving ones, calibration
    slightly off (half the family's errors), bias walk, interval-mean gyro, field 23 uT dip -20 deg."""
    rest = 1.0

    def osc(tf: np.ndarray) -> tuple[np.ndarray, float]:
        env = smooth((tf - rest) / 2.0)
        a, tt = 30.0 * RAD_PER_DEG * env, tf - rest
        return np.stack([a * np.sin(2 * np.pi * 1.0 * tt), a * np.sin(2 * np.pi * 0.5 * tt + 0.7),
                         a * np.sin(2 * np.pi * 0.2 * tt + 1.3)], axis=1), rest

    def proc1(tf: np.ndarray) -> tuple[np.ndarray, float]:
        e = np.zeros((tf.size, 3))
        t0, move, hold = 10.0, 3.0, 4.0
        for ax, sign in ((1, 1.0), (2, -1.0), (0, -1.0)):
            e[:, ax] += sign * 90.0 * RAD_PER_DEG * (smooth((tf - t0) / move) - smooth((tf - t0 - move - hold) / move))
            t0 += 2 * (move + hold)
        return e, 10.0

    rng = np.random.default_rng([seed, 14])
    force: dict[str, object] = {"gyro_avg_s": DT, "calibration_scale": 0.5, "field": (23e-6, -20.0 * RAD_PER_DEG),
                                "rpy0_deg": [float(rng.uniform(-30, 30)), float(rng.uniform(-30, 30)), float(rng.uniform(-180, 180))],
                                "lever_m": _random_unit(rng) * 0.037}
    if name == "procedure1":
        force["motion"] = proc1
    elif name != "static":
        force["motion"] = osc
    if name == "vibration":
        force["vibration"] = {"g_rms": 0.3, "tone_share": 0.8, "angular": 0.0}
        force["adxl_filter"] = False
    if name == "mag_disturbance":
        force["mag_events"] = [(26.0, 5.0, 0.5, 11.5e-6 * _random_unit(rng))]
    cls = {"static": "static", "procedure1": "procedure1"}.get(name, name)
    c = make(cls, 20_000 + seed, force)
    c.cls = f"issue:{name}"
    c.conditions["motion"] = {"static": "none", "procedure1": "+90 pitch, -90 yaw, -90 roll and back, 10 s rest"}.get(
        name, "roll/pitch/yaw 30 deg at 1.0/0.5/0.2 Hz")
    return c
