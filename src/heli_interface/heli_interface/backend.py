"""Rig backend role: the device side of interface_node (DESIGN.md "Roles"), no rclpy.

A backend moves raw SEN-10724 samples in and actuator frames out; everything else
(topics, stamps, calibration to SI, the fail-safe watchdog, diagnostics levels, live
parameters) is interface_node's, once for every backend::

    b = make_backend(values["backend.type"], values, calibration, neutral_frame)
    b.on_up, b.on_error = shell_up, shell_link_error   # link came up / link failed (any thread)
    b.open()              # try to bring the link up now (non-blocking); read() retries with backoff
    s = b.read()          # the next Sample, or None (blocks at most about one sample period)
    b.write(outputs)      # one actuator frame (actuators.Outputs) to the device; False if not sent
    b.neutral()           # the fail-safe frame (neutral servos, idle throttle) to the device
    b.configure(values)   # live parameters: the backend takes its own keys (serial.*, i2c.*, ...)
    b.diagnostics()       # BackendStatus: hardware id, up, drop count, values for /diagnostics
    b.arm()               # optional: the rig firmware's re-arm line (serial; an operator's action only)
    b.close()             # for good (read() returns None from now on)

Implementations (entry-point group ``heli_rig.backends``, heli_msgs_py.plugins; chosen by the
parameter ``backend.type``):
``serial`` (:class:`heli_interface.serial_backend.SerialBackend`: Arduino / Pi firmware,
tables 3.1 / 3.2 over pyserial; the device paces the samples) and ``i2c``
(:class:`heli_interface.i2c.PiI2CBackend`: this host is the Raspberry Pi, SEN-10724 + PCA9685
on /dev/i2c-N or the register-level fake bus; the backend paces the reads at ``rate_hz``).
A new backend is one module with a class of this shape (class side: ``specs() -> list[Spec]``,
its ``<type>.*`` parameters; ``from_params(values, calibration, neutral_frame)``) and one line in
a distribution's entry-point group ``heli_rig.backends``; no edit here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from heli_interface.actuators import Outputs
from heli_interface.board import BoardState
from heli_msgs_py import plugins
from heli_msgs_py.sen10724 import Sen10724Calibration
from heli_msgs_py.spec import Spec


@dataclass(frozen=True)
class Sample:
    """One raw sample from the board."""

    raw: np.ndarray  # (9,) signed counts, heli_msgs_py.sen10724.RAW_FIELDS order (board axes)
    read_ns: int  # ns the read took (serial: first byte -> framed line; I2C: the bus transfers)
    adc: tuple[int, ...] = ()  # raw 10-bit counts of the gimbal pots (heli_msgs_py.joints.ADC_JOINTS order), if any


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


class BackendTypeError(ValueError):
    """An unknown ``backend.type`` (or the removed ``backend`` parameter)."""


DEFAULT_TYPE = "serial"


def types() -> tuple[str, ...]:
    """The registered backend.type names (entry-point group heli_rig.backends), serial first."""
    return plugins.names(plugins.BACKENDS, first=DEFAULT_TYPE)


def backend_class(kind: str) -> Any:
    """The class registered as ``kind``; BackendTypeError naming the known types otherwise."""
    try:
        return plugins.load(plugins.BACKENDS, kind)
    except plugins.PluginError as e:
        raise BackendTypeError(str(e)) from None


def all_specs() -> list[Spec]:
    """The parameters of every registered backend (interface_node declares them all)."""
    out: list[Spec] = []
    for kind in types():
        out += backend_class(kind).specs()
    return out


def make_backend(kind: str, values: Mapping[str, Any], cal: Sen10724Calibration, neutral: Callable[[], Outputs]) -> RigBackend:
    """Build the registered backend ``kind`` from the parameter dict (not opened yet)."""
    b = backend_class(kind).from_params(values, cal, neutral)
    b.configure(values)
    return b
