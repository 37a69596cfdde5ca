"""The board-side fail-safe of the rig's firmware, measured on its PWM pins in simavr (hil_node,
issue 22): a few trials of each trigger (bench/bench_hil.py runs 20 of each and the 60 s closed
loop). Servos neutral and ESC idle within 120 ms (AVR time) of the last valid command, and still
latched when the host comes back until it re-arms. Real processes: hil_node with the .elf,
interface_node for the SIGKILL trigger, this test's own raw host for the others."""

from __future__ import annotations

import hil_failsafe as hf
import pytest

pytestmark = [pytest.mark.node, pytest.mark.slow]
LIMIT_S = 0.120


def _check(trials: list[hf.Trial]) -> None:
    for t in trials:
        print(f"{t.trigger}: safe {t.latency_s * 1e3 if t.latency_s is not None else float('nan'):.1f} ms after the last valid "
              f"command (AVR time), latched until re-arm {t.latched_until_rearm} ({t.valid_after} valid lines ignored), "
              f"host stall {t.host_stall}, live before {t.live_before}")
    clean = [t for t in trials if not t.host_stall]
    assert clean, "every trial had a host stall"
    for t in clean:
        assert t.live_before, t  # the board was armed and flying before the trigger
        assert t.latency_s is not None and 0.0 < t.latency_s < LIMIT_S, t
        assert t.latched_until_rearm and t.valid_after >= 10, t


@pytest.mark.parametrize("trigger", ["garbage", "pty_closed"])
def test_board_failsafe_on_the_pins_raw_host(procs, tmp_path, trigger):
    board = hf.start_board(procs, tmp_path)
    _check(hf.raw_trials(board, tmp_path, trigger, 3))


def test_board_failsafe_on_the_pins_interface_sigkill(procs, probe, tmp_path):
    hf.start_board(procs, tmp_path)
    _check(hf.kill_trials(procs, probe, tmp_path, 2))
