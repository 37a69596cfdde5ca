"""Latched fail-safe and timing figures (no ROS)."""

import pytest

from heli_interface.timing import TimingStats
from heli_interface.watchdog import Watchdog


def test_trip_on_nth_sample_then_latched_until_clear_and_fresh_command():
    w = Watchdog(timeout_samples=3)
    assert not w.output_enabled and not w.on_sample()  # waiting: no trip before the first command
    assert w.on_command() and w.output_enabled
    assert [w.on_sample() for _ in range(3)] == [False, False, True]
    assert w.state == "tripped" and w.trips == 1 and w.latched
    assert not w.on_command()  # commands resuming do not drive the outputs
    assert w.ignored_while_latched == 1 and not w.output_enabled
    ok, _ = w.clear()
    assert ok and w.state == "cleared" and not w.output_enabled
    w.on_sample()
    assert not w.output_enabled  # still neutral until a fresh command
    assert w.on_command() and w.output_enabled
    assert not w.clear()[0]


def test_commands_every_sample_never_trip():
    w = Watchdog(timeout_samples=2)
    w.on_command()
    for _ in range(100):
        assert not w.on_sample()
        w.on_command()
    assert w.trips == 0


def test_start_latched_and_bad_timeout():
    assert Watchdog(start_latched=True).state == "tripped"
    with pytest.raises(ValueError):
        Watchdog(timeout_samples=1)


def test_timing_delay_latency_and_jitter():
    t = TimingStats(nominal_period_ns=20_000_000)
    stamps = [i * 20_000_000 + (1_000_000 if i % 2 else 0) for i in range(10)]  # +-1 ms jitter
    for i, s in enumerate(stamps):
        t.on_sample(s, read_ns=100_000)
        if i < 6:
            assert t.on_command(s, s + 3_000_000) == 0  # answered before the next sample
    t.on_sample(10 * 20_000_000, 100_000)
    assert t.on_command(stamps[8], 10 * 20_000_000 + 5_000_000) == 2  # two newer samples already read
    assert t.on_command(123, 0) is None
    s = t.summary()
    assert s["on_time_share"] == pytest.approx(6 / 7)
    assert s["late_2plus_share"] == pytest.approx(1 / 7)
    assert s["commands_unmatched"] == 1
    assert s["jitter_us_max_abs"] == pytest.approx(1000.0)
    assert s["latency_ms_mean"] == pytest.approx((6 * 3 + (10 * 20 + 5 - 8 * 20)) / 7)
    assert s["read_us_max"] == pytest.approx(100.0)
