"""Serial wire format of the interface (thesis tables 3.1 / 3.2, DESIGN.md erratum 13).

Device -> host, one sample per line (table 3.1, byte 0 sent first)::

    ax,ay,az,gx,gy,gz,mx,my,mz\\n

nine decimal int16 counts in board axes, signed (Raspberry Pi, ``%d``) or unsigned
two's complement 0..65535 (Arduino, ``%u``); ``\\r\\n`` is accepted. Anything else
(garbage bytes, partial, overlong, wrong field count, non-numeric or out-of-range
fields) is dropped with a reason. The Arduino's ``sprintf`` with 11 ``%u`` for 9
values (annex I) is not reproduced.

Host -> device, one command per line (table 3.2)::

    dd.dddd.dddd.dddd.dddd.dd\\n

five fixed-width ``dd.dd`` fields, each the channel's output in percent of its pulse
range (0.00 .. 99.99, see :mod:`heli_interface.actuators`), in a configurable channel
order, optionally separated by ``separator`` (default none: 25 bytes + newline, the
thesis' 5-character ``atof`` fields).

The rig's firmware (firmware/, issue 22) adds lines that start with ``#`` (no sample line
can): board -> host identification / status / replies (:mod:`heli_interface.board`), host ->
board :data:`REARM_LINE` (sent only on an operator's arm action, never on a connect alone).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from heli_msgs_py.joints import ADC_MAX
from heli_msgs_py.sen10724 import RAW_FIELDS, to_signed16

N_FIELDS = len(RAW_FIELDS)
MAX_LINE_BYTES = 128  # 9 * "-32768" + 8 commas = 62; generous but bounded
FIELD_MAX = 99.99  # largest "dd.dd" value
JOINTS_LINE = b"#JOINTS %d"  # host -> board: n trailing ADC fields from now on (firmware/, FW_CONTRACT); sent with b"\n"
REARM_LINE = b"#ARM"  # host -> board: leave the board's latched safe state (firmware/, issue 22); sent with b"\n"
_INT_RE = re.compile(r"^[+-]?\d{1,6}$")


class ParseError(ValueError):
    """A sample line is malformed; ``kind`` is the diagnostics counter name."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind
        self.reason = reason


def parse_sample(line: bytes | str) -> np.ndarray:
    """One table-3.1 line (without or with its newline) -> signed int16 counts (9,) int64.

    Raises :class:`ParseError` with ``kind`` in {"empty", "overlong", "garbage",
    "field_count", "non_numeric", "out_of_range"}.
    """
    return parse_sample_fields(line, 0)[0]


def parse_sample_fields(line: bytes | str, joint_fields: int = 0) -> tuple[np.ndarray, tuple[int, ...]]:
    """A sample line with up to ``joint_fields`` trailing ADC counts (0..1023, A0.. = pitch, roll, yaw
    pots, heli_msgs_py.joints.ADC_JOINTS) -> (counts (9,), ADC counts). A line of 9 fields is a
    sample without ADC fields (a firmware that has not taken ``#JOINTS n`` yet); errors as parse_sample."""
    if isinstance(line, bytes):
        if len(line) > MAX_LINE_BYTES:
            raise ParseError("overlong", f"line of {len(line)} bytes > {MAX_LINE_BYTES}")
        try:
            text = line.decode("ascii")
        except UnicodeDecodeError as e:
            raise ParseError("garbage", f"non-ASCII byte at {e.start}: {line[:40]!r}") from None
    else:
        text = line
        if len(text) > MAX_LINE_BYTES:
            raise ParseError("overlong", f"line of {len(text)} chars > {MAX_LINE_BYTES}")
    text = text.rstrip("\r\n")
    if not text.strip():
        raise ParseError("empty", "empty line")
    if any((not c.isprintable()) for c in text):
        raise ParseError("garbage", f"control character in {text[:40]!r}")
    fields = text.split(",")
    if len(fields) != N_FIELDS and len(fields) != N_FIELDS + joint_fields:
        want = f"{N_FIELDS}" + (f" or {N_FIELDS + joint_fields}" if joint_fields else "")
        raise ParseError("field_count", f"{len(fields)} fields, expected {want}: {text[:40]!r}")
    vals = []
    for i, f in enumerate(fields):
        f = f.strip()
        if not _INT_RE.match(f):
            name = RAW_FIELDS[i] if i < N_FIELDS else f"A{i - N_FIELDS}"
            raise ParseError("non_numeric", f"field {name}={f[:12]!r} is not a decimal integer")
        vals.append(int(f))
    adc = tuple(vals[N_FIELDS:])
    if any(not 0 <= a <= ADC_MAX for a in adc):
        raise ParseError("out_of_range", f"ADC count outside 0..{ADC_MAX} in {list(adc)}")
    try:
        return to_signed16(np.array(vals[:N_FIELDS], dtype=np.int64)), adc
    except ValueError:
        raise ParseError("out_of_range", f"count outside -32768..65535 in {vals[:N_FIELDS]}") from None


