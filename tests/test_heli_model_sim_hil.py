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


def test_truth_from_the_first_sample_once_its_reader_listens(procs, probe, tmp_path):
    """launch_rig --hil's start: hil_node takes the samples (start_truth_subscribers) only once its
    truth topics have their reader, and the interface streams (start_subscribers) only once hil_node
    and the other reader are matched on imu/data_raw. A reader of both that comes last gets the
    stream and its truth from publication number 1, the first truth for the first sample (a
    fresh-clone CI run of main had no /heli/ground_truth at all in a --hil bag)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
    from sensor_msgs.msg import Imu, JointState

    from harness import wait_for
    from heli_msgs_py import topics
    from heli_msgs_py.diagnostics import values_of
    from heli_msgs_py.timeutil import stamp_to_ns

    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    board = procs.node("heli_model_sim", "hil_node", "-p", f"link:={tmp_path / 'tty'}", "-p", "diagnostics_period:=0.25",
                       "-p", "start_truth_subscribers:=1", name="hil")
    wait_for(lambda: (tmp_path / "tty").exists(), 30, "hil_node's pty")
    iface = procs.node("heli_interface", "interface_node", "-p", f"serial.port:={tmp_path / 'tty'}", "-p", "diagnostics_period:=0.25",
                       "-p", "start_subscribers:=2", name="interface")

    def status(suffix: str):
        for arr in reversed(list(diags)):
            for st in arr.status:
                if st.name.endswith(suffix):
                    return (st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)), st.message, values_of(st)
        return None

    # both wait: hil_node for its truth reader, the interface (samples read from the board) for its readers
    wait_for(lambda: (h := status(": hil")) and h[2]["host_connected"] == "True" and status(": link"), 30,
             "the interface on hil_node's pty")
    hil, link = status(": hil"), status(": link")
    got: dict[str, list[tuple[int, int]]] = {t: [] for t in ("imu", "gt", "rates", "rotor")}

    def keep(key: str):
        def cb(m, info) -> None:
            got[key].append((int(info["publication_sequence_number"]), stamp_to_ns(m.header.stamp)))
        return cb

    probe.node.create_subscription(Imu, topics.IMU_RAW, keep("imu"), 100)
    for key, ty, topic in (("gt", QuaternionStamped, topics.GROUND_TRUTH), ("rates", Vector3Stamped, topics.GROUND_TRUTH_RATES),
                           ("rotor", JointState, topics.ROTOR_STATE)):
        probe.node.create_subscription(ty, topic, keep(key), 100)
    wait_for(lambda: all(len(v) >= 50 for v in got.values()), 30, "50 samples with their truth")
    for key, v in got.items():
        assert [n for n, _ in v[:50]] == list(range(1, 51)), (key, v[:3])  # from the first one published, none lost
    assert got["gt"][0][1] == got["imu"][0][1], (got["gt"][:2], got["imu"][:2])  # the first sample's truth
    assert hil[0] == 1 and "for 0 of 1 ground_truth readers" in hil[1] and hil[2]["truth_readers_wait"] == "True", hil
    assert link[0] == 1 and "stream held" in link[1], link
    assert "truth readers matched after" in board.log() and "stream started" in iface.log()
