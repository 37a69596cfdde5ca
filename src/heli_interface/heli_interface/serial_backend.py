"""Serial backend (pyserial, 115200 8N1): table 3.1 samples in, table 3.2 commands out.

The port is reopened with exponential backoff when it vanishes (unplugged USB, or the
firmware emulator closing its pty): :meth:`SerialLink.poll` never raises for I/O errors,
it reports them in :attr:`SerialLink.events` (and to :attr:`SerialLink.on_error`, which the
node's fail-safe latches on) and returns no lines until the port is back. One thread reads
(``poll``), any thread may write (``write_line``, serialised by a lock).

Lines that start with ``#`` are the rig firmware's own (heli_interface.board: boot id,
``#STATUS``, ``#OK`` / ``#ERR``): they update :attr:`SerialBackend.board` and are never parse
errors. :meth:`SerialBackend.arm` sends ``protocol.REARM_LINE``; only interface_node's arm
actions call it (never a connect or reconnect).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from heli_interface.actuators import DEFAULT_WIRE_ORDER, OUTPUT_CHANNELS, Outputs
from heli_interface.backend import BackendStatus, Sample
from heli_interface.board import BOARD_LINE_MAX, BoardState, is_board_line
from heli_interface.protocol import JOINTS_LINE, REARM_LINE, CommandFormat, LineFramer, ParseError, parse_sample_fields
from heli_msgs_py.diagnostics import EventCounter
from heli_msgs_py.sen10724 import Sen10724Calibration
from heli_msgs_py.spec import Spec, in_range, text

SEPARATOR_MAX = 3  # characters: a 5-field line stays short and "dd.dd" fields stay unambiguous


def _order_check(v: list[str]) -> str | None:
    return None if sorted(v) == sorted(OUTPUT_CHANNELS) else f"must be a permutation of {list(OUTPUT_CHANNELS)}, got {list(v)}"


def _separator_check(v: str) -> str | None:
    """Printable ASCII, at most a few characters, no digit / '.' (they belong to the dd.dd fields)."""
    r = text(SEPARATOR_MAX, forbid="0123456789.", allow_empty=True)(v)
    if r:
        return r
    return None if v.isascii() else f"must be ASCII, got {v!r}"


@dataclass
class RxLine:
    """One framed line and the monotonic times (ns) of the read that started it and of framing."""

    data: bytes
    t_first_ns: int
    t_done_ns: int


def _default_factory(port: str, baud: int, timeout: float) -> Any:
    import serial

    return serial.Serial(port=port, baudrate=baud, bytesize=8, parity="N", stopbits=1, timeout=timeout, write_timeout=0.05, exclusive=False)


class SerialLink:
    """A line-oriented serial port that reopens itself."""

    def __init__(
        self,
        port: str,
        baud: int = 115200,
        read_timeout: float = 0.02,
        backoff_initial_s: float = 0.05,
        backoff_max_s: float = 0.5,
        factory: Callable[[str, int, float], Any] = _default_factory,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.port, self.baud, self.read_timeout = port, baud, read_timeout
        self.backoff_initial_s, self.backoff_max_s = backoff_initial_s, backoff_max_s
        self.factory, self.clock = factory, clock
        self.ser: Any = None
        self.framer = LineFramer(BOARD_LINE_MAX)  # a #STATUS line may be longer than a sample line
        self.events = EventCounter()
        self.lock = threading.Lock()
        self._backoff = backoff_initial_s
        self._next_try_ns = 0
        self._line_start_ns: int | None = None
        self.opened_once = False
        self.on_reopen: Callable[[], None] | None = None  # called (reader thread) after a reopen
        self.on_error: Callable[[str], None] | None = None  # called on a read / write error (no lock held)

    @property
    def is_open(self) -> bool:
        """True while the port is open."""
        return self.ser is not None

    def try_open(self) -> bool:
        """Open the port if the backoff allows; return True if it is open."""
        if self.ser is not None:
            return True
        now = self.clock()
        if now < self._next_try_ns:
            return False
        try:
            ser = self.factory(self.port, self.baud, self.read_timeout)
            ser.reset_input_buffer()  # stale bytes from before the (re)open
        except Exception as e:  # noqa: BLE001 - pyserial raises SerialException/OSError/ValueError
            self.events.count("open_failures", f"{self.port}: {e}")
            self._next_try_ns = now + int(self._backoff * 1e9)
            self._backoff = min(self._backoff * 2.0, self.backoff_max_s)
            return False
        with self.lock:
            self.ser = ser
        self.framer.reset()
        self._line_start_ns = None
        self._backoff = self.backoff_initial_s
        if self.opened_once:
            self.events.count("reopens", f"{self.port} reopened")
            if self.on_reopen:
                self.on_reopen()
        self.opened_once = True
        return True

    def _lost(self, why: str) -> None:
        with self.lock:
            ser, self.ser = self.ser, None
        if ser is not None:
            self.events.count("disconnects", f"{self.port}: {why}")
            with contextlib.suppress(Exception):  # already gone
                ser.close()
        self._next_try_ns = self.clock() + int(self._backoff * 1e9)
        if ser is not None and self.on_error:
            self.on_error(f"{self.port} lost: {why}")

    def poll(self) -> list[RxLine]:
        """Read what is available (blocks up to ``read_timeout``); return complete lines."""
        if not self.try_open():
            time.sleep(min(self.read_timeout, max(0.0, (self._next_try_ns - self.clock()) / 1e9)))
            return []
        ser = self.ser
        try:
            n = ser.in_waiting
            data = ser.read(n if n > 0 else 1)
        except Exception as e:  # noqa: BLE001 - SerialException / OSError on a vanished device
            self._lost(str(e))
            return []
        if not data:
            return []
        t = self.clock()
        if self._line_start_ns is None:
            self._line_start_ns = t
        lines = self.framer.feed(data)
        out = []
        for i, ln in enumerate(lines):
            out.append(RxLine(ln, self._line_start_ns if i == 0 else t, t))
        if lines:
            self._line_start_ns = t if self.framer.buf else None
        return out

    def write_line(self, line: bytes) -> bool:
        """Write one command line; False (counted) if the port is closed or the write fails
        (a failed write is also reported to :attr:`on_error`)."""
        with self.lock:
            ser = self.ser
            if ser is None:
                self.events.count("tx_dropped", "port closed")
                return False
            try:
                ser.write(line)
                return True
            except Exception as e:  # noqa: BLE001 - the reader thread reopens
                self.events.count("tx_errors", str(e))
                err = f"{self.port} write failed: {e}"
        if self.on_error:
            self.on_error(err)
        return False

    def close(self) -> None:
        """Close for good (no reopen)."""
        with self.lock:
            ser, self.ser = self.ser, None
        if ser is not None:
            with contextlib.suppress(Exception):
                ser.flush()
            ser.close()


class SerialBackend:
    """The ``serial`` rig backend (heli_interface.backend.RigBackend): table 3.1 sample lines
    in, table 3.2 command lines out over a :class:`SerialLink`; the firmware paces the samples.

    Parameters: ``serial.port``, ``serial.baud``, ``serial.reconnect_backoff_max_s`` (at start),
    ``serial.channel_order``, ``serial.separator`` (live)."""

    type_name = "serial"

    def __init__(self, link: SerialLink, neutral_frame: Callable[[], Outputs]) -> None:
        self.link = link
        self.neutral_frame = neutral_frame
        self.fmt = CommandFormat(tuple(DEFAULT_WIRE_ORDER))
        self.events = EventCounter()  # parse_errors, parse_error.<kind>, output_errors
        self.on_up: Callable[[], None] | None = None
        self.on_error: Callable[[str], None] | None = None
        self._queue: deque[Sample] = deque()
        self.board = BoardState()  # what the firmware's '#' lines said (known = False: a board without them)
        self.arms_sent = 0
        self.joint_fields = 0  # serial.joint_fields: trailing ADC fields expected (0: none, no '#JOINTS' line)
        link.on_reopen = self._up
        link.on_error = self._error

    @staticmethod
    def specs() -> list[Spec]:
        """Its ``serial.*`` parameters of interface_node (the one spec format, heli_msgs_py.spec)."""
        return [
            Spec("serial.port", "/dev/ttyUSB0", "serial device (or the firmware emulator's --link)", text(4096), read_only=True),
            Spec("serial.baud", 115200, "baud rate (8N1)", in_range(300, 4_000_000), read_only=True),
            Spec("serial.channel_order", list(DEFAULT_WIRE_ORDER), "output channel of each 'dd.dd' command field (table 3.2)",
                 _order_check),
            Spec("serial.separator", "", f"between command fields (thesis: none; <= {SEPARATOR_MAX} printable chars)",
                 _separator_check),
            Spec("serial.joint_fields", 0, "trailing ADC fields of the gimbal pots (A0 pitch, A1 roll, A2 yaw: the first n); "
                 "> 0: '#JOINTS n' is sent to the firmware after each connect (heli_msgs_py.joints)", in_range(0, 3), read_only=True),
            Spec("serial.reconnect_backoff_max_s", 0.5, "max s between reopen attempts of a vanished port", in_range(0.05, 10.0),
                 read_only=True),
        ]

    @classmethod
    def from_params(cls, values: Mapping[str, Any], cal: Sen10724Calibration, neutral_frame: Callable[[], Outputs]) -> SerialBackend:
        """From interface_node's parameter dict (the calibration is the shell's: raw counts go out)."""
        link = SerialLink(str(values["serial.port"]), int(values["serial.baud"]),
                          backoff_max_s=float(values["serial.reconnect_backoff_max_s"]))
        b = cls(link, neutral_frame)
        b.joint_fields = int(values.get("serial.joint_fields", 0))
        return b

    def _up(self) -> None:
        self.board.reset_link()
        if self.joint_fields:  # the firmware sends the pots' counts only after the host's configuration line
            self.link.write_line(JOINTS_LINE % self.joint_fields + b"\n")
        if self.on_up:
            self.on_up()

    def _error(self, why: str) -> None:
        if self.on_error:
            self.on_error(why)

    @property
    def is_up(self) -> bool:
        """True while the port is open."""
        return self.link.is_open

    def open(self) -> bool:
        """Open the port if the backoff allows (the first open counts as the link coming up)."""
        first = not self.link.opened_once
        ok = self.link.try_open()
        if ok and first and self.link.opened_once:
            self._up()
        return ok

    def configure(self, values: Mapping[str, Any]) -> None:
        """Live: the command line's channel order and separator."""
        if "serial.channel_order" in values or "serial.separator" in values:
            self.fmt = CommandFormat(tuple(values.get("serial.channel_order", self.fmt.order)),
                                     str(values.get("serial.separator", self.fmt.separator)))

    def read(self) -> Sample | None:
        """Poll the port once (blocks up to its read timeout) and return the next parsed sample."""
        if not self._queue:
            if not self.link.opened_once:
                self.open()
            for ln in self.link.poll():
                if is_board_line(ln.data):
                    kind = self.board.feed(ln.data)
                    self.events.count(f"board_lines.{kind}", ln.data.decode("ascii", "replace")[:80])
                    continue
                try:
                    raw, adc = parse_sample_fields(ln.data, self.joint_fields)
                except ParseError as e:
                    self.events.count("parse_errors", e.reason)
                    self.events.count(f"parse_error.{e.kind}", e.reason)
                    continue
                self._queue.append(Sample(raw, ln.t_done_ns - ln.t_first_ns, adc))
            overlong = self.link.framer.overlong
            if overlong > self.events["parse_error.overlong_unframed"]:
                n = overlong - self.events["parse_error.overlong_unframed"]
                self.events.count("parse_error.overlong_unframed", "line longer than the framing buffer", n)
                self.events.count("parse_errors", "overlong line", n)
        return self._queue.popleft() if self._queue else None

    def write(self, out: Outputs) -> bool:
        """One table 3.2 command line (wire percents in ``serial.channel_order``)."""
        try:
            line = self.fmt.format(out.percent)
        except (KeyError, ValueError) as e:
            self.events.count("output_errors", str(e))
            return False
        return self.link.write_line(line)  # a failed write reports to on_error

    def neutral(self) -> bool:
        """The fail-safe line."""
        return self.write(self.neutral_frame())

    def arm(self) -> bool:
        """Send the re-arm line (``protocol.REARM_LINE``): an operator's arm action only."""
        ok = self.link.write_line(REARM_LINE + b"\n")
        if ok:
            self.arms_sent += 1
        return ok

    def diagnostics(self) -> BackendStatus:
        """Port state, reconnects, parse errors by kind."""
        ev, lk = self.events, self.link.events
        vals: dict[str, Any] = {"port": self.link.port, "open": self.link.is_open, "parse_errors": ev["parse_errors"],
                                "output_errors": ev["output_errors"]}
        vals.update({k: v for k, v in ev.items() if k.startswith("parse_error.")})
        vals.update({k: lk[k] for k in ("disconnects", "reopens", "open_failures", "tx_dropped", "tx_errors")})
        if "parse_errors" in ev.last_reason:
            vals["last_parse_error"] = ev.last_reason["parse_errors"]
        board = None
        if self.board.known or self.board.boots or self.board.statuses:
            board = self.board
            vals.update(self.board.values())
            vals["board.arms_sent"] = self.arms_sent
            vals.update({k: v for k, v in ev.items() if k.startswith("board_lines.")})
        drops = ev["parse_errors"] + ev["output_errors"] + lk["tx_dropped"] + lk["tx_errors"]
        return BackendStatus(self.link.port, self.link.is_open, f"port {self.link.port} not open (reconnecting)", drops,
                             ev["parse_errors"], vals, board)

    def close(self) -> None:
        """Close the port for good."""
        self.link.close()
