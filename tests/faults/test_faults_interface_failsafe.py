"""Issue 11 item 1: interface_node with live outputs loses its sensor stream (silence,
garbage-only lines, the port vanishes) or its commands -> latched fail-safe: the neutral line
on the wire, ERROR with the reason in /diagnostics, and only ~/clear_failsafe plus a fresh
arming sequence brings the throttle back; a reconnect alone never does.

The device is an independent pty written with literal bytes (faults/interface_pty.py), not
the project's firmware emulator; interface_node, the probe and DDS are real.
"""

from __future__ import annotations

import pytest
from faults.interface_pty import NEUTRAL, PtyDevice, Streamer
from faults.interface_rig import (
    CLEAR,
    ERROR,
    WARN,
    Diags,
    esc_percent,
    first_neutral_after,
    go_live,
    interface_on_pty,
    is_live,
    start_interface,
)
from std_srvs.srv import Trigger

from harness import wait_for

pytestmark = pytest.mark.node
N, PERIOD_S = 5, 0.02  # failsafe.timeout_samples default, rate_hz 50
TIMEOUT_MS = N * PERIOD_S * 1e3
MARGIN_MS = 150.0  # host scheduling on this shared 2-core machine (the benchmark measures the figure)


def _trip_latency_ms(dev: PtyDevice, st: Streamer) -> float:
    """ms from the last valid line written to the first neutral line read back."""
    hit = wait_for(lambda: first_neutral_after(dev, st.last_valid_ns), 5, "the neutral line after the last valid sample")
    return (hit[0] - st.last_valid_ns) / 1e6


def _assert_latched_for(dev: PtyDevice, diags: Diags, since: int, n_ignored: int) -> None:
    """Commands flow again (samples back) but the node stays latched: only neutral lines."""
    base = int(diags.latest(": fail-safe")[2]["ignored_while_latched"])
    diags.wait(": fail-safe", lambda lv, m, v: int(v["ignored_while_latched"]) >= base + n_ignored, 10, f"{n_ignored} ignored commands")
    after = [ln for _, ln in dev.lines()[since:]]
    assert after and all(ln == NEUTRAL for ln in after), sorted(set(after))
    lv, msg, v = diags.latest(": fail-safe")
    assert lv == ERROR and v["state"] == "tripped" and "FAIL-SAFE" in msg, msg


def _clear_and_rearm(probe, dev: PtyDevice, diags: Diags, arm_s: float) -> None:
    """~/clear_failsafe -> the servos follow the next command, the ESC holds idle for arm_s, then ramps."""
    n0 = len(dev.lines())
    res = probe.call(Trigger, CLEAR, Trigger.Request())
    assert res.success, res.message
    go_live(dev, diags, probe, after=n0, esc_at_least=50.0)
    esc = [esc_percent(ln) for _, ln in dev.lines()[n0:] if is_live(ln)]
    assert esc[0] == 0.0  # the first live line after the clear: servos follow, ESC at idle
    # the last arming sequence (go_live may have cleared a legitimate re-trip on this loaded machine)
    z = max(i for i, x in enumerate(esc) if x == 0.0)
    idle = next((z - i for i in range(z, -1, -1) if esc[i] != 0.0), z + 1)
    assert idle >= 0.7 * arm_s / PERIOD_S, f"ESC idle for only {idle} lines after the clear (arm_s {arm_s})"
    ramp = esc[z + 1 :]
    assert ramp == sorted(ramp) and ramp[-1] == 50.0  # ramped up to esc.run_throttle, never a jump


def test_faults_interface_silence_and_garbage_only_lines_latch_failsafe(procs, probe, tmp_path):
    with interface_on_pty(procs, probe, tmp_path, "esc.arm_s:=0.3", "esc.ramp_per_s:=5.0", period_s=PERIOD_S) as rig:
        _, dev, st, diags, _, _ = rig
        go_live(dev, diags, probe, esc_at_least=50.0)
        lv, msg, _ = diags.wait(": fail-safe", lambda lv, m, v: v["state"] == "active" and lv == 0, 10, "OK while live")

        # 1. silence (two trials of the latency; bench/bench_failsafe.py runs 20)
        for trial in range(2):
            st.set("silent")
            lat = _trip_latency_ms(dev, st)
            print(f"silence: neutral on the wire {lat:.1f} ms after the last valid sample (timeout {TIMEOUT_MS:.0f} ms)")
            assert TIMEOUT_MS - 5 <= lat <= TIMEOUT_MS + MARGIN_MS
            lv, msg, v = diags.wait(": fail-safe", lambda lv, m, v: v["state"] == "tripped", 5, "tripped")
            assert lv == ERROR and "no valid sample" in v["reason"] and int(v["trips.sample_timeout"]) >= trial + 1
            lv, msg, _ = diags.latest(": link")
            assert lv == ERROR and "no valid sample" in msg, msg
            n = len(dev.lines())
            st.set("valid")  # the stream is back, the controller answers again: still latched
            _assert_latched_for(dev, diags, n, 25 if trial == 0 else 5)
            _clear_and_rearm(probe, dev, diags, 0.3)

        # 2. garbage-only lines (the port streams, nothing parses)
        n_err = int(diags.latest(": link")[2]["parse_errors"])
        st.set("garbage")
        lat = _trip_latency_ms(dev, st)
        print(f"garbage only: neutral on the wire {lat:.1f} ms after the last valid sample")
        assert TIMEOUT_MS - 5 <= lat <= TIMEOUT_MS + MARGIN_MS
        lv, msg, v = diags.wait(": link", lambda lv, m, v: int(v["parse_errors"]) >= n_err + 10, 5, "garbage counted")
        assert lv == ERROR and "no valid sample" in msg, msg
        kinds = {k for k, x in v.items() if k.startswith("parse_error.") and int(x) > 0}
        assert len(kinds) >= 5, kinds
        lv, _, v = diags.latest(": fail-safe")
        assert lv == ERROR and v["state"] == "tripped" and "no valid sample" in v["reason"]
        t_trip = first_neutral_after(dev, st.last_valid_ns)[0]
        wait_for(lambda: len([1 for t, _ in dev.lines() if t >= t_trip]) >= 5, 5, "neutral lines keep coming")
        assert all(ln == NEUTRAL for t, ln in dev.lines() if t >= t_trip)


