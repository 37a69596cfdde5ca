"""ClockOffset: the clock offset of a shell's input stamps, decided by magnitude (synced,
compensated, refused), robust to a stray stamp, never lowered by a growing latency."""

from __future__ import annotations

import math

import pytest

from heli_msgs_py import shell_offset as so

MS = 1_000_000
S = 1000 * MS
TS = 20 * MS  # 50 Hz


def feed(c: so.ClockOffset, offset_ns: int, n: int, latency_ns: int = MS, k0: int = 0, t0: int = 1000 * S) -> list[str | None]:
    """n inputs from a source whose clock is ``offset_ns`` ahead, each ``latency_ns`` on the way."""
    out = []
    for k in range(k0, k0 + n):
        send = t0 + k * TS  # node clock at sending
        out.append(c.observe(send + offset_ns, send + latency_ns))
    return out


def test_one_clock_is_synced_and_nothing_is_held():
    c = so.ClockOffset()
    assert feed(c, 0, so.SETTLE + 5) == [None] * (so.SETTLE + 5)
    assert c.state == so.SYNCED and c.correction_ns == 0
    assert c.offset_ns == -MS  # the offset less the transport latency
    assert "within clock_offset_tolerance" in c.why()


@pytest.mark.parametrize("offset_s", [0.5, -0.5])
def test_half_a_second_is_measured_then_compensated(offset_s):
    c = so.ClockOffset(inputs="imu")
    off = round(offset_s * S)
    got = feed(c, off, so.SETTLE)
    assert got[:-1] == [so.DROP_MEASURING] * (so.SETTLE - 1) and got[-1] is None  # held while measuring, not judged
    assert c.state == so.COMPENSATED
    assert c.correction_ns == off - MS
    assert feed(c, off, 5, k0=so.SETTLE) == [None] * 5
    why = c.why()
    assert f"{offset_s:+.3f} s" in why or f"{(off - MS) * 1e-9:+.3f} s" in why
    assert "compensated" in why and "imu" in why


@pytest.mark.parametrize("offset_s", [5.0, -5.0])
def test_five_seconds_is_refused_naming_the_offset(offset_s):
    c = so.ClockOffset(inputs="attitude")
    off = round(offset_s * S)
    got = feed(c, off, 3 * so.SETTLE)
    assert got[:so.SETTLE - 1] == [so.DROP_MEASURING] * (so.SETTLE - 1)
    assert got[so.SETTLE - 1:] == [so.DROP_REFUSED] * (2 * so.SETTLE + 1)  # every later input dropped
    assert c.refused and c.state == so.REFUSED
    assert f"{(off - MS) * 1e-9:+.3f} s" in c.why() and "beyond clock_offset_limit 1 s" in c.why()
    vals = c.take_window()
    assert vals["clock_offset_state"] == so.REFUSED and vals["clock_offset_ms"] == pytest.approx((off - MS) / MS)


def test_refused_until_the_clocks_are_synchronised():
    c = so.ClockOffset()
    feed(c, 5 * S, so.SETTLE)
    assert c.refused
    got = feed(c, 0, so.SETTLE, k0=so.SETTLE)  # the rig's clock stepped to the right time (NTP)
    assert got[:-1] == [so.DROP_REFUSED] * (so.SETTLE - 1) and got[-1] is None
    assert c.state == so.SYNCED


def test_one_stray_stamp_does_not_move_the_decision():
    c = so.ClockOffset()
    c.observe(1000 * S + 1000 * S, 1000 * S)  # one stamp 1000 s ahead among the first inputs
    feed(c, 0, so.SETTLE - 1, k0=1)
    assert c.state == so.SYNCED and c.correction_ns == 0


def test_a_growing_latency_never_lowers_the_correction():
    """A link that gets slow (200 ms queued) must still show as stale inputs: the correction stays."""
    c = so.ClockOffset()
    feed(c, S // 2, so.SETTLE)
    before = c.correction_ns
    feed(c, S // 2, 50, latency_ns=200 * MS, k0=so.SETTLE)
    assert c.correction_ns == before
    feed(c, S // 2, 5, latency_ns=MS // 2, k0=so.SETTLE + 50)  # a smaller latency than any before: closer
    assert c.correction_ns == before + MS // 2


def test_a_stamp_far_ahead_after_the_decision_is_left_to_the_stamp_gate():
    c = so.ClockOffset()
    feed(c, S // 2, so.SETTLE)
    before = c.correction_ns
    assert c.observe(2000 * S, 1000 * S) is None  # not dropped here: the gate rejects it (future_stamp)
    assert c.correction_ns == before


def test_within_tolerance_inputs_are_judged_while_measuring():
    c = so.ClockOffset()
    assert c.observe(1000 * S + 5 * MS, 1000 * S) is None
    assert c.state == so.MEASURING


def test_sim_time_measures_nothing():
    c = so.ClockOffset(enabled=False)
    assert feed(c, 5 * S, 3 * so.SETTLE) == [None] * (3 * so.SETTLE)
    assert c.state == so.SIM_TIME and c.correction_ns == 0 and "sim time" in c.why()
    assert math.isnan(c.take_window()["clock_offset_ms"])


def test_reset_and_configure_measure_anew():
    c = so.ClockOffset()
    feed(c, S // 2, so.SETTLE)
    assert c.state == so.COMPENSATED
    c.configure(0.02, 0.1)
    assert c.state == so.MEASURING and c.correction_ns == 0
    feed(c, S // 2, so.SETTLE)
    assert c.refused  # 0.5 s is beyond the new 0.1 s limit


def test_window_figure_is_the_largest_stamp_minus_reception_and_rolls():
    c = so.ClockOffset()
    feed(c, 0, 3, latency_ns=3 * MS)
    c.observe(1000 * S, 1000 * S + MS)
    assert c.take_window()["clock_offset_window_ms"] == pytest.approx(-1.0)
    assert math.isnan(c.take_window()["clock_offset_window_ms"])


def test_specs_have_finite_ranges():
    for sp in so.specs("imu"):
        assert sp.bounds is not None and all(math.isfinite(b) for b in sp.bounds)
        assert sp.validate(sp.default) is None and sp.validate(-1.0) is not None


def test_holding_while_measuring_is_a_warning_not_a_stop():
    c = so.ClockOffset()
    assert not c.holding
    c.observe(1000 * S + S // 2, 1000 * S)
    assert c.holding and "measuring" in c.why()
    feed(c, S // 2, so.SETTLE)
    assert not c.holding and c.state == so.COMPENSATED


def test_screen_gives_the_corrected_clock_or_counts_the_drop():
    from heli_msgs_py.diagnostics import EventCounter

    c, ev = so.ClockOffset(inputs="imu"), EventCounter()
    off = S // 2
    send = 1000 * S
    assert c.screen(send + off, send + MS, ev) is None  # measuring: held, counted with the reason
    assert dict(ev) == {so.DROP_MEASURING: 1} and "measuring the clock offset" in ev.last_reason[so.DROP_MEASURING]
    feed(c, off, so.SETTLE, k0=1, t0=send)
    assert c.state == so.COMPENSATED
    k = so.SETTLE + 1
    recv = send + k * TS + MS
    assert c.screen(send + k * TS + off, recv, ev) == recv + c.correction_ns
    assert sum(dict(ev).values()) == 1  # an input judged is not counted
    assert so.ClockOffset(enabled=False).screen(0, 5 * S, ev) == 5 * S  # sim time: the node clock as it is
