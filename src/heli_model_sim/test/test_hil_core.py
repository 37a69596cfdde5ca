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
    assert p.due_cycle() == 2 * CHUNK  # the wall clock asks for 10 ms, the bucket allows its 2 ms burst
    assert p.wait_ns(F_CPU // 50) == 10_000_000  # cycle of 20 ms is due in 10 ms
    assert p.check(F_CPU // 100) == 0.0 and p.slips == 0 and not p.catching_up
    clk.ns = 60_000_000  # 50 ms behind: caught up (no slip), at the bounded rate from here
    assert p.check(F_CPU // 100) == pytest.approx(0.05) and p.slips == 0 and p.catching_up and p.catch_ups == 1
    assert p.due_cycle() == F_CPU // 100 + 2 * CHUNK
    clk.ns = 200_000_000  # 190 ms behind: slipped, counted, re-anchored
    assert p.check(F_CPU // 100) == 0.0 and p.slips == 1 and p.slipped_s == pytest.approx(0.19)
    assert p.due_cycle() == F_CPU // 100 and p.max_lag_s == pytest.approx(0.19) and not p.catching_up
    mean, mx = p.period_lag()
    assert mx == pytest.approx(0.19) and mean == pytest.approx((0.0 + 0.05 + 0.19) / 3)
    assert p.period_lag() == (0.0, 0.0)


CHUNK = F_CPU // 1000  # hil_node's 1 ms chunks
PERIOD = F_CPU // 50  # the board's 50 Hz sample lines


def stepper(p: Pacer, clk: FakeClock, wall_ms: float, stalls: list[tuple[float, float]], host_ms: float | None = None,
            chunk_wall_ms: float = 0.0) -> tuple[np.ndarray, list[int]]:
    """hil_node's stepping loop on a fake clock (0.1 ms steps; a chunk takes ``chunk_wall_ms`` of
    wall time, 0: the burst's worst case), with the host in the loop when ``host_ms`` is given: it
    answers each sample line ``host_ms`` of wall time after the chunk that sent it ran, its line
    queued when the stepper next looks. In each of ``stalls`` (start ms, length ms) the stepper
    does nothing (the process alone was descheduled). Returns the AVR cycle at every 0.1 ms and
    the cycle each of the host's lines was queued at."""
    cycle, queued, answers, busy_until, trace = 0, [], [], -1, []
    p.start(0)
    for tick in range(round(wall_ms * 10)):
        clk.ns = tick * 100_000
        trace.append(cycle)
        if any(a <= tick / 10 < a + n for a, n in stalls) or clk.ns < busy_until:
            continue
        while answers and answers[0] <= clk.ns:
            answers.pop(0)
            queued.append(cycle)
        due = p.due_cycle()
        for _ in range(4):
            if cycle >= due:
                break
            cycle += CHUNK
            busy_until = clk.ns + round(chunk_wall_ms * 1e6)
            if host_ms is not None and cycle % PERIOD == 0:  # a sample line left in this chunk
                answers.append(clk.ns + round(host_ms * 1e6))
        p.check(cycle)
    return np.asarray(trace), queued


def longest_gap_ms(queued: list[int]) -> float:
    return float(np.max(np.diff(queued))) * 1e3 / F_CPU


@pytest.mark.parametrize("chunk_wall_ms", [0.0, 0.25])  # 0.25: simavr's ~4x real time on this machine
def test_pacer_catches_up_at_the_bounded_rate_and_a_stall_leaves_no_credit(chunk_wall_ms):
    """After a 40 ms stall AVR time runs at most 1.25x the wall clock (+ the 2 ms burst), also when
    a second one (30 ms) comes while it catches up (a stall adds no credit); the lag is caught up."""
    clk = FakeClock()
    p = Pacer(clk, max_lag_s=0.06, catch_up_rate=0.25, burst_s=0.002)
    trace, _ = stepper(p, clk, 700.0, [(100.0, 40.0), (200.0, 30.0)], chunk_wall_ms=chunk_wall_ms)
    for w in (10, 50, 200, 1000):  # windows of 1, 5, 20 and 100 ms of wall time
        ahead = (trace[w:] - trace[:-w]) - 1.25 * w * CHUNK / 10
        assert ahead.max() <= 2 * CHUNK + CHUNK, (w, ahead.max() / CHUNK)
    # one catch-up: the second stall came while the first was caught up
    assert p.slips == 0 and p.catch_ups == 1 and not p.catching_up and abs(p.lag_s(int(trace[-1]))) < 0.002


def test_pacer_stall_of_this_process_is_no_host_silence_to_the_board():
    """The process alone stalls 59 ms (just under max_lag_s; the host runs on, but gets no sample to
    answer). Caught up in one burst, the samples of the stall ran at once and the host's answers
    (``host_ms`` later, wall time) reached the board after it had run the whole lag: it saw about
    80 ms without a command in a 20 ms stream, where its watchdog latches (80-100 ms, by the tick's
    phase), whatever the host's latency. At 1.25x the longest gap is the period + (1 + 0.25) x the
    host's latency (an answer that came during the stall is queued where the stall began) + one
    chunk; the lag is still caught up, nothing slipped. So also with a second stall while the
    first is caught up."""
    for host_ms in (5.0, 20.0):
        worst = {}
        for rate in (100.0, 0.25):  # 100: the burst of before
            gaps = []
            for start in np.arange(200.0, 220.0, 2.0):  # every phase of the stall against the samples
                for stalls in ([(start, 59.0)], [(start, 35.0), (start + 70.0, 25.0)]):
                    clk = FakeClock()
                    p = Pacer(clk, max_lag_s=0.06, catch_up_rate=rate, burst_s=0.002)
                    trace, q = stepper(p, clk, 1000.0, stalls, host_ms)
                    gaps.append(longest_gap_ms(q))
                    assert p.slips == 0 and abs(p.lag_s(int(trace[-1]))) < 0.025
            worst[rate] = max(gaps)
        assert worst[100.0] >= 78.0, worst
        assert worst[0.25] <= 20.0 + 1.25 * host_ms + 1.0, worst


def test_pacer_without_stall_the_host_stream_is_the_period():
    clk = FakeClock()
    p = Pacer(clk, max_lag_s=0.06, catch_up_rate=0.25, burst_s=0.002)
    _, q = stepper(p, clk, 400.0, [], 5.0)
    assert longest_gap_ms(q) == pytest.approx(20.0, abs=1.0) and p.catch_ups == 0
