"""heli_interface.pty_device.Pty: whether a host has the slave open, from any thread."""

from __future__ import annotations

import os
import threading
import time

from heli_interface.pty_device import Pty


def test_host_connected_follows_the_slave_being_open(tmp_path):
    pty = Pty(tmp_path / "tty")
    try:
        assert os.path.realpath(tmp_path / "tty") == pty.slave_name
        assert not pty.host_connected()
        fd = os.open(tmp_path / "tty", os.O_RDWR | os.O_NOCTTY)
        assert pty.host_connected()
        os.close(fd)
        assert not pty.host_connected()
    finally:
        pty.close()
    assert not (tmp_path / "tty").exists()


def test_host_connected_while_another_thread_waits_on_the_poller(tmp_path):
    """A board thread waits in ``pty.poller.poll`` while another thread asks ``host_connected`` (the board test's
    RawBoard and its test did): one poll object polled from two threads at once raises RuntimeError."""
    pty = Pty(tmp_path / "tty")
    fd = os.open(tmp_path / "tty", os.O_RDWR | os.O_NOCTTY)  # a host with nothing to send: poll() waits it out
    waiting, errors = threading.Event(), []

    def board() -> None:
        waiting.set()
        try:
            pty.poller.poll(500)
        except RuntimeError as e:  # pragma: no cover - the failure this test is for
            errors.append(e)

    th = threading.Thread(target=board)
    th.start()
    try:
        assert waiting.wait(5)
        answers = []
        for _ in range(50):
            answers.append(pty.host_connected())
            time.sleep(0.002)
        assert answers == [True] * 50 and not errors
    finally:
        th.join(5)
        os.close(fd)
        pty.close()
