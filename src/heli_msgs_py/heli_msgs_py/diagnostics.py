"""/diagnostics helpers: counters kept by the pure cores, published by the nodes."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from heli_msgs_py.convert import header

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE


class EventCounter(Counter):
    """Named event counts (parse errors, drops, watchdog trips, ...), plus the last reason."""

    def __init__(self) -> None:
        super().__init__()
        self.last_reason: dict[str, str] = {}

    def count(self, event: str, reason: str = "", n: int = 1) -> None:
        """Count ``n`` occurrences of ``event``; remember ``reason``."""
        self[event] += n
        if reason:
            self.last_reason[event] = reason


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def status(
    name: str,
    hardware_id: str,
    level: int,
    message: str,
    values: Mapping[str, object],
) -> DiagnosticStatus:
    """Build a DiagnosticStatus with string key/values (floats at 6 significant digits)."""
    return DiagnosticStatus(
        level=bytes([level]) if isinstance(level, int) else level,
        name=name,
        hardware_id=hardware_id,
        message=message,
        values=[KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()],
    )


def array(stamp_ns: int, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    """Wrap statuses in a DiagnosticArray."""
    return DiagnosticArray(header=header(stamp_ns), status=statuses)


def values_of(st: DiagnosticStatus) -> dict[str, str]:
    """KeyValue list -> dict (for tests and the review tool)."""
    return {kv.key: kv.value for kv in st.values}
