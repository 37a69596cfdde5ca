"""Latched fail-safe watchdog, in the spirit of a HIL watchdog (issue 5).

Ticked once per sensor sample. States:

- ``waiting``: no command yet since start (outputs neutral / idle, not latched: the
  controller may start after the interface);
- ``active``: valid commands arrive; :meth:`on_sample` counts samples since the last one;
- ``tripped``: ``timeout_samples`` consecutive samples passed without a valid command
  (the trip happens on the N-th such sample). Outputs neutral / idle. LATCHED: commands
  arriving now are ignored (counted);
- ``cleared``: :meth:`clear` was called while tripped; outputs stay neutral until a
  fresh valid command arrives after the clear, then ``active`` again.

So a rig never spins up by itself after a loss of commands.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Watchdog:
    """Fail-safe state machine; ``output_enabled`` says whether commands reach the device."""

    timeout_samples: int = 3
    start_latched: bool = False
    state: str = "waiting"
    missed: int = 0
    trips: int = 0
    ignored_while_latched: int = 0
    history: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.timeout_samples < 2:  # 1 would trip every sample: the answer to k arrives after k
            raise ValueError(f"timeout_samples must be >= 2, got {self.timeout_samples}")
        if self.start_latched:
            self.state = "tripped"

    @property
    def output_enabled(self) -> bool:
        """True when commands drive the actuators."""
        return self.state == "active"

    @property
    def latched(self) -> bool:
        """True while the fail-safe holds (tripped or cleared-but-no-fresh-command)."""
        return self.state in ("tripped", "cleared")

    def on_command(self) -> bool:
        """A valid command arrived; return True if it may drive the outputs."""
        if self.state == "tripped":
            self.ignored_while_latched += 1
            return False
        if self.state in ("waiting", "cleared"):
            self.state = "active"
        self.missed = 0
        return True

    def on_sample(self) -> bool:
        """A sensor sample was read; return True if the watchdog trips on it."""
        if self.state != "active":
            return False
        self.missed += 1
        if self.missed >= self.timeout_samples:
            self.state = "tripped"
            self.trips += 1
            self.history.append(f"tripped after {self.missed} samples without a valid command")
            return True
        return False

    def clear(self) -> tuple[bool, str]:
        """Operator acknowledgement (``~/clear_failsafe``); return (success, message)."""
        if self.state == "tripped":
            self.state = "cleared"
            self.missed = 0
            return True, "fail-safe cleared: outputs resume on the next fresh command"
        if self.state == "cleared":
            return True, "already cleared, waiting for a fresh command"
        return False, f"fail-safe not tripped (state {self.state})"
