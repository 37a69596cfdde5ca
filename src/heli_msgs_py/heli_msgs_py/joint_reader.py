"""Raw pot counts -> checked joint angles, and their health (pure; interface_node and plant_node).

    r = JointReader(config)                       # heli_msgs_py.joints.JointConfig
    names, rad = r.read(adc_counts, gyro=None)    # good joints only (a faulty one is absent this sample)
    level, message, values = r.health()          # since the previous call: WARN on any fault

Faults per joint and kind (heli_msgs_py.joint_faults) are counted (``faults.<joint>.<kind>``);
samples whose trailing fields are missing while joints are configured (a firmware that did not
take ``#JOINTS n`` yet) count as ``missing``.
"""

from __future__ import annotations

import math
import threading
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from heli_msgs_py.joint_faults import PotMonitor
from heli_msgs_py.joints import ADC_JOINTS, DEFAULT_CHAIN, JointConfig, config_from_values, short
from heli_msgs_py.joints import specs as joint_specs
from heli_msgs_py.spec import Spec, in_range

OK, WARN = "OK", "WARN"


class JointReader:
    """See the module docstring."""

    def __init__(self, cfg: JointConfig, dt: float = 0.02) -> None:
        self.cfg = cfg
        self.dt = dt
        self.monitors = [PotMonitor(p) for p in cfg.pots]
        self.counts: Counter[str] = Counter()
        self.last_fault = ""
        self._prev: Counter[str] = Counter()
        self._angle = dict.fromkeys(cfg.present, 0.0)
        self._lock = threading.Lock()  # read() on the reader thread, health() on the executor's

    def reset(self) -> None:
        """A link reconnect: the monitors forget their history."""
        for m in self.monitors:
            m.reset()

    def _joint_rates(self, gyro: np.ndarray | None) -> dict[str, float | None]:
        """Euler-angle rates of the default chain from body rates (rad/s); None for another chain."""
        if gyro is None or tuple(self.cfg.chain) != DEFAULT_CHAIN:
            return dict.fromkeys(self.cfg.present)
        p, q, r = (float(x) for x in gyro)
        phi, th = self._angle.get("gimbal_roll", 0.0), self._angle.get("gimbal_pitch", 0.0)
        c = max(math.cos(th), 1e-3)
        s = q * math.sin(phi) + r * math.cos(phi)
        rates = {"gimbal_roll": p + s * math.tan(th), "gimbal_pitch": q * math.cos(phi) - r * math.sin(phi), "gimbal_yaw": s / c}
        return {n: rates[n] for n in self.cfg.present}

    def read(self, adc: Sequence[int], gyro: np.ndarray | None = None) -> tuple[list[str], list[float]]:
        """Checked calibrated angles (names, rad) of one sample's raw counts (wire order)."""
        if not self.cfg.n_fields:
            return [], []
        with self._lock:
            return self._read(adc, gyro)

    def _read(self, adc: Sequence[int], gyro: np.ndarray | None) -> tuple[list[str], list[float]]:
        self.counts["samples"] += 1
        if len(adc) < self.cfg.n_fields:
            self.counts["missing"] += 1
            return [], []
        rates = self._joint_rates(gyro)
        names, vals = [], []
        for name, pot, mon, c in zip(self.cfg.present, self.cfg.pots, self.monitors, adc, strict=False):
            a = float(pot.to_rad(c))
            kind = mon.check(int(c), a, rates[name], self.dt)
            if kind is not None:
                self.counts[f"faults.{name}.{kind}"] += 1
                self.counts["faults"] += 1
                self.last_fault = f"{short(name)} pot {kind} (counts {int(c)})"
                continue
            self._angle[name] = a
            names.append(name)
            vals.append(a)
        return names, vals

    def health(self) -> tuple[str, str, dict[str, object]]:
        """Level, message and values since the previous call (faults or missing fields: WARN)."""
        with self._lock:
            counts = Counter(self.counts)
        new = counts - self._prev
        self._prev = counts
        values: dict[str, object] = {"joints": ",".join(self.cfg.present), "joints.chain": ",".join(self.cfg.chain),
                                     "joints.mount_rpy": ",".join(f"{x:.6g}" for x in self.cfg.mount_rpy),
                                     **{k: v for k, v in sorted(counts.items())}}
        for name, pot in zip(self.cfg.present, self.cfg.pots, strict=True):
            acc = math.degrees(pot.accuracy_rad) if math.isfinite(pot.accuracy_rad) else -1.0
            values[f"joints.{short(name)}.accuracy_deg"] = acc  # the review puts it beside its score (-1: unknown)
        if self.last_fault:
            values["last_fault"] = self.last_fault
        bad = {k: v for k, v in new.items() if k.startswith("faults.") or k == "missing"}
        if bad:
            return WARN, "last period: " + ", ".join(f"{v} {k.removeprefix('faults.')}" for k, v in sorted(bad.items())), values
        if not new.get("samples"):
            return WARN, "no joint readings in the last period", values
        return OK, f"reading {', '.join(short(n) for n in self.cfg.present)}", values


