"""Rig backend role: the device side of interface_node (DESIGN.md "Roles"), no rclpy.

A backend moves raw SEN-10724 samples in and actuator frames out; everything else
(topics, stamps, calibration to SI, the fail-safe watchdog, diagnostics levels, live
parameters) is interface_node's, once for every backend::

    b = make_backend(backend_type(values["backend.type"]), values, calibration, neutral_frame)
    b.on_up, b.on_error = shell_up, shell_link_error   # link came up / link failed (any thread)
    b.open()              # try to bring the link up now (non-blocking); read() retries with backoff
    s = b.read()          # the next Sample, or None (blocks at most about one sample period)
    b.write(outputs)      # one actuator frame (actuators.Outputs) to the device; False if not sent
    b.neutral()           # the fail-safe frame (neutral servos, idle throttle) to the device
    b.configure(values)   # live parameters: the backend takes its own keys (serial.*, i2c.*, ...)
    b.diagnostics()       # BackendStatus: hardware id, up, drop count, values for /diagnostics
    b.arm()               # optional: the rig firmware's re-arm line (serial; an operator's action only)
    b.close()             # for good (read() returns None from now on)

Implementations (registry :data:`BACKENDS`, chosen by the parameter ``backend.type``):
``serial`` (:class:`heli_interface.serial_backend.SerialBackend`: Arduino / Pi firmware,
tables 3.1 / 3.2 over pyserial; the device paces the samples) and ``i2c``
(:class:`heli_interface.i2c.PiI2CBackend`: this host is the Raspberry Pi, SEN-10724 + PCA9685
on /dev/i2c-N or the register-level fake bus; the backend paces the reads at ``rate_hz``).
A new backend is one module with a class of this shape, a factory entry in :data:`BACKENDS`
and its parameters (``<type>.*``) in interface_node's parameter list.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from heli_interface.actuators import Outputs
from heli_interface.board import BoardState
from heli_msgs_py.sen10724 import Sen10724Calibration


@dataclass(frozen=True)
class Sample:
    """One raw sample from the board."""

    raw: np.ndarray  # (9,) signed counts, heli_msgs_py.sen10724.RAW_FIELDS order (board axes)
    read_ns: int  # ns the read took (serial: first byte -> framed line; I2C: the bus transfers)


@dataclass
class BackendStatus:
    """What a backend reports for the interface's ``link`` status."""

    hardware_id: str  # diagnostics hardware_id: the port, 'i2c-1', ...
    up: bool  # link open / devices initialised
    down_message: str  # why it is not up (the ERROR message while down)
    drops: int  # cumulative: input records and output frames lost on the link (parse errors, failed writes)
    dropped_inputs: int  # cumulative: input records that gave no sample (bad lines, failed reads)
    values: dict[str, Any] = field(default_factory=dict)  # backend-specific key/values for /diagnostics
    board: BoardState | None = None  # the rig firmware's own state ('#' lines); None: a board that reports none


@runtime_checkable
class RigBackend(Protocol):
    """The rig backend role (see the module docstring)."""

    type_name: str  # the backend.type it is registered as
    on_up: Callable[[], None] | None  # called when the link (re)opens, before its first sample
    on_error: Callable[[str], None] | None  # called on a link failure (vanished port, failed read/write)

    @property
    def is_up(self) -> bool:
        """True while the link is open / the devices are initialised."""
        ...

    def open(self) -> bool:
        """Try to bring the link up now (non-blocking, obeys the reconnect backoff); True if up."""
        ...

    def read(self) -> Sample | None:
        """The next raw sample, or None (nothing yet, a bad record, link down); never raises for
        link errors (they go to ``on_error`` and the counters); blocks about one period at most."""
        ...

    def write(self, out: Outputs) -> bool:
        """Send one actuator frame; False (counted) if it did not reach the device."""
        ...

    def neutral(self) -> bool:
        """Send the fail-safe frame (neutral servos, idle throttle)."""
        ...

    def configure(self, values: Mapping[str, Any]) -> None:
        """Apply live parameters (the full parameter dict; the backend picks its keys)."""
        ...

    def diagnostics(self) -> BackendStatus:
        """Counters and state for /diagnostics."""
        ...

    def close(self) -> None:
        """Close for good (no reconnect)."""
        ...


# (values, calibration, neutral frame) -> backend; values = interface_node's parameter dict
Factory = Callable[[Mapping[str, Any], Sen10724Calibration, Callable[[], Outputs]], RigBackend]


def _serial(values: Mapping[str, Any], cal: Sen10724Calibration, neutral: Callable[[], Outputs]) -> RigBackend:
    from heli_interface.serial_backend import SerialBackend

    return SerialBackend.from_params(values, neutral)


def _i2c(values: Mapping[str, Any], cal: Sen10724Calibration, neutral: Callable[[], Outputs]) -> RigBackend:
    from heli_interface.i2c import PiI2CBackend

    return PiI2CBackend.from_params(values, cal, neutral)


BACKENDS: dict[str, Factory] = {"serial": _serial, "i2c": _i2c}


class BackendTypeError(ValueError):
    """An unknown ``backend.type`` (or a conflict with the legacy ``backend`` parameter)."""


def backend_type(kind: str, legacy: str = "") -> str:
    """The backend to run: ``backend.type`` (``kind``), checked against the legacy ``backend``
    parameter of old params files (``legacy``; '' if not given; interface_node makes it the
    default of backend.type). Raises BackendTypeError for an unknown type or when both name
    different backends."""
    if legacy and legacy not in BACKENDS:
        raise BackendTypeError(f"unknown backend {legacy!r} (legacy name of backend.type); known: {sorted(BACKENDS)}")
    if legacy and kind != legacy:
        raise BackendTypeError(f"backend ({legacy!r}, legacy) and backend.type ({kind!r}) disagree: set backend.type only")
    if kind not in BACKENDS:
        raise BackendTypeError(f"unknown backend.type {kind!r}; known: {sorted(BACKENDS)}")
    return kind


def make_backend(kind: str, values: Mapping[str, Any], cal: Sen10724Calibration, neutral: Callable[[], Outputs]) -> RigBackend:
    """Build the registered backend ``kind`` from the parameter dict (not opened yet)."""
    if kind not in BACKENDS:
        raise BackendTypeError(f"unknown backend.type {kind!r}; known: {sorted(BACKENDS)}")
    b = BACKENDS[kind](values, cal, neutral)
    b.configure(values)
    return b
