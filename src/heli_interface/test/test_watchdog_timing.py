"""Latched fail-safe (both directions, on wall time), command stamp window, timing figures (no ROS)."""

import pytest

from heli_interface.timing import TimingStats
from heli_interface.watchdog import Watchdog, stamp_verdict

MS = 1_000_000


def active(n: int = 5) -> tuple[Watchdog, int]:
    """A watchdog with outputs live at t = 0 (20 ms period)."""
    w = Watchdog(timeout_samples=n, period_s=0.02)
    w.on_sample(0)
    assert w.on_command(0) == (True, "") and w.output_enabled
    return w, 0


def test_waiting_needs_fresh_samples_and_link_before_outputs_go_live():
    w = Watchdog(timeout_samples=5, period_s=0.02)
    assert w.timeout_ns == 100 * MS and w.deadline_ns() is None and w.check(10**12) is None  # waiting never trips
    assert w.on_command(0) == (False, "no fresh valid sample") and w.state == "waiting"
    w.on_sample(0)
    assert w.on_command(1 * MS, link_up=False) == (False, "link down")
    assert w.on_command(101 * MS)[0] is False  # the only sample is older than 5 periods
    assert w.on_command(100 * MS)[0] and w.state == "active"


def test_silence_trips_at_n_periods_after_the_last_valid_sample():
    w, _ = active()
    for k in range(1, 20):  # samples and commands every 20 ms: never trips
        w.on_sample(k * 20 * MS)
        assert w.on_command(k * 20 * MS + 3 * MS)[0]
        assert w.check(k * 20 * MS + 10 * MS) is None
    last = 19 * 20 * MS
    assert w.deadline_ns() == last + 100 * MS
    assert w.check(last + 100 * MS) is None
    reason = w.check(last + 100 * MS + 1)
    assert reason and "no valid sample for 100 ms" in reason and w.state == "tripped" and w.trip_causes["sample_timeout"] == 1


def test_commands_stopping_trip_even_while_samples_flow():
    w, _ = active()
    for k in range(1, 6):
        w.on_sample(k * 20 * MS)
        assert w.check(k * 20 * MS) is None
        assert w.samples_since_command == k
    w.on_sample(120 * MS)
    assert "no valid command for 100 ms" in (w.check(100 * MS + 1) or "")
    assert w.trip_causes == {"command_timeout": 1}


def test_link_error_latches_and_only_clear_plus_fresh_command_resumes():
    w, _ = active()
    assert w.on_link_error(5 * MS, "port vanished") and w.latched and "port vanished" in w.reason
    w.on_sample(10 * MS)  # the port came back and streams: still latched
    assert w.on_command(11 * MS) == (False, "fail-safe latched (link error: port vanished): call ~/clear_failsafe")
    assert w.ignored_while_latched == 1 and not w.output_enabled
    assert w.clear(12 * MS, link_up=False) == (False, "cannot clear: link down")
    assert w.clear(500 * MS)[0] is False  # no fresh sample
    assert w.clear(12 * MS)[0] and w.state == "cleared" and not w.output_enabled
    assert w.check(50 * MS) is None  # samples fresh enough
    assert w.on_command(20 * MS)[0] and w.state == "active"
    assert w.on_link_error(21 * MS, "x") and w.trips == 2


def test_cleared_relatches_on_a_new_fault_and_waiting_ignores_link_errors():
    w, _ = active()
    w.on_link_error(1 * MS, "gone")
    w.on_sample(2 * MS)
    assert w.clear(3 * MS)[0]
    assert "no valid sample" in (w.check(103 * MS) or "") and w.state == "tripped" and w.trips == 2
    fresh = Watchdog()
    assert not fresh.on_link_error(0, "not yet plugged in") and fresh.state == "waiting"
    assert not fresh.clear(0)[0]


def test_live_timing_change_moves_the_deadline():
    w, _ = active(n=5)
    w.set_timing(10, 0.01)
    assert w.timeout_ns == 100 * MS
    w.set_timing(2, 0.01)
    assert w.check(21 * MS) is not None
    with pytest.raises(ValueError):
        w.set_timing(1, 0.02)


def test_start_latched_and_bad_timeout():
    w = Watchdog(start_latched=True)
    assert w.state == "tripped" and w.trip_causes["start_latched"] == 1
    with pytest.raises(ValueError):
        Watchdog(timeout_samples=1)


@pytest.mark.parametrize(
    ("stamp_s", "kind"),
    [(0.0, "stale"), (-(2.0**31), "stale"), (2.0**31 - 1, "future"), (1000.0 + 1e3, "future"), (1000.0 - 10.0, "stale"),
     (1000.0 - 0.1, None), (1000.0, None), (1000.02, None), (1000.0201, "future")],
)
def test_command_stamp_window_around_the_latest_sample(stamp_s, kind):
    latest = 1000 * 10**9
    assert stamp_verdict(round(stamp_s * 1e9), latest, 100 * MS, 20 * MS) == kind
    assert stamp_verdict(latest, None, 100 * MS, 20 * MS) == "no_sample"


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