def simulated_specs() -> list[Spec]:
    """plant_node's parameters of its simulated pots (and the ``joints.*`` calibration, heli_msgs_py.joints)."""
    return [
        Spec("joint_fields", 0, "simulated gimbal pots: the first n of pitch, roll, yaw (the wire's A0..A2); 0 = none, no "
             "joint_states", in_range(0, 3), read_only=True),
        Spec("pot_errors", False, "pots with the seeded gain/offset/nonlinearity errors of pot_sim.draw_truths(seed) (else "
             "nominal: the default joints.* calibration fits them)", read_only=True),
        Spec("pot_dropout", 0.0, "per-sample probability of a wiper dropout to a rail (a fault the reader leaves out)",
             in_range(0.0, 1.0), read_only=True),
        Spec("pot_open", "", "JOINT:FROM:TO: that pot open (reads a rail) from FROM to TO s of sim time, e.g. "
             "gimbal_roll:30:33; empty = never", _pot_open_check, read_only=True),
        *joint_specs(),
    ]


def parse_pot_open(text: str) -> tuple[str, float, float] | None:
    """``JOINT:FROM:TO`` -> (joint, from s, to s); '' -> None; ValueError if malformed."""
    if not str(text).strip():
        return None
    parts = str(text).strip().split(":")
    if len(parts) != 3 or parts[0] not in ADC_JOINTS:
        raise ValueError(f"pot_open {text!r}: expected JOINT:FROM:TO with JOINT one of {list(ADC_JOINTS)}")
    t0, t1 = float(parts[1]), float(parts[2])
    if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1):
        raise ValueError(f"pot_open {text!r}: need 0 <= FROM < TO (s)")
    return parts[0], t0, t1


def _pot_open_check(v: Any) -> str | None:
    try:
        parse_pot_open(v)
    except ValueError as e:
        return str(e)
    return None


class SimulatedJoints:
    """The plant's pots: true attitude -> raw counts (pot_sim) -> the same reader as interface_node."""

    def __init__(self, values: Mapping[str, Any], seed: int, noise_enabled: bool, dt: float) -> None:
        from heli_msgs_py.pot_sim import rig_pots

        self.cfg = config_from_values(values, int(values["joint_fields"]))
        self.pots = rig_pots(self.cfg.present, seed, bool(values["pot_errors"]), float(values["pot_dropout"]), noise_enabled)
        opened = parse_pot_open(str(values.get("pot_open", "")))
        if opened is not None and opened[0] in self.cfg.present:
            from dataclasses import replace

            from heli_msgs_py.pot_sim import PotFaults

            name, t0, t1 = opened
            faults = dict(self.pots.faults)
            faults[name] = replace(faults.get(name, PotFaults()), open_from_s=t0, open_until_s=t1)
            self.pots.faults = faults
        self.reader = JointReader(self.cfg, dt)
        self.injected: Counter[str] = Counter()  # the faults' truth (pot_sim's fault_log), "injected.<joint>.<kind>"

    def sample(self, t: float, rpy_flu: Sequence[float], gyro: np.ndarray | None) -> tuple[list[str], list[float]]:
        """Checked calibrated angles (names, rad) of the pots at true attitude ``rpy_flu`` (FLU ZYX, rad) at ``t`` s."""
        from heli_msgs_py.pot_sim import joint_truth

        counts = self.pots.read(t, joint_truth(rpy_flu, self.cfg.chain))
        log = self.pots.fault_log
        if log:  # counted, not kept (a long run would grow the list)
            for _, name, kind in log:
                self.injected[f"injected.{name}.{kind}"] += 1
            log.clear()
        return self.reader.read(counts, gyro)

    def health(self) -> tuple[str, str, dict[str, object]]:
        """The reader's health with the injected faults' counts beside its detected ones (a simulation's truth)."""
        level, message, values = self.reader.health()
        values.update(sorted(self.injected.items()))
        return level, message, values

    def reset(self) -> None:
        """Sim time back to 0: noise stream and fault checks restart."""
        self.pots.reset()
        self.reader.reset()
