"""live_view: the graph over the Foxglove WebSocket protocol (issue 15; being built)."""

from __future__ import annotations


def main(args: list[str] | None = None) -> None:
    """Entry point (the bridge lands next)."""
    raise SystemExit("live_view: not built yet (issue 15)")
