"""Issue 11 item 3 (interface): SIGINT / SIGTERM with live outputs -> the neutral line goes on
the wire first (no live line after it), the process exits 0, no traceback in its log."""

from __future__ import annotations

import signal

import pytest
from faults.interface_pty import NEUTRAL
from faults.interface_rig import esc_percent, go_live, interface_on_pty, is_live

from harness import wait_for

pytestmark = pytest.mark.node


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_faults_interface_signal_sends_neutral_first_and_exits_0(procs, probe, tmp_path, sig):
    # a slow ramp: the reader thread writes a ramp line on every sample, the executor one per
    # command, so the signal lands while both threads write to the device
    with interface_on_pty(procs, probe, tmp_path, "esc.arm_s:=0.0", "esc.ramp_per_s:=0.05") as rig:
        _, dev, _, diags, _, node = rig
        go_live(dev, diags, probe, esc_at_least=0.5)
        n = len(dev.lines())
        wait_for(lambda: len(dev.lines()) >= n + 10, 5, "10 more live lines")
        node.signal(sig)
        rc = node.wait(15)
        lines = [ln for _, ln in dev.lines()]
        log = node.log()
        assert rc == 0, log
        assert "Traceback" not in log and "Error" not in log.replace("[ERROR]", ""), log
        assert lines[-1] == NEUTRAL
        first_neutral = next(i for i in range(n, len(lines)) if lines[i] == NEUTRAL)
        assert all(ln == NEUTRAL for ln in lines[first_neutral:]), lines[first_neutral:]  # neutral first, nothing live after it
        assert is_live(lines[first_neutral - 1]) and esc_percent(lines[first_neutral - 1]) > 0.0  # it was spinning up