def test_faults_interface_vanished_port_latches_and_reconnect_never_resumes_throttle(procs, probe, tmp_path):
    with interface_on_pty(procs, probe, tmp_path, "esc.arm_s:=0.3", "esc.ramp_per_s:=5.0", period_s=PERIOD_S) as rig:
        link, dev, st, diags, _, _ = rig
        go_live(dev, diags, probe, esc_at_least=50.0)
        st.stop()
        dev.vanish()  # unplugged: the node's reads fail, the link disappears
        lv, msg, v = diags.wait(": fail-safe", lambda lv, m, v: v["state"] == "tripped", 5, "tripped on the link error")
        assert lv == ERROR and "link error" in v["reason"], v
        lv, msg, _ = diags.wait(": link", lambda lv, m, v: v["open"] == "False", 5, "link down")
        assert lv == ERROR and "not open" in msg

        dev2 = PtyDevice(link)  # plugged back in, streaming at once; the controller answers again
        st2 = Streamer(dev2, PERIOD_S)
        try:
            wait_for(lambda: dev2.lines(), 10, "a line on the reconnected port")
            assert dev2.lines()[0][1] == NEUTRAL
            diags.wait(": link", lambda lv, m, v: int(v["reopens"]) >= 1 and lv == 0, 10, "link OK after the reopen")
            _assert_latched_for(dev2, diags, 0, 25)
            _clear_and_rearm(probe, dev2, diags, 0.3)
        finally:
            st2.stop()
            dev2.close()


def test_faults_interface_commands_stop_latch_failsafe(procs, probe, tmp_path):
    with interface_on_pty(procs, probe, tmp_path, "esc.arm_s:=0.1", "esc.ramp_per_s:=5.0", period_s=PERIOD_S) as rig:
        _, dev, _, diags, ctl, _ = rig
        go_live(dev, diags, probe, esc_at_least=50.0)
        ctl.send = False
        t_stop = ctl.last_sent_ns  # (the controller's last publish; read again below once it is final)
        hit = wait_for(lambda: first_neutral_after(dev, t_stop), 5, "the neutral line after the last command")
        lat = (hit[0] - ctl.last_sent_ns) / 1e6
        print(f"commands stopped: neutral on the wire {lat:.1f} ms after the last command was published")
        assert lat <= TIMEOUT_MS + MARGIN_MS
        lv, _, v = diags.wait(": fail-safe", lambda lv, m, v: v["state"] == "tripped", 5, "tripped")
        assert lv == ERROR and "no valid command" in v["reason"] and int(v["trips.command_timeout"]) >= 1
        wait_for(lambda: len([1 for t, _ in dev.lines() if t > hit[0]]) >= 10, 5, "neutral lines per sample")
        assert all(ln == NEUTRAL for t, ln in dev.lines() if t >= hit[0])
        diags.wait(": link", lambda lv, m, v: lv == 0, 5, "the link itself stays OK (samples flow)")
        lv, _msg, v = diags.latest(": fail-safe")
        assert lv == ERROR  # the node as a whole is not OK


def test_faults_interface_waiting_is_warn_never_ok(procs, probe, tmp_path):
    """No command yet, or the device silent from the start: WARN / ERROR, never OK."""
    link = tmp_path / "tty"
    dev = PtyDevice(link)
    diags = Diags(probe)
    start_interface(procs, link)
    st = None
    try:
        lv, msg, _ = diags.wait(": link", lambda lv, m, v: lv == ERROR, 15, "ERROR: a silent device")
        assert "no valid sample" in msg
        st = Streamer(dev, PERIOD_S)
        diags.wait(": link", lambda lv, m, v: lv == 0, 10, "link OK once valid samples flow")
        lv, msg, v = diags.wait(": fail-safe", lambda lv, m, v: True, 5, "fail-safe status")
        assert lv == WARN and v["state"] == "waiting" and "waiting" in msg
        assert all(ln == NEUTRAL for _, ln in dev.lines()) and len(dev.lines()) >= 10
    finally:
        if st is not None:
            st.stop()
        dev.close()
