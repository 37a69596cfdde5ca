"""An independent bad-input source for interface_node: a raw pty written byte by byte.

Not the project's firmware_emulator: the sample lines are literal bytes written here, so a
bug shared by the emulator and the node's protocol module cannot hide. :class:`PtyDevice`
opens a pty (``os.openpty``), puts it in raw mode, symlinks the slave to ``link`` (the
node's ``serial.port``), and reads back every line the node writes, with the monotonic time
(ns) it arrived. :class:`Streamer` writes one line per period in a mode that the test
switches: ``valid``, ``garbage`` (only malformed lines) or ``silent``.
Used by tests/faults/test_faults_interface_*.py and bench/bench_failsafe.py.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import select
import threading
import time
import tty
from pathlib import Path

# Table 3.1 lines, typed by hand: ax,ay,az,gx,gy,gz,mx,my,mz (signed and unsigned int16 counts)
VALID_LINES = (b"12,-34,256,5,-6,7,100,-200,300\n", b"65524,34,255,65531,6,7,100,65336,300\r\n")
GARBAGE_LINES = (
    b"\xff\xfe\xfd\xfc\n",  # non-ASCII
    b"1,2,3\n",  # field count
    b"a,b,c,d,e,f,g,h,i\n",  # non-numeric
    b"99999,0,0,0,0,0,0,0,0\n",  # out of range
    b"\n",  # empty
    b"1,2,3,4,5,6,7,8,9,10\n",  # one field too many
    b"\x00\x01\x02,3\x1b[2J\n",  # control bytes
    b"7" * 300 + b"\n",  # overlong
)
# The node's neutral line (ESC idle, servos at their 90 deg centre) in the default wire order
NEUTRAL = "00.0050.0050.0050.0050.00"


class PtyDevice:
    """The device side of a pty: raw bytes in, the node's command lines out."""

    def __init__(self, link: Path) -> None:
        self.link = Path(link)
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline: the bytes are the bytes
        fl = fcntl.fcntl(self.master, fcntl.F_GETFL)
        fcntl.fcntl(self.master, fcntl.F_SETFL, fl | os.O_NONBLOCK)
        with contextlib.suppress(FileNotFoundError):
            self.link.unlink()
        self.link.symlink_to(os.ttyname(self.slave))
        self.lock = threading.Lock()
        self.rx: list[tuple[int, str]] = []  # (monotonic ns, line without newline)
        self.tx_dropped = 0
        self._buf = b""
        self._open = True
        self._reader = threading.Thread(target=self._read_loop, daemon=True)
        self._reader.start()

    def _read_loop(self) -> None:
        while self._open:
            try:
                r, _, _ = select.select([self.master], [], [], 0.02)
            except (OSError, ValueError):
                return
            if not r:
                continue
            try:
                data = os.read(self.master, 4096)
            except BlockingIOError:
                continue
            except OSError:
                return
            t = time.monotonic_ns()
            self._buf += data
            *lines, self._buf = self._buf.split(b"\n")
            with self.lock:
                self.rx += [(t, ln.decode("ascii", "replace")) for ln in lines]

    def write(self, data: bytes) -> int:
        """Write raw bytes to the node; return the monotonic time (ns) after the write."""
        try:
            os.write(self.master, data)
        except (BlockingIOError, OSError):
            self.tx_dropped += 1  # nobody reads the slave (the node has not opened it yet)
        return time.monotonic_ns()

    def lines(self) -> list[tuple[int, str]]:
        """Every line received so far (arrival ns, text)."""
        with self.lock:
            return list(self.rx)

    def vanish(self) -> None:
        """The device disappears: the link is removed and the pty closed (the node's reads fail)."""
        with contextlib.suppress(FileNotFoundError):
            self.link.unlink()
        self._open = False
        self._reader.join(timeout=2.0)
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    close = vanish


class Streamer:
    """Writes one line per ``period_s`` to a :class:`PtyDevice` in the current ``mode``."""

    def __init__(self, dev: PtyDevice, period_s: float = 0.02) -> None:
        self.dev = dev
        self.period_s = period_s
        self.mode = "valid"
        self.last_valid_ns = 0  # monotonic time right after the latest valid line was written
        self.valid_sent = 0
        self.garbage_sent = 0
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        k = 0
        t_next = time.monotonic()
        while not self._stop:
            mode = self.mode
            if mode == "valid":
                t = self.dev.write(VALID_LINES[k % len(VALID_LINES)])
                self.last_valid_ns, self.valid_sent = t, self.valid_sent + 1
            elif mode == "garbage":
                self.dev.write(GARBAGE_LINES[k % len(GARBAGE_LINES)])
                self.garbage_sent += 1
            k += 1
            t_next += self.period_s
            time.sleep(max(0.0, t_next - time.monotonic()))
            if time.monotonic() - t_next > 0.5:
                t_next = time.monotonic()  # the host stalled: do not burst to catch up

    def set(self, mode: str) -> None:
        """Switch mode (``valid`` / ``garbage`` / ``silent``); read :attr:`last_valid_ns` once
        the effect has been seen (a write already under way finishes in the old mode)."""
        self.mode = mode

    def stop(self) -> None:
        """Stop writing."""
        self._stop = True
        self._thread.join(timeout=2.0)