def format_sample(raw9: Sequence[int], unsigned: bool = False, adc: Sequence[int] = ()) -> bytes:
    """Counts (9,) -> a table-3.1 line; ``unsigned`` prints two's complement as 0..65535 (Arduino %u);
    ``adc``: trailing ADC counts (the ``#JOINTS n`` fields)."""
    r = np.asarray(raw9, dtype=np.int64)
    if r.shape != (N_FIELDS,):
        raise ValueError(f"need {N_FIELDS} counts, got shape {r.shape}")
    if unsigned:
        r = np.where(r < 0, r + 65536, r)
    return (",".join([*(str(int(x)) for x in r), *(str(int(a)) for a in adc)]) + "\n").encode("ascii")


class LineFramer:
    """Splits a byte stream into lines with a bounded buffer.

    A run of more than ``max_len`` bytes without a newline is discarded up to the next
    newline and reported once as an overlong line (``b""`` marker handled by the caller
    through :attr:`overlong`).
    """

    def __init__(self, max_len: int = MAX_LINE_BYTES) -> None:
        self.max_len = max_len
        self.buf = bytearray()
        self.discarding = False
        self.overlong = 0  # lines discarded for length

    def feed(self, data: bytes) -> list[bytes]:
        """Append ``data``; return the complete lines (without the newline)."""
        out: list[bytes] = []
        self.buf += data
        while True:
            i = self.buf.find(b"\n")
            if i < 0:
                if len(self.buf) > self.max_len:
                    if not self.discarding:
                        self.overlong += 1
                    self.discarding = True
                    self.buf.clear()
                return out
            line = bytes(self.buf[:i])
            del self.buf[: i + 1]
            if self.discarding:
                self.discarding = False  # tail of an overlong line
                continue
            if len(line) > self.max_len:
                self.overlong += 1
                continue
            out.append(line)

    def reset(self) -> None:
        """Forget partial data (after a reopen)."""
        self.buf.clear()
        self.discarding = False


def format_field(percent: float) -> str:
    """Percent of pulse range -> fixed-width ``dd.dd`` (clamped to 0.00 .. 99.99)."""
    p = float(percent)
    if not np.isfinite(p):
        raise ValueError(f"non-finite actuator value {p}")
    p = min(max(p, 0.0), FIELD_MAX)
    return f"{p:05.2f}"


@dataclass(frozen=True)
class CommandFormat:
    """Table 3.2 line layout: which output channel goes in which field, and the separator."""

    order: tuple[str, ...]
    separator: str = ""

    def format(self, percent_by_channel: dict[str, float]) -> bytes:
        """{channel: percent} -> one command line (bytes, newline-terminated)."""
        missing = [c for c in self.order if c not in percent_by_channel]
        if missing:
            raise KeyError(f"no value for channel(s) {missing}")
        return (self.separator.join(format_field(percent_by_channel[c]) for c in self.order) + "\n").encode("ascii")

    def parse(self, line: bytes | str) -> dict[str, float]:
        """Inverse of :meth:`format` (used by the firmware emulator); raises ValueError."""
        text = line.decode("ascii") if isinstance(line, bytes) else line
        text = text.rstrip("\r\n")
        n = len(self.order)
        if self.separator:
            fields = text.split(self.separator)
        else:
            if len(text) != 5 * n:
                raise ValueError(f"command line of {len(text)} chars, expected {5 * n}: {text!r}")
            fields = [text[5 * i : 5 * i + 5] for i in range(n)]
        if len(fields) != n or not all(re.fullmatch(r"\d\d\.\d\d", f) for f in fields):
            raise ValueError(f"malformed command line {text!r}")
        return {c: float(f) for c, f in zip(self.order, fields, strict=True)}
