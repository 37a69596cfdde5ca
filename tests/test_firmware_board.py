"""The real firmware .elf in simavr (heli_model_sim.avr_board): boot, PWM pulses on the pins,
commands, the ESC guard, the board-side watchdog, bad lines, ADC and TWI data, WDT recovery.

All times are AVR time (cycles / 16 MHz) measured on the pins; no wall-clock pacing, so these
run faster than real time. A missing toolchain or build is a failure (scripts/setup.sh builds).
"""

from __future__ import annotations

import re
from collections.abc import Iterator

import numpy as np
import pytest
from firmware_host import MS, PERIOD, SAFE_US, Host, command, first_safe_after, pulses_by_period

from heli_interface.protocol import parse_sample
from heli_model_sim.avr_board import AvrBoard, debug_elf, default_elf


def _require_build() -> None:
    missing = [p for p in (default_elf(), debug_elf()) if not p.is_file()]
    assert not missing, f"firmware not built: {missing} (run `bash scripts/setup.sh` or `make -C firmware all debug`)"


@pytest.fixture
def host() -> Iterator[Host]:
    _require_build()
    with AvrBoard() as b:
        yield Host(b)


def _arm_and_fly(h: Host, percents: list[list[float]] | np.ndarray) -> list[int]:
    """#ARM, then one command per 20 ms period, then one period more; returns the cycles at
    which each command had left the wire."""
    h.run(3 * PERIOD)
    h.arm()
    h.run(PERIOD)
    sent = []
    for p in percents:
        sent.append(h.send(command(p)))
        h.run(PERIOD)
    h.run(PERIOD)
    return sent


