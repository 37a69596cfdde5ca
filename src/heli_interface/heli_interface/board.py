"""The rig firmware's own lines (``#`` prefix, issue 22, /work/FW_CONTRACT.md), no rclpy.

A sample line (table 3.1) never starts with ``#``; the firmware (firmware/) sends, besides its
samples::

    #HELI_RIG fw=<semver> mcu=atmega2560 f_cpu=16000000 proto=1 reset=<por|ext|bor|wdt>   (boot)
    #STATUS t=<ticks> state=<latched|armed> since=<ticks> good=<n> bad=<n> rearms=<n> wdt=<0|1>
            esc_us=<us> cause=<boot|timeout|wdt|none>       (every second and on each state change)
    #OK JOINTS n | #ERR <reason>                            (replies to a configuration line)

Unknown ``#`` lines and unknown ``key=value`` pairs are ignored (forward compatible).
:class:`BoardState` keeps what the board last said; a board that never sends a ``#`` line
(the thesis Arduino, firmware_emulator without ``--board-lines``) leaves it ``known = False``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

BOARD_PREFIX = b"#"
BOARD_LINE_MAX = 192  # bytes: framing limit of a line (a #STATUS line with uint32 counters stays below)
LATCHED, ARMED = "latched", "armed"


def is_board_line(line: bytes) -> bool:
    """True for a firmware line that is not a sample (``#`` first)."""
    return line.startswith(BOARD_PREFIX)


def key_values(text: str) -> dict[str, str]:
    """``a=1 b=x`` -> {'a': '1', 'b': 'x'} (tokens without '=' are skipped)."""
    out: dict[str, str] = {}
    for tok in text.split():
        k, sep, v = tok.partition("=")
        if sep and k:
            out[k] = v
    return out


def _int(v: str | None) -> int | None:
    try:
        return int(v) if v is not None else None
    except ValueError:
        return None


@dataclass
class BoardState:
    """What the board reported (module docstring); updated by :meth:`feed`."""

    known: bool = False  # a #HELI_RIG or #STATUS line was read since the link came up
    version: str = ""  # fw=<semver> of the boot line
    reset_cause: str = ""  # reset=<...> of the boot line
    boots: int = 0  # boot lines read (a reset of the board shows here)
    state: str = ""  # latched | armed ('' before the first #STATUS)
    cause: str = ""  # why it latched (boot, timeout, wdt) or none
    good: int = 0  # valid command lines the board counted
    bad: int = 0  # lines the board rejected
    rearms: int = 0
    wdt: bool = False
    esc_us: int | None = None
    since_ticks: int | None = None  # ticks since the board's last valid command
    ticks: int | None = None
    statuses: int = 0  # #STATUS lines read
    armed_seen: bool = False  # the board reported 'armed' since the link came up
    replies: list[str] = field(default_factory=list)  # last #OK / #ERR replies (at most 8)
    errors: int = 0  # #ERR replies
    unknown: int = 0  # # lines of an unknown kind (ignored)

    @property
    def latched(self) -> bool:
        """The board holds its safe outputs (reported latched)."""
        return self.state == LATCHED

    def reset_link(self) -> None:
        """The link (re)opened: what the board says from now on counts afresh (the board itself
        is not reset by this; its counters are its own)."""
        self.known = False
        self.armed_seen = False

    def feed(self, line: bytes) -> str:
        """One ``#`` line (without the newline); returns its kind: boot, status, ok, err, unknown."""
        text = line.decode("ascii", "replace").strip()
        head, _, rest = text.partition(" ")
        if head == "#HELI_RIG":
            kv = key_values(rest)
            self.known = True
            self.boots += 1
            self.version = kv.get("fw", "")
            self.reset_cause = kv.get("reset", "")
            return "boot"
        if head == "#STATUS":
            kv = key_values(rest)
            self.known = True
            self.statuses += 1
            st = kv.get("state", "")
            if st in (LATCHED, ARMED):
                self.state = st
                self.armed_seen = self.armed_seen or st == ARMED
            self.cause = kv.get("cause", self.cause)
            for name in ("good", "bad", "rearms"):
                v = _int(kv.get(name))
                if v is not None:
                    setattr(self, name, v)
            self.wdt = kv.get("wdt", "1" if self.wdt else "0") == "1"
            self.esc_us = _int(kv.get("esc_us"))
            self.since_ticks = _int(kv.get("since"))
            self.ticks = _int(kv.get("t"))
            return "status"
        if head in ("#OK", "#ERR"):
            self.replies = [*self.replies[-7:], text]
            if head == "#ERR":
                self.errors += 1
                return "err"
            return "ok"
        self.unknown += 1
        return "unknown"

    def values(self) -> dict[str, object]:
        """Key/values for /diagnostics (``board.*``)."""
        return {
            "board.version": self.version,
            "board.reset_cause": self.reset_cause,
            "board.state": self.state,
            "board.cause": self.cause,
            "board.good": self.good,
            "board.bad": self.bad,
            "board.rearms": self.rearms,
            "board.wdt": self.wdt,
            "board.esc_us": -1 if self.esc_us is None else self.esc_us,
            "board.boots": self.boots,
            "board.statuses": self.statuses,
            "board.errors": self.errors,
            "board.last_reply": self.replies[-1] if self.replies else "",
        }


def board_health(b: BoardState, arm_sent: bool) -> tuple[str, str] | None:
    """(level name, message) of the board's own state for /diagnostics, None for a board that
    never reported (nothing changes for it). Latched is never OK: WARN while it waits for its
    first arm since the link came up, ERROR once it had been armed (it latched itself)."""
    if not b.known:
        return None
    if b.state == LATCHED:
        if b.armed_seen:
            return "ERROR", f"board latched (cause={b.cause or '?'}) after it was armed: safe outputs; call ~/clear_failsafe to re-arm"
        pending = " (arm sent, waiting for the board)" if arm_sent else ""
        return "WARN", f"board latched: waiting for arm{pending} (cause={b.cause or '?'})"
    if b.state == ARMED:
        fw = f", fw {b.version}" if b.version else ""
        return "OK", f"board armed ({b.bad} bad lines{fw})"
    return "WARN", "board identified, no status line yet"
