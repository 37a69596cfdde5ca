"""Issue 11 item 2: actuator_cmd stamps outside the window around the latest sample stamp
(0, -2^31 s, 2^31-1 s, far future, stale) are rejected, counted in /diagnostics, and never
reach the servos; commands carrying only such stamps starve the watchdog (fail-safe)."""

from __future__ import annotations

import pytest
from faults.interface_pty import NEUTRAL
from faults.interface_rig import ERROR, WARN, go_live, interface_on_pty

from harness import wait_for
from heli_msgs_py.convert import command_msg

pytestmark = pytest.mark.node
S = 1_000_000_000
U_BAD = (0.5, -0.5, 0.5, -0.5)
SERVO_BAD = "61.1138.8961.1138.89"  # U_BAD through the default servo travel (110, 70, 110, 70 deg)
ABSOLUTE = {"zero": 0, "min_int32_s": -(2**31) * S, "max_int32_s": (2**31 - 1) * S}
RELATIVE = {"future_1000s": 1000 * S, "future_0.5s": S // 2, "stale_10s": -10 * S, "stale_3s": -3 * S}
KIND = {"zero": "stale", "min_int32_s": "stale", "max_int32_s": "future", "future_1000s": "future", "future_0.5s": "future",
        "stale_10s": "stale", "stale_3s": "stale"}


def test_faults_interface_out_of_window_command_stamps_rejected_and_never_reach_servos(procs, probe, tmp_path):
    # a wide window and timeout: the controller in this process may answer a sample late on this
    # loaded machine; its commands must not be the ones rejected (the count is exact)
    params = ("esc.arm_s:=0.0", "command.stamp_max_age_s:=2.0", "failsafe.timeout_samples:=25", "diagnostics_period_s:=0.05")
    with interface_on_pty(procs, probe, tmp_path, *params) as rig:
        _, dev, _, diags, ctl, _ = rig
        go_live(dev, diags, probe)
        # bad stamps interleaved with the controller's good commands, one at a time (each counted
        # before the next), published by the controller's thread on its (matched) publisher;
        # 5 rounds of every kind
        sent = dict.fromkeys(KIND, 0)
        total = 0
        for _ in range(5):
            for name in KIND:
                ctl.inject(lambda stamp, name=name: command_msg(ABSOLUTE[name] if name in ABSOLUTE else stamp + RELATIVE[name], U_BAD))
                sent[name] += 1
                total += 1
                diags.wait(": fail-safe", lambda lv, m, v, t=total: int(v["commands_rejected_stamp"]) >= t, 5, f"rejection {total}")
        stale = sum(v for k, v in sent.items() if KIND[k] == "stale")
        _, _, v = diags.latest(": fail-safe")
        assert int(v["commands_rejected_stamp"]) == total
        assert int(v["stamp_rejected.stale"]) == stale and int(v["stamp_rejected.future"]) == total - stale
        assert v["state"] == "active"  # the good commands kept the outputs live
        assert not any(ln[5:] == SERVO_BAD for _, ln in dev.lines()), "a command with a bad stamp reached the servos"

        # while rejecting, the node says so (WARN), it does not claim OK
        seen_warn = False
        for _ in range(40):
            ctl.inject(lambda stamp: command_msg(0, U_BAD))
            n = ctl.samples
            wait_for(lambda n=n: ctl.samples > n, 5, "the next sample")
            s = diags.latest(": fail-safe")
            seen_warn = seen_warn or (s[0] == WARN and "rejected" in s[1])
            if seen_warn:
                break
        assert seen_warn, diags.latest(": fail-safe")

        # only bad stamps: they are not valid commands, so the watchdog trips and the wire goes neutral
        ctl.send = False
        for k in range(50):
            ctl.inject(lambda stamp, k=k: command_msg(stamp + 1000 * S if k % 2 else 0, U_BAD))
            n = ctl.samples
            wait_for(lambda n=n: ctl.samples > n, 5, "the next sample")
            s = diags.latest(": fail-safe")
            if s[2]["state"] == "tripped":
                break
        lv, _msg, v = diags.wait(": fail-safe", lambda lv, m, v: v["state"] == "tripped", 5, "tripped")
        assert lv == ERROR and "no valid command" in v["reason"]
        assert dev.lines()[-1][1] == NEUTRAL
        assert not any(ln[5:] == SERVO_BAD for _, ln in dev.lines())