def _assert_latched_until_arm(h: Host, percent: list[float]) -> None:
    """The host comes back with commands: the outputs stay safe (latched) until #ARM, then
    follow the commands again (ESC from idle)."""
    n = len(h.all_edges())
    for _ in range(10):
        h.send(command(percent))
        h.run(PERIOD)
    after = pulses_by_period(h.all_edges()[n:])
    assert after
    for _, w in after:
        np.testing.assert_allclose(w, SAFE_US, atol=0.2)
    assert h.last_status()["state"] == "latched"
    h.arm()
    h.run(PERIOD // 2)
    armed_at = h.send(command([0, *percent[1:]]))
    h.run(3 * PERIOD)
    w = next(w for r, w in pulses_by_period(h.all_edges()) if r > armed_at)
    np.testing.assert_allclose(w, 1000.0 + 10.0 * np.array([0, *percent[1:]]), atol=1.0)


def test_boot_line_status_and_safe_pulses(host: Host) -> None:
    host.run(10 * PERIOD)
    samples = host.samples()
    assert 9 <= len(samples) <= 11, len(samples)  # one per tick
    first = host.lines[0][1]
    assert re.fullmatch(rb"#HELI_RIG fw=\S+ mcu=atmega2560 f_cpu=16000000 proto=1 reset=por", first), first
    st = host.last_status()
    assert st["state"] == "latched" and st["cause"] == "boot" and st["wdt"] == "0", st
    periods = pulses_by_period(host.all_edges())
    assert len(periods) >= 8
    for _, w in periods:
        np.testing.assert_allclose(w, SAFE_US, atol=0.2)
    rises = np.array([r for r, _ in periods])
    np.testing.assert_allclose(np.diff(rises), PERIOD, atol=2)  # 50 Hz from the timer


def test_commands_while_armed_set_pulse_widths(host: Host) -> None:
    rng = np.random.default_rng(3)
    cmds = rng.uniform(0, 99.99, size=(12, 5)).round(2)
    cmds[:, 0] = 0.0  # ESC stays at idle here (its slew guard: test below)
    sent = _arm_and_fly(host, cmds)
    periods = pulses_by_period(host.all_edges())
    for c_sent, p in zip(sent, cmds, strict=True):
        nxt = [w for r, w in periods if r > c_sent]
        want = 1000.0 + 10.0 * p
        np.testing.assert_allclose(nxt[0], want, atol=1.0, err_msg=f"command {p} sent at {c_sent}")
    assert int(host.last_status()["good"]) == len(cmds)


def test_a_burst_of_host_bytes_reaches_the_firmware_whole(host: Host) -> None:
    """3120 bytes queued at once: the shim feeds them at the wire's rate into simavr's 64-byte
    UART FIFO (held on XOFF), so none is lost: every line arrives as a valid command."""
    host.run(3 * PERIOD)
    n = 120
    done = host.send(command([10, 20, 30, 40, 50]) * n)
    host.run_until(done + 2 * PERIOD)
    st = host.last_status()
    assert (int(st["good"]), int(st["bad"]), int(st["rx_ovf"])) == (n, 0, 0), st


def test_commands_while_latched_are_counted_not_acted_on(host: Host) -> None:
    host.run(3 * PERIOD)
    for _ in range(10):
        host.send(command([50, 10, 20, 30, 40]))
        host.run(PERIOD)
    for _, w in pulses_by_period(host.all_edges()):
        np.testing.assert_allclose(w, SAFE_US, atol=0.2)
    st = host.last_status()
    assert st["state"] == "latched" and int(st["good"]) == 10 and st["bad"] == "0", st


def test_esc_slew_limit_on_the_pin(host: Host) -> None:
    target = 80.0  # 1800 us
    cmds = [[target, 50, 50, 50, 50]] * 100 + [[0.0, 50, 50, 50, 50]] * 3
    sent = _arm_and_fly(host, cmds)
    periods = pulses_by_period(host.all_edges())
    esc = np.array([w[0] for r, w in periods if r > sent[0]])
    rise = np.diff(esc[: 100 - 1])
    assert rise.max() <= 10.0 + 0.2, rise.max()  # ESC_SLEW_US_PER_TICK = 10 us per 20 ms
    assert esc[0] <= 1000.0 + 10.0 + 0.2  # after the re-arm it starts at idle
    assert abs(esc[: 100 - 1].max() - 1800.0) <= 1.0  # reaches the target (800 us in 80 ticks)
    fall = [w[0] for r, w in periods if r > sent[100]]
    assert abs(fall[0] - 1000.0) <= 0.2, fall[:3]  # falls at once


@pytest.mark.parametrize("phase_ms", [0.5, 6.0, 12.0, 19.0])
def test_silence_goes_safe_within_120ms_and_stays_latched_until_arm(host: Host, phase_ms: float) -> None:
    host.run(3 * PERIOD)
    host.arm()
    # align the host to the board's samples, then command at phase_ms after each sample
    host.run(PERIOD)
    last = 0
    for _ in range(15):
        c0 = host.board.cycle
        host.run(int(phase_ms * MS))
        last = host.send(command([30, 20, 80, 60, 40]))
        host.run_until(c0 + PERIOD)
    host.run(10 * PERIOD)  # silence
    periods = pulses_by_period(host.all_edges())
    moved = [w for r, w in periods if r < last]
    np.testing.assert_allclose(moved[-1][1:], [1200, 1800, 1600, 1400], atol=1.0)
    assert 1100.0 < moved[-1][0] <= 1300.0  # the ESC on its way up (slew guard)
    safe = first_safe_after(periods, last)
    assert safe is not None
    latency_ms = (safe[1] - last) / MS
    assert latency_ms <= 120.0, f"safe pulses {latency_ms:.2f} ms after the last valid command"
    assert latency_ms >= 80.0, f"latched too early: {latency_ms:.2f} ms"  # 5 ticks of silence
    st = host.last_status()
    assert st["state"] == "latched" and st["cause"] == "timeout", st
    _assert_latched_until_arm(host, [30, 20, 80, 60, 40])

def test_garbage_only_host_goes_safe_counted_never_acted_on(host: Host) -> None:
    rng = np.random.default_rng(7)
    sent = _arm_and_fly(host, [[0, 40, 40, 40, 40]] * 5)
    last_valid = sent[-1]
    garbage = [
        b"50.0050.0050.0050.0050.0",  # 24 chars
        b"50.0050.0050.0050.0050.000",  # 26 chars
        b"50,0050.0050.0050.0050.00",  # wrong separator
        b"5a.0050.0050.0050.0050.00",
        b"-1.0050.0050.0050.0050.00",
        b"#ARMED",
        b"#JOINTS 7",
        b"#HANG",  # the release build has no #HANG
        b"",
        b"x" * 200,  # overlong: one bad line
    ]
    while len(garbage) < 30:
        g = bytes(rng.integers(0, 256, size=int(rng.integers(1, 60)), dtype=np.uint8))
        garbage.append(g.replace(b"\n", b"?"))
    for g in garbage:
        host.send(g)
        host.run(PERIOD)
    host.run(5 * PERIOD)
    st = host.last_status()
    assert st["state"] == "latched" and st["cause"] == "timeout", st
    assert int(st["bad"]) == len(garbage), (st, len(garbage))
    assert int(st["good"]) == 5
    assert host.board.reset_count == 0
    periods = pulses_by_period(host.all_edges())
    for r, w in periods:
        if r > last_valid:
            # only the last valid command's widths or the safe ones, never anything else
            ok = np.allclose(w, [1000, 1400, 1400, 1400, 1400], atol=1.0) or np.allclose(w, SAFE_US, atol=1.0)
            assert ok, w
    safe = first_safe_after(periods, last_valid)
    assert safe is not None and (safe[1] - last_valid) / MS <= 120.0


def test_release_build_survives_random_bytes_and_keeps_its_50hz_tick(host: Host) -> None:
    """5 s of random bytes (newlines included) at the full wire rate: no reset, no bad output,
    one sample per tick throughout, outputs safe (nothing armed it: '#ARM' never forms)."""
    rng = np.random.default_rng(5)
    host.run(3 * PERIOD)
    blob = bytes(rng.integers(0, 256, size=5 * 11520, dtype=np.uint8)).replace(b"#", b"$")
    n0 = len(host.samples())
    done = host.send(blob)
    host.run_until(done)
    host.run(PERIOD)
    got = len(host.samples()) - n0
    expect = (done - 3 * PERIOD) // PERIOD
    assert abs(got - expect) <= 2, (got, expect)
    assert host.board.reset_count == 0
    st = host.last_status()
    assert st["state"] == "latched" and int(st["bad"]) > 100 and st["good"] == "0", st
    for _, w in pulses_by_period(host.all_edges()):
        np.testing.assert_allclose(w, SAFE_US, atol=0.2)


def test_joints_adc_fields_follow_set_adc_volts(host: Host) -> None:
    volts = [1.0, 2.5, 4.2]
    for ch, v in enumerate(volts):
        host.board.set_adc_volts(ch, v)
    host.run(3 * PERIOD)
    assert all(len(ln.split(b",")) == 9 for _, ln in host.samples())  # default: unchanged line
    host.send(b"#JOINTS 3")
    host.run(3 * PERIOD)
    assert any(ln == b"#OK JOINTS 3" for _, ln in host.lines)
    last = host.samples()[-1][1].split(b",")
    assert len(last) == 12
    counts = np.array([int(x) for x in last[9:]])
    np.testing.assert_allclose(counts, np.array(volts) / 5.0 * 1023.0, atol=1.0)
    host.send(b"#JOINTS 1")
    host.run(2 * PERIOD)
    assert len(host.samples()[-1][1].split(b",")) == 10
    host.send(b"#JOINTS 4")
    host.run(2 * PERIOD)
    assert any(ln.startswith(b"#ERR") for _, ln in host.lines)
    assert len(host.samples()[-1][1].split(b",")) == 10  # the bad config line changed nothing
    host.run(50 * PERIOD)
    assert host.last_status()["bad"] == "1"


def test_twi_data_reach_the_sample_line_as_arduino_u(host: Host) -> None:
    host.run(3 * PERIOD)
    assert any(ln == b"#SENSORS adxl345=ok itg3200=ok hmc5843=ok" for _, ln in host.lines)
    b = host.board
    # the init sequence of DESIGN.md erratum 14 reached the chips
    assert b.twi_register(0x53, 0x2D) == 0x08 and b.twi_register(0x53, 0x31) == 0x00
    assert b.twi_register(0x68, 0x16) == 0x1B and b.twi_register(0x1E, 0x02) == 0x00
    rng = np.random.default_rng(11)
    for _ in range(5):
        raw = rng.integers(-32768, 32768, size=9)
        raw[0], raw[4] = -1, 32767
        b.set_imu_raw(raw)
        n = len(host.samples())
        host.run(PERIOD)
        line = host.samples()[n][1]
        fields = [int(x) for x in line.split(b",")]
        assert fields == [int(x) & 0xFFFF for x in raw]  # %u: two's complement as 0..65535
        np.testing.assert_array_equal(parse_sample(line), raw)  # the host's parser reads it back


def test_hang_in_debug_build_wdt_reset_safe_within_250ms_boots_latched() -> None:
    _require_build()
    with AvrBoard(debug_elf()) as b:
        h = Host(b)
        sent = _arm_and_fly(h, [[60, 10, 90, 10, 90]] * 5)
        assert h.board.reset_count == 0
        hang_at = h.send(b"#HANG")
        h.run(30 * PERIOD)
        assert b.reset_count == 1
        reset_ms = (b.last_reset_cycle - hang_at) / MS
        assert 50 <= reset_ms <= 200, reset_ms  # WDTO_120MS after the last wdt_reset
        periods = pulses_by_period(h.all_edges())
        before = [w for r, w in periods if sent[-1] < r < hang_at]
        assert not np.allclose(before[-1], SAFE_US, atol=1.0)  # it was flying
        safe = first_safe_after(periods, hang_at)
        assert safe is not None
        assert (safe[1] - hang_at) / MS <= 250.0
        boots = [ln for _, ln in h.lines if ln.startswith(b"#HELI_RIG")]
        assert len(boots) == 2 and boots[1].endswith(b"reset=wdt"), boots
        st = h.last_status()
        assert st["state"] == "latched" and st["wdt"] == "1" and st["cause"] == "wdt", st
        _assert_latched_until_arm(h, [60, 10, 90, 10, 90])

def test_echo_command_of_sample_k_reaches_the_pins_before_sample_k_plus_1(host: Host) -> None:
    """Thesis 4.2.2.2 (N1/N2/N3): the host answers each sample at once with a command that
    encodes the sample's index k; the pulse of period k+1 must carry k, before sample k+1."""
    host.run(3 * PERIOD)
    host.arm()
    host.run(PERIOD)
    answered = []
    for _ in range(40):
        n = len(host.samples())
        # run in 0.1 ms steps until a new sample line is complete, then answer it at once
        while len(host.samples()) == n:
            host.run(MS // 10)
        k = len(host.samples())
        servo = 10.0 + (k % 80)  # N2 = k, encoded in the collective servo
        answered.append((host.samples()[-1][0], k, host.send(command([0, servo, 50, 50, 50]))))
    host.run(2 * PERIOD)
    periods = pulses_by_period(host.all_edges())
    samples = [c for c, _ in host.samples()]
    for c_sample, k, c_sent in answered:
        nxt = next((r, w) for r, w in periods if r > c_sent)
        assert abs(nxt[1][1] - (1000.0 + 10.0 * (10.0 + (k % 80)))) <= 1.0  # N3 == N1
        assert nxt[0] < samples[k] if k < len(samples) else True  # before sample k+1 (index k)
        assert nxt[0] - c_sample < PERIOD
