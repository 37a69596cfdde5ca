"""Firmware figures in simavr (issue 22), printed with PASS/FAIL lines. All board times are AVR
time (cycles / 16 MHz) measured on the PWM pins; nothing here depends on host load except the
wall-clock speed line.

    source scripts/env.sh && python bench/bench_firmware.py [--trials 20] [--seed 1]

- flash / RAM of the release .elf (avr-size): fits the ATmega2560 (256 KiB / 8 KiB);
- worst-case CPU per 20 ms period while flying (commands every period, sensors, #JOINTS 3):
  the firmware's own `tick_max` (tick -> work done, from TCNT3) and the harness' busy cycles
  (not sleeping) per 20 ms window; goal < 50 % of 320000 cycles;
- board-side fail-safe: silence / garbage-only host after commands at a random phase, time from
  the end of the last valid command on the wire to the end of the first all-safe period;
  goal p99 <= 120 ms; still latched when commands come back (until #ARM);
- WDT: `#HANG` (debug .elf) at a random phase -> core reset -> safe pulses; goal <= 250 ms;
- the thesis' N1/N2/N3 echo (4.2.2.2): the host answers each sample at once with a command
  holding the sample's index; the pulse of the next period must carry it (N3 == N1) before
  the next sample; plus the largest host delay that still makes the next period.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from firmware_host import MS, PERIOD, SAFE_US, Host, command, first_safe_after, pulses_by_period  # noqa: E402

from heli_model_sim.avr_board import AvrBoard, debug_elf, default_elf  # noqa: E402

BUDGET = PERIOD  # cycles per 20 ms
FLASH, RAM = 256 * 1024, 8 * 1024


def verdict(ok: bool, what: str) -> bool:
    print(f"{'PASS' if ok else 'FAIL'}: {what}", flush=True)
    return ok


def size_figures() -> bool:
    out = subprocess.run(["avr-size", str(default_elf())], capture_output=True, text=True, check=True).stdout
    text, data, bss = (int(x) for x in out.splitlines()[1].split()[:3])
    flash, ram = text + data, data + bss
    print(f"avr-size {default_elf().name}: text {text} data {data} bss {bss} -> flash {flash} B ({100 * flash / FLASH:.1f} %), "
          f"static RAM {ram} B ({100 * ram / RAM:.1f} %, stack and line buffers on top)")
    return verdict(flash < FLASH and ram < RAM / 2, f"flash {flash} B < {FLASH}, static RAM {ram} B < {RAM // 2}")


def load_figures(seconds: float, rng: np.random.Generator) -> bool:
    with AvrBoard() as b:
        h = Host(b)
        for ch, v in enumerate((1.2, 2.5, 3.8)):
            b.set_adc_volts(ch, v)
        h.run(3 * PERIOD)
        h.send(b"#JOINTS 3")
        h.arm()
        t0 = time.perf_counter()
        for _ in range(int(seconds * 50)):
            b.set_imu_raw(rng.integers(-32768, 32768, size=9))
            h.send(command(np.r_[rng.uniform(0, 60), rng.uniform(0, 99.99, 4)].round(2)))
            h.run(PERIOD)
        wall = time.perf_counter() - t0
        st = h.last_status()
        tick_max = int(st["tick_max"])
        busy = b.busy_max_cycles
        print(f"flying {seconds:.0f} s (commands every 20 ms, 3 sensors, #JOINTS 3): tick_max {tick_max} cycles "
              f"({100 * tick_max / BUDGET:.2f} % of {BUDGET}), busy max {busy} cycles per 20 ms window "
              f"({100 * busy / BUDGET:.2f} %), mean busy {100 * b.busy_total_cycles / b.cycle:.2f} %; "
              f"status {st['state']} good {st['good']} bad {st['bad']} twi_err {st['twi_err']} tx_drop {st['tx_drop']}")
        print(f"simulation speed: {seconds / wall:.1f} x real time ({wall:.2f} s wall for {seconds:.0f} s AVR; uptime: "
              f"{os.getloadavg()[0]:.2f} load, machine shared)")
        ok = st["bad"] == "0" and st["tx_drop"] == "0" and st["twi_err"] == "0"
        return verdict(max(tick_max, busy) < BUDGET // 2 and ok, "worst-case cycles per 20 ms < 50 % of the budget, no bad/dropped line")


def failsafe_trial(mode: str, phase_ms: float, rng: np.random.Generator) -> tuple[float, bool]:
    with AvrBoard() as b:
        h = Host(b)
        h.run(3 * PERIOD)
        h.arm()
        h.run(PERIOD)
        last = 0
        for _ in range(12):
            c0 = b.cycle
            h.run(int(phase_ms * MS))
            last = h.send(command([20, 30, 70, 40, 60]))
            h.run_until(c0 + PERIOD)
        for _ in range(8):
            if mode == "garbage":
                h.send(bytes(rng.integers(32, 127, size=int(rng.integers(1, 40)), dtype=np.uint8)))
            h.run(PERIOD)
        safe = first_safe_after(pulses_by_period(h.all_edges()), last)
        lat = (safe[1] - last) / MS if safe else float("inf")
        n = len(h.all_edges())
        for _ in range(8):
            h.send(command([20, 30, 70, 40, 60]))
            h.run(PERIOD)
        after = pulses_by_period(h.all_edges()[n:])
        latched = bool(after) and all(np.allclose(w, SAFE_US, atol=1.0) for _, w in after)
        return lat, latched


def failsafe_figures(trials: int, rng: np.random.Generator) -> bool:
    ok = True
    for mode in ("silence", "garbage"):
        lat, latched = zip(*(failsafe_trial(mode, float(rng.uniform(0, 20)), rng) for _ in range(trials)), strict=True)
        a = np.array(lat)
        print(f"fail-safe {mode:8s} {trials} trials: last valid command -> safe pulses on all pins "
              f"min {a.min():.1f} p50 {np.percentile(a, 50):.1f} p99 {np.percentile(a, 99):.1f} max {a.max():.1f} ms; "
              f"latched after the host came back: {sum(latched)}/{trials}")
        ok &= verdict(np.percentile(a, 99) <= 120.0 and all(latched), f"{mode}: p99 <= 120 ms and latched until #ARM")
    return ok


def wdt_figures(trials: int, rng: np.random.Generator) -> bool:
    to_reset, to_safe, boots = [], [], 0
    for _ in range(trials):
        with AvrBoard(debug_elf()) as b:
            h = Host(b)
            h.run(3 * PERIOD)
            h.arm()
            for _ in range(5):
                h.send(command([40, 10, 90, 10, 90]))
                h.run(PERIOD)
            h.run(int(rng.uniform(0, 20) * MS))
            hang = h.send(b"#HANG")
            h.run(20 * PERIOD)
            safe = first_safe_after(pulses_by_period(h.all_edges()), hang)
            to_reset.append((b.last_reset_cycle - hang) / MS if b.reset_count == 1 else float("inf"))
            to_safe.append((safe[1] - hang) / MS if safe else float("inf"))
            st = h.last_status()
            boots += int(st["state"] == "latched" and st["cause"] == "wdt" and any(re.search(rb"reset=wdt$", ln) for _, ln in h.lines))
    r, s = np.array(to_reset), np.array(to_safe)
    print(f"WDT {trials} trials: #HANG -> core reset {r.min():.1f}..{r.max():.1f} ms, -> safe pulses on all pins "
          f"{s.min():.1f}..{s.max():.1f} ms (p99 {np.percentile(s, 99):.1f}); booted latched with reset=wdt: {boots}/{trials}")
    return verdict(s.max() <= 250.0 and boots == trials, "WDT recovery: safe within 250 ms, boots latched")


def echo_run(n: int, delay_ms: float) -> tuple[int, list[float]]:
    """Host answers each sample after delay_ms; returns (answers reaching the next period, latencies ms
    from the sample's newline to the rising edge of the pulse carrying its answer)."""
    with AvrBoard() as b:
        h = Host(b)
        h.run(3 * PERIOD)
        h.arm()
        h.run(PERIOD)
        answered = []
        for _ in range(n):
            k0 = len(h.samples())
            while len(h.samples()) == k0:
                h.run(MS // 20)
            k = len(h.samples())
            c_sample = h.samples()[-1][0]
            h.run(int(delay_ms * MS))
            answered.append((c_sample, k, h.send(command([0, 10 + k % 80, 50, 50, 50]))))
        h.run(3 * PERIOD)
        periods = pulses_by_period(h.all_edges())
        samples = [c for c, _ in h.samples()]
        ok, lat = 0, []
        for c_sample, k, _ in answered:
            nxt = next(((r, w) for r, w in periods if r > c_sample), None)
            want = 1000.0 + 10.0 * (10 + k % 80)
            if nxt and abs(nxt[1][1] - want) <= 1.0 and (k >= len(samples) or nxt[0] < samples[k]):
                ok += 1
                lat.append((nxt[0] - c_sample) / MS)
        return ok, lat


def echo_figures() -> bool:
    n = 100
    ok, lat = echo_run(n, 0.0)
    print(f"N1/N2/N3 echo, host answering at once: N3 == N1 in {ok}/{n} periods (thesis, Arduino at 50 Hz: 'OK'); "
          f"sample newline -> pulse with its answer {min(lat):.2f}..{max(lat):.2f} ms")
    budget = 0.0
    for d in np.arange(0.5, 20.0, 0.5):
        k, _ = echo_run(20, float(d))
        if k < 20:
            break
        budget = float(d)
    print(f"largest host delay (sample received -> command starts on the wire) that still reaches the next period: "
          f"{budget:.1f} ms (0.5 ms steps; the 26-byte command takes 2.26 ms on the wire)")
    return verdict(ok == n, "N3 == N1: the command of sample k reaches the pins at k+1")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=30.0, help="AVR seconds of flight for the load figures")
    a = ap.parse_args()
    for p in (default_elf(), debug_elf()):
        if not p.is_file():
            print(f"{p} not built: run `bash scripts/setup.sh`", file=sys.stderr)
            return 2
    rng = np.random.default_rng(a.seed)
    print(f"uptime: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    results = [size_figures(), load_figures(a.seconds, rng), failsafe_figures(a.trials, rng), wdt_figures(a.trials, rng), echo_figures()]
    print(f"{'PASS' if all(results) else 'FAIL'}: {sum(results)}/{len(results)} figures within their goals")
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
