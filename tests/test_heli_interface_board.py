"""interface_node against a board that speaks the rig firmware's '#' lines (issue 22), played by
this test's own raw writer on a pty (not the project's emulator): the re-arm line only on an
operator's arm action, the board status in /diagnostics, nothing new for a board without '#' lines."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

from harness import wait_for
from heli_interface.protocol import REARM_LINE, LineFramer, format_sample
from heli_interface.pty_device import Pty
from heli_msgs_py import topics
from heli_msgs_py.convert import command_msg, imu_to_numpy
from heli_msgs_py.diagnostics import values_of

pytestmark = pytest.mark.node
RAW = [12, -40, 250, 3, -5, 7, 100, -200, 300]
CLEAR = f"{topics.NAMESPACE}/{topics.INTERFACE_NODE}/clear_failsafe"


class RawBoard:
    """A minimal firmware look-alike on a pty: 50 Hz sample lines, a boot line, '#STATUS' lines
    (every 0.2 s) with the state this writer is told to report, and every host line kept."""

    def __init__(self, link: Path, hash_lines: bool = True) -> None:
        self.pty = Pty(link)
        self.hash_lines = hash_lines
        self.state, self.cause = "latched", "boot"
        self.rx: list[bytes] = []
        self.connects = 0
        self._framer = LineFramer()
        self._stop = False
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def arms(self) -> int:
        return sum(1 for ln in list(self.rx) if ln == REARM_LINE)

    def _write(self, data: bytes) -> None:
        with contextlib.suppress(OSError):
            os.write(self.pty.master, data)

    def _run(self) -> None:
        connected = False
        k = 0
        nxt = time.monotonic()
        while not self._stop:
            try:
                data = os.read(self.pty.master, 4096)
            except OSError:
                data = b""
            for ln in self._framer.feed(data):
                self.rx.append(ln)
                if ln == REARM_LINE and self.hash_lines:
                    self.state, self.cause = "armed", "none"
                    self._write(self._status())
            if not self.pty.host_connected():
                connected = False
                time.sleep(0.005)
                continue
            if not connected:
                connected = True
                self.connects += 1
                if self.hash_lines:
                    self._write(b"#HELI_RIG fw=9.9.9 mcu=atmega2560 f_cpu=16000000 proto=1 reset=por\n")
            now = time.monotonic()
            if now >= nxt:
                nxt = max(nxt + 0.02, now - 0.02)
                self._write(format_sample(RAW, unsigned=True))
                k += 1
                if self.hash_lines and k % 10 == 0:
                    self._write(self._status())
            time.sleep(0.002)

    def _status(self) -> bytes:
        return f"#STATUS t=1 state={self.state} since=0 good=5 bad=1 rearms=0 wdt=0 esc_us=1000 cause={self.cause}\n".encode()

    def close(self) -> None:
        self._stop = True
        self._th.join(2)
        self.pty.close()


def board_status(diags) -> tuple[int, str, dict] | None:
    for arr in reversed(list(diags)):
        for st in arr.status:
            if st.name.endswith(": board"):
                lv = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
                return lv, st.message, values_of(st)
    return None


def statuses(diags) -> set[str]:
    return {st.name for arr in list(diags) for st in arr.status}


def interface(procs, link: Path, *extra: str, name: str = "interface"):
    return procs.node("heli_interface", "interface_node", "-p", f"serial.port:={link}", "-p", "diagnostics_period_s:=0.2",
                      *extra, name=name)


def test_arm_only_on_operator_action_and_board_state_in_diagnostics(procs, probe, tmp_path):
    board = RawBoard(tmp_path / "tty")
    try:
        diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
        node = interface(procs, tmp_path / "tty")
        st = wait_for(lambda: (s := board_status(diags)) and "waiting for arm" in s[1] and s, 30, "board latched WARN")
        assert st[0] == 1 and st[2]["board.version"] == "9.9.9"  # WARN, never OK while latched
        n_rx = len(board.rx)
        wait_for(lambda: len(board.rx) >= n_rx + 50, 20, "50 more host lines")
        assert board.arms() == 0  # a connect alone never arms the board
        # the operator's arm: ~/clear_failsafe arms a board that booted latched while the host has not tripped
        res = probe.call(Trigger, CLEAR, Trigger.Request())
        assert res.success and "board re-armed" in res.message, res.message
        wait_for(lambda: board.arms() == 1, 5, "the re-arm line")
        wait_for(lambda: (s := board_status(diags)) and s[0] == 0, 10, "board armed OK")
        board.state, board.cause = "latched", "timeout"  # the board trips itself
        st = wait_for(lambda: (s := board_status(diags)) and s[0] == 2 and s, 10, "board latched ERROR after arm")
        assert "after it was armed" in st[1]
        # the host restarts (SIGKILL, new process): the board stays latched, nothing re-arms it
        node.signal(signal.SIGKILL)
        wait_for(lambda: not board.pty.host_connected(), 10, "host gone")
        diags.clear()
        interface(procs, tmp_path / "tty", name="interface2")
        wait_for(lambda: board.connects >= 2, 20, "host back")
        st = wait_for(lambda: (s := board_status(diags)) and s, 20, "board status after the restart")
        n_rx = len(board.rx)
        wait_for(lambda: len(board.rx) >= n_rx + 50, 20, "50 host lines after the restart")
        assert board.arms() == 1 and st[0] == 1 and "waiting for arm" in st[1]
    finally:
        board.close()


def test_arm_on_start_arms_once_when_the_loop_runs(procs, probe, tmp_path):
    board = RawBoard(tmp_path / "tty")
    try:
        diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
        interface(procs, tmp_path / "tty", "-p", "board.arm_on_start:=true")
        st = wait_for(lambda: (s := board_status(diags)) and s, 30, "board status")
        n_rx = len(board.rx)
        wait_for(lambda: len(board.rx) >= n_rx + 50, 20, "50 more host lines")
        assert board.arms() == 0 and st[0] == 1  # no loop yet (no commands): not armed
        # a controller answering each sample: the outputs go live, the arm follows after ARM_SETTLE_S
        pub = probe.publisher(type(command_msg(0, [0, 0, 0, 0])), topics.ACTUATOR_CMD)
        probe.node.create_subscription(Imu, topics.IMU_RAW, lambda m: pub.publish(command_msg(imu_to_numpy(m)[0], [0.1, 0, 0, 0])), 10)
        wait_for(lambda: board.arms() == 1, 30, "the re-arm line once the loop runs")
        wait_for(lambda: (s := board_status(diags)) and s[0] == 0, 10, "board armed OK")
        n_rx = len(board.rx)
        wait_for(lambda: len(board.rx) >= n_rx + 50, 20, "50 more host lines")
        assert board.arms() == 1
    finally:
        board.close()


def test_board_without_hash_lines_gets_no_arm_and_no_board_status(procs, probe, tmp_path):
    board = RawBoard(tmp_path / "tty", hash_lines=False)
    try:
        diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
        interface(procs, tmp_path / "tty", "-p", "board.arm_on_start:=true")
        wait_for(lambda: ": link" in " ".join(statuses(diags)) and len(board.rx) >= 50, 30, "link status and 50 host lines")
        res = probe.call(Trigger, CLEAR, Trigger.Request())
        assert not res.success  # as today: nothing tripped, nothing to clear
        n_rx = len(board.rx)
        wait_for(lambda: len(board.rx) >= n_rx + 25, 20, "25 more host lines")
        assert board.arms() == 0 and not any(n.endswith(": board") for n in statuses(diags))
        assert not any(ln.startswith(b"#") for ln in board.rx)
    finally:
        board.close()


def link_status(diags) -> tuple[int, str, dict] | None:
    for arr in reversed(list(diags)):
        for st in arr.status:
            if st.name.endswith(": link"):
                lv = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
                return lv, st.message, values_of(st)
    return None


def test_the_run_starts_when_its_readers_listen_first_sample_to_the_recorder(procs, probe, tmp_path):
    """start_subscribers (launch_rig's hardware runs: cekf + recorder): the stream is held (samples
    read, none published, not armed; WARN) until imu/data_raw has that many matched readers; then the
    first sample the interface publishes is its publication number 1 at this reader (a late reader
    missed none: in a fresh-clone CI run of a293e5f the recorder had no imu/data_raw sample after 180
    commands answered),
    and the arm follows the loop (board.arm_on_start)."""
    board = RawBoard(tmp_path / "tty")
    try:
        diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
        node = interface(procs, tmp_path / "tty", "-p", "board.arm_on_start:=true", "-p", "start_subscribers:=1")
        wait_for(lambda: link_status(diags), 30, "the link status")
        n_rx = len(board.rx)
        wait_for(lambda: len(board.rx) >= n_rx + 50, 20, "50 more host lines (1 s of samples read)")
        held = link_status(diags)
        assert board.arms() == 0
        # the reader (a controller answering each sample, as in the test above); its first sample's number
        pub = probe.publisher(type(command_msg(0, [0, 0, 0, 0])), topics.ACTUATOR_CMD)
        seqs: list[int] = []

        def on_imu(m, info) -> None:
            seqs.append(int(info["publication_sequence_number"]))
            pub.publish(command_msg(imu_to_numpy(m)[0], [0.1, 0, 0, 0]))

        probe.node.create_subscription(Imu, topics.IMU_RAW, on_imu, 10)
        wait_for(lambda: board.arms() == 1, 30, "the re-arm line once the loop runs")
        assert seqs[:50] == list(range(1, 51)), seqs[:60]  # nothing was published before this reader listened, none lost
        assert held[0] == 1 and "stream held" in held[1] and held[2]["stream_held"] == "True", held  # WARN while it waited
        wait_for(lambda: (s := link_status(diags)) and s[2]["stream_held"] == "False", 10, "link status: stream not held")
        assert "stream started: 1 of 1 imu/data_raw readers matched after " in node.log(), node.log()
    finally:
        board.close()


def test_a_stream_held_past_start_timeout_is_an_error_and_never_arms(procs, probe, tmp_path):
    board = RawBoard(tmp_path / "tty")
    try:
        diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
        got = probe.collect(Imu, topics.IMU_RAW)  # one reader of the 3 it waits for
        node = interface(procs, tmp_path / "tty", "-p", "board.arm_on_start:=true", "-p", "start_subscribers:=3",
                         "-p", "start_timeout_s:=1.0")
        st = wait_for(lambda: (s := link_status(diags)) and s[0] == 2 and s, 30, "link ERROR after start_timeout_s")
        assert "stream held" in st[1] and "1 of 3 imu/data_raw readers matched" in st[1], st
        assert "no sample published, outputs neutral, not armed" in node.log(), node.log()
        n_rx = len(board.rx)
        wait_for(lambda: len(board.rx) >= n_rx + 25, 20, "25 more host lines")
        assert board.arms() == 0 and not got
    finally:
        board.close()
