"""``estimator.type: triad_only``: the TRIAD attitude of each sample (eq. 2.9), no filter.

Same alignment and references as the CEKF (heli_estimator.cekf_estimator), same gates on |a|,
|m| and the dip; each accepted sample's attitude is its TRIAD quaternion (sign-aligned with the
previous one), P = the TRIAD block of R (R0 + G eta_s G^T). Noisy (the thesis, procedure 1) and
defenceless against vibration: the reference point of the other filters. Config block
``triad_only.*`` (:class:`TriadOnlyConfig`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from heli_estimator.base import ConfigBlock, Vec3, check_pairs, check_values
from heli_estimator.cekf_estimator import GATE_RANGES, PAIR_DESCR, PAIR_RANGES, CekfEstimator
from heli_estimator.triad import TriadError


@dataclass
class TriadOnlyConfig(ConfigBlock):
    """Parameters ``triad_only.<field>`` of cekf_node (meaning as in the cekf block)."""

    p0: tuple[float, float] = (1e-6, 0.0)  # P of the first output after the alignment window
    r0: tuple[float, float] = (1e-6, 0.0)  # R0 (5x5) of the TRIAD comparison
    eta_accel: tuple[float, float] = (3.2e-3, 0.0)  # accel covariance, (m/s^2)^2
    eta_mag: tuple[float, float] = (7e-14, 0.0)  # mag covariance, T^2
    gates: bool = True  # skip samples with |a| off (keep the last attitude), gravity-only on a disturbed field
    accel_gate: float = 0.25  # | |a|/g - 1 | above this: sample skipped
    accel_soft: float = 0.0  # R *= 1 + (| |a|/g - 1 | / accel_soft)^2 (0: off)
    mag_norm_gate: float = 0.05  # | |m|/|m_ref| - 1 | above this: gravity-only
    mag_dip_gate: float = 0.035  # rad, |dip - dip_ref| above this: gravity-only
    accel_noise_tau: float = 1.0  # s, EMA of (|a| - g)^2: vibration variance added to eta_accel (0: off)
    heading_std: float = 1.0  # rad, heading std of the gravity-only comparison

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        **{k: PAIR_RANGES[k] for k in ("p0", "r0", "eta_accel", "eta_mag")}, **GATE_RANGES}
    LIVE: ClassVar[frozenset[str]] = frozenset(
        {"r0", "eta_accel", "eta_mag", "gates", "accel_gate", "accel_soft", "mag_norm_gate", "mag_dip_gate",
         "accel_noise_tau", "heading_std"})
    DESCR: ClassVar[dict[str, str]] = PAIR_DESCR

    def _check(self) -> str | None:
        return check_pairs(self, {"p0": 4, "r0": 5, "eta_accel": 3, "eta_mag": 3}) or check_values(
            self, positive=("accel_gate", "heading_std"), nonneg=("accel_soft", "accel_noise_tau", "mag_norm_gate", "mag_dip_gate"))


class TriadOnlyEstimator(CekfEstimator):
    """The CEKF's TRIAD comparison alone (``self.filter`` only holds the comparison's matrices)."""

    type_name: ClassVar[str] = "triad_only"

    @classmethod
    def default_config(cls) -> TriadOnlyConfig:  # type: ignore[override]
        return TriadOnlyConfig()

    def _load(self) -> None:
        if self.filter is not None:
            self._load_comparison(self.filter)

    def _update(self, g: Vec3, a: Vec3 | None, m: Vec3 | None, dt: float) -> None:
        flt = self.filter
        assert flt is not None
        if a is None:
            return
        try:
            weight, m_use = self._gate(a, m) if self.config.gates else (1.0, m)
            if weight <= 0.0:
                return
            flt.x = self.q
            flt.Fu = np.zeros((4, 3))
            y, R, _, kind = flt.comparison(a, m_use, max(weight, 1.0))
        except TriadError as e:
            self._count("triad_failed", str(e))
            return
        self.q = y[:4] / np.linalg.norm(y[:4])
        self.P = R[:4, :4]
        self.info.correction = kind
        self.info.triad_q = self.q
        self.counters[kind] += 1
