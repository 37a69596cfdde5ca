"""A pseudo-terminal that plays a serial device (the firmware emulator, hil_node's simavr
board): ``os.openpty`` in raw mode, its slave published at a path (symlink) that the host opens
as its serial port, and whether a host has it open. No rclpy."""

from __future__ import annotations

import contextlib
import os
import select
import tty
from pathlib import Path


class Pty:
    """A pty whose slave is published at ``link`` (symlink); tells whether a host has it open."""

    def __init__(self, link: Path) -> None:
        self.link = link
        self.master, slave = os.openpty()
        tty.setraw(slave)  # no echo / line editing even before the host configures the port
        self.slave_name = os.ttyname(slave)
        os.close(slave)
        os.set_blocking(self.master, False)
        tmp = link.with_name(link.name + f".tmp{os.getpid()}")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        os.symlink(self.slave_name, tmp)
        os.replace(tmp, link)
        self.poller = select.poll()
        self.poller.register(self.master, select.POLLIN)

    def host_connected(self) -> bool:
        """True while some process has the slave open (no POLLHUP on the master). Safe from any thread: a poll
        object of its own per call (one poll object polled from two threads at once raises RuntimeError)."""
        p = select.poll()
        p.register(self.master, 0)  # POLLHUP is reported whatever the mask
        return not any(ev & select.POLLHUP for _, ev in p.poll(0))

    def close(self) -> None:
        """Close the master (the host sees EOF / EIO) and remove the link."""
        with contextlib.suppress(FileNotFoundError):
            if self.link.is_symlink() and os.readlink(self.link) == self.slave_name:
                self.link.unlink()
        with contextlib.suppress(OSError):
            os.close(self.master)
