"""StampGate: future/stale rejection, order, regression after the clock went back."""

from __future__ import annotations

import pytest

from heli_msgs_py.stamps import ACCEPT, FUTURE, OUT_OF_ORDER, REGRESSION, STALE, StampGate

S = 1_000_000_000
TS = 20_000_000


def test_future_stamp_is_rejected_and_never_becomes_latest():
    g = StampGate(S)
    now = 100 * S
    assert g.check(now, now) == ACCEPT
    assert g.check(now + 1000 * S, now) == FUTURE
    assert g.latest_ns == now
    # the next normal samples are accepted: nothing was poisoned
    for k in range(1, 5):
        assert g.check(now + k * TS, now + k * TS) == ACCEPT
    assert "ahead of" in g.why(FUTURE, now + 1000 * S, now)


def test_stale_and_window_edges():
    g = StampGate(S)
    now = 50 * S
    assert g.check(now - S - 1, now) == STALE
    assert g.check(now - S, now) == ACCEPT  # the window is inclusive
    assert g.check(now + S, now) == ACCEPT
    assert g.check(now + S + 1, now) == FUTURE
    assert "behind" in g.why(STALE, now - 2 * S, now)


def test_out_of_order_then_resync_after_a_stray():
    g = StampGate(S, resync=3)
    now = 10 * S
    assert g.check(now + S // 2, now) == ACCEPT  # a stray, half a second ahead (inside the window)
    assert g.check(now, now) == OUT_OF_ORDER
    assert g.check(now + TS, now + TS) == OUT_OF_ORDER
    assert g.check(now + 2 * TS, now + 2 * TS) == REGRESSION  # third in a row: re-anchored
    assert g.latest_ns == now + 2 * TS
    assert g.check(now + 3 * TS, now + 3 * TS) == ACCEPT
    # a single duplicate does not re-anchor
    assert g.check(now + 3 * TS, now + 3 * TS) == OUT_OF_ORDER
    assert g.check(now + 4 * TS, now + 4 * TS) == ACCEPT


def test_regression_when_the_clock_went_back_without_a_jump_callback():
    g = StampGate(S, resync=100)
    assert g.check(30 * S, 30 * S) == ACCEPT
    # plant restarted, the clock reads 0 again: the latest stamp is 30 s ahead of the clock
    assert g.check(0, 0) == REGRESSION
    assert "latest accepted 30.000 s" in g.why(REGRESSION, 0, 0)
    assert g.check(TS, TS) == ACCEPT


def test_reset_and_bad_arguments():
    g = StampGate(S)
    g.check(5 * S, 5 * S)
    g.reset()
    assert g.latest_ns is None
    assert g.check(4 * S, 4 * S) == ACCEPT
    with pytest.raises(ValueError):
        StampGate(0)
    with pytest.raises(ValueError):
        StampGate(S, resync=0)


def test_screen_counts_every_verdict_but_accept_with_its_reason():
    from heli_msgs_py.diagnostics import EventCounter

    g, ev = StampGate(S), EventCounter()
    now = 100 * S
    assert g.screen(now, now, ev) == ACCEPT
    assert g.screen(now + 1000 * S, now, ev) == FUTURE
    assert g.screen(now - TS, now, ev) == OUT_OF_ORDER
    assert dict(ev) == {FUTURE: 1, OUT_OF_ORDER: 1}
    assert "ahead of" in ev.last_reason[FUTURE] and "latest accepted 100.000 s" in ev.last_reason[OUT_OF_ORDER]
