"""CPU wake-up latency request (Linux PM QoS, /dev/cpu_dma_latency) for real-time runs.

A process that keeps /dev/cpu_dma_latency open after writing a latency in microseconds
keeps every CPU out of idle states slower to leave than that, until the file is closed
(cyclictest and most real-time set-ups do this; 0 = CPUs poll instead of halting). On a
rig host it shortens each wake-up of the loop's processes (sensor sample -> estimator ->
controller); on a VM with the haltpoll idle driver it keeps the vCPUs from halting. The
cost is power (idle CPUs spin). Needs write access to the device (root, or a udev rule
giving the rig user's group ``rw`` on it).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO

DEVICE = Path("/dev/cpu_dma_latency")


class CpuLatencyRequest:
    """Holds a PM QoS CPU latency request while open (a context manager)."""

    def __init__(self, latency_us: int, device: Path = DEVICE) -> None:
        if latency_us < 0:
            raise ValueError(f"CPU latency must be >= 0 us, got {latency_us}")
        self.latency_us = int(latency_us)
        self.device = device
        self._f: BinaryIO | None = None

    def open(self) -> None:
        """Write the request; raises OSError (e.g. PermissionError) with the device's name."""
        f = open(self.device, "wb", buffering=0)  # noqa: SIM115 - held open on purpose
        try:
            f.write(struct.pack("<i", self.latency_us))
        except OSError:
            f.close()
            raise
        self._f = f

    @property
    def held(self) -> bool:
        """True while the request is in force."""
        return self._f is not None

    def close(self) -> None:
        """Withdraw the request."""
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> CpuLatencyRequest:
        self.open()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
