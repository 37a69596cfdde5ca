"""Firmware in the loop, the parts without the board (heli_model_sim.hil): host stamps -> the
truth of the line a sample came from, and the wall-clock pacing of AVR time. No ROS, no simavr
(tests/test_heli_model_sim_hil.py runs the real .elf)."""

from __future__ import annotations

import numpy as np
import pytest

from heli_model_sim.hil import F_CPU, Pacer, SampleRecord, Truth, TruthMatcher
from heli_msgs_py.sen10724 import Sen10724Calibration

CAL = Sen10724Calibration()


def rec(k: int, raw: np.ndarray) -> SampleRecord:
    return SampleRecord(raw, k * 320_000, Truth(k * 0.02, (1.0, 0.0, 0.0, float(k)), (0.0, 0.0, 0.0), ()), True)


def test_truth_matcher_finds_the_line_by_values_not_by_order():
    rng = np.random.default_rng(1)
    m = TruthMatcher(CAL)
    raws = [rng.integers(-3000, 3000, 9) for _ in range(10)]
    t0 = 1_000_000_000_000
    for k, r in enumerate(raws):
        m.forwarded(t0 + k * 20_000_000, rec(k, r))
    # the host stamps on arrival, up to a few periods late after a stall, and skips lines it lost
    for k, delay_ms in ((3, 1), (4, 70), (5, 55), (9, 0)):
        g, a, mag = CAL.raw_to_si(raws[k])
        tr = m.match(t0 + k * 20_000_000 + delay_ms * 1_000_000, g, a, mag)
        assert tr is not None and tr.q_wxyz[3] == k
    g, a, _ = CAL.raw_to_si(raws[2])
    assert m.match(t0 + 2 * 20_000_000 + 1_000_000, g, a).q_wxyz[3] == 2  # gyro + accel alone suffice
    # a stamp before the line reached the host cannot be that line's; nothing forwarded yet -> None
    g, a, mag = CAL.raw_to_si(raws[9])
    assert m.match(t0 + 8 * 20_000_000, g, a, mag).q_wxyz[3] != 9
    assert TruthMatcher(CAL).match(t0, g, a, mag) is None
    assert m.matched == 6 and TruthMatcher(CAL).unmatched == 0


def test_truth_matcher_equal_lines_take_the_latest_before_the_stamp():
    m = TruthMatcher(CAL)
    r = np.array([1, 2, 3, 4, 5, 6, 7, 8, 9])
    for k in range(4):
        m.forwarded(k * 20_000_000, rec(k, r))
    g, a, mag = CAL.raw_to_si(r)
    assert m.match(2 * 20_000_000 + 3_000_000, g, a, mag).q_wxyz[3] == 2


class FakeClock:
    def __init__(self) -> None:
        self.ns = 0

    def __call__(self) -> int:
        return self.ns


def test_pacer_due_cycles_lag_catch_up_and_slip():
    clk = FakeClock()
    p = Pacer(clk, max_lag_s=0.06)
    p.start(0)
    clk.ns = 10_000_000  # 10 ms of wall time
    assert p.due_cycle() == F_CPU // 100
    assert p.wait_ns(F_CPU // 50) == 10_000_000  # cycle of 20 ms is due in 10 ms
    assert p.check(F_CPU // 100) == 0.0 and p.slips == 0
    clk.ns = 60_000_000  # 50 ms behind: caught up (no slip)
    assert p.check(F_CPU // 100) == pytest.approx(0.05) and p.slips == 0
    clk.ns = 200_000_000  # 190 ms behind: slipped, counted, re-anchored
    assert p.check(F_CPU // 100) == 0.0 and p.slips == 1 and p.slipped_s == pytest.approx(0.19)
    assert p.due_cycle() == F_CPU // 100 and p.max_lag_s == pytest.approx(0.19)
    mean, mx = p.period_lag()
    assert mx == pytest.approx(0.19) and mean == pytest.approx((0.0 + 0.05 + 0.19) / 3)
    assert p.period_lag() == (0.0, 0.0)
