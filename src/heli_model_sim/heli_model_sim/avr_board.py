"""The rig's firmware (.elf) in simavr, cycle by cycle: ctypes wrapper of firmware/build/libheli_simavr.so.

No rclpy here. One :class:`AvrBoard` is one simulated Arduino Mega 2560 (ATmega2560 @ 16 MHz)
running the real firmware; AVR time is ``cycle / F_CPU`` and advances only in
:meth:`AvrBoard.run_cycles` (no wall-clock pacing inside). The shim, its pin map
(firmware/src/pins.h) and the wire protocol are described in firmware/README.md and
/work/FW_CONTRACT.md. Build both with ``make -C firmware`` (scripts/setup.sh does).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

import numpy as np

F_CPU = 16_000_000
N_CHANNELS = 5
AVCC_V = 5.0
SIMAVR_ADC_FULL = 1023  # simavr's ADC: count = floor(mV x 1023 / AVcc mV) (measured on the harness over 0..5000 mV)


def adc_input_mv(volts: float) -> int:
    """simavr ADC input (mV) whose conversion is the ATmega2560's count of ``volts``: count c =
    floor(V / AVcc x 1024) clipped to 0..1023, then the least mV with floor(mV x 1023 / 5000) = c."""
    from heli_msgs_py.pot_sim import counts_of

    c = counts_of(min(max(float(volts), 0.0), AVCC_V))
    return -(-c * round(AVCC_V * 1000) // SIMAVR_ADC_FULL)  # ceil(c x 5000 / 1023)


EDGE_DTYPE = np.dtype([("cycle", np.uint64), ("channel", np.int64), ("level", np.int64)])

_REPO = Path(__file__).resolve()


class FirmwareMissingError(FileNotFoundError):
    """The firmware .elf or the harness shim is not built (run ``make -C firmware``)."""


def firmware_dir() -> Path:
    """firmware/ of the repository this module lives in (source tree or colcon symlink install)."""
    env = os.environ.get("HELI_FIRMWARE_DIR")
    if env:
        return Path(env)
    for parent in _REPO.parents:
        if (parent / "firmware" / "Makefile").is_file():
            return parent / "firmware"
    raise FirmwareMissingError("no firmware/ directory above " + str(_REPO) + " (set HELI_FIRMWARE_DIR)")


def default_elf() -> Path:
    """firmware/build/heli_rig.elf, or env HELI_FIRMWARE_ELF."""
    env = os.environ.get("HELI_FIRMWARE_ELF")
    return Path(env) if env else firmware_dir() / "build" / "heli_rig.elf"


def debug_elf() -> Path:
    """firmware/build/heli_rig_debug.elf (``make -C firmware debug``: understands ``#HANG``)."""
    return firmware_dir() / "build" / "heli_rig_debug.elf"


def shim_path() -> Path:
    """firmware/build/libheli_simavr.so, or env HELI_SIMAVR_SHIM."""
    env = os.environ.get("HELI_SIMAVR_SHIM")
    return Path(env) if env else firmware_dir() / "build" / "libheli_simavr.so"


_lib: ctypes.CDLL | None = None


def _load() -> ctypes.CDLL:
    global _lib
    if _lib is not None:
        return _lib
    p = shim_path()
    if not p.is_file():
        raise FirmwareMissingError(f"harness shim {p} not built: run `make -C firmware` (scripts/setup.sh installs simavr and builds it)")
    lib = ctypes.CDLL(str(p))
    u64, i32, vp = ctypes.c_uint64, ctypes.c_int, ctypes.c_void_p
    sig = {
        "hb_open": (vp, [ctypes.c_char_p, ctypes.c_char_p, i32]),
        "hb_close": (None, [vp]),
        "hb_run_cycles": (u64, [vp, u64]),
        "hb_cycle": (u64, [vp]),
        "hb_state": (i32, [vp]),
        "hb_n_channels": (i32, []),
        "hb_pwm_pin": (i32, [i32, ctypes.c_char_p, ctypes.POINTER(i32), ctypes.POINTER(i32)]),
        "hb_uart_write": (i32, [vp, ctypes.c_char_p, i32]),
        "hb_uart_pending": (i32, [vp]),
        "hb_uart_read": (i32, [vp, vp, vp, i32]),
        "hb_uart_dropped": (u64, [vp]),
        "hb_edges": (i32, [vp, vp, vp, vp, i32]),
        "hb_edges_dropped": (u64, [vp]),
        "hb_pulse_cycles": (u64, [vp, i32]),
        "hb_last_edge_cycle": (u64, [vp, i32]),
        "hb_pin_level": (i32, [vp, i32]),
        "hb_set_imu_raw": (None, [vp, ctypes.POINTER(ctypes.c_int16)]),
        "hb_twi_reg": (i32, [vp, i32, i32]),
        "hb_set_adc_mv": (i32, [vp, i32, ctypes.c_uint32]),
        "hb_reset_count": (ctypes.c_uint32, [vp]),
        "hb_last_reset_cycle": (u64, [vp]),
        "hb_busy_max": (u64, [vp]),
        "hb_busy_total": (u64, [vp]),
    }
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype = res
        f.argtypes = args
    _lib = lib
    return lib


def pin_map() -> list[tuple[str, int, int]]:
    """(AVR port letter, bit, Arduino pin) per channel in DEFAULT_WIRE_ORDER, from firmware/src/pins.h."""
    lib = _load()
    out = []
    for ch in range(lib.hb_n_channels()):
        port = ctypes.create_string_buffer(1)
        bit, ard = ctypes.c_int(), ctypes.c_int()
        lib.hb_pwm_pin(ch, port, ctypes.byref(bit), ctypes.byref(ard))
        out.append((port.raw.decode("ascii"), bit.value, ard.value))
    return out


class AvrBoard:
    """The firmware in simavr: UART0 bytes in/out, PWM pin edges, SEN-10724 TWI slaves, ADC inputs.

    Not thread-safe: call it from one thread at a time (hil_node holds a lock)."""

    F_CPU = F_CPU

    def __init__(self, elf_path: str | Path | None = None) -> None:
        self._lib = _load()
        elf = Path(elf_path) if elf_path is not None else default_elf()
        if not elf.is_file():
            raise FirmwareMissingError(f"firmware {elf} not built: run `make -C firmware`")
        self.elf_path = elf
        err = ctypes.create_string_buffer(256)
        h = self._lib.hb_open(str(elf).encode(), err, len(err))
        if not h:
            raise RuntimeError(f"simavr could not load {elf}: {err.value.decode(errors='replace')}")
        self._h: int | None = h
        self._rx_buf = (ctypes.c_uint8 * 65536)()
        self._rx_stamps = (ctypes.c_uint64 * 65536)()
        self._e_cyc = np.zeros(65536, np.uint64)
        self._e_ch = np.zeros(65536, np.uint8)
        self._e_lvl = np.zeros(65536, np.uint8)

    # --- life cycle -------------------------------------------------------------------
    def close(self) -> None:
        """Free the simulated board (idempotent)."""
        if self._h:
            self._lib.hb_close(self._h)
            self._h = None

    def __enter__(self) -> AvrBoard:
        return self

    def __exit__(self, t: type[BaseException] | None, v: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    @property
    def handle(self) -> int:
        if not self._h:
            raise RuntimeError("AvrBoard is closed")
        return self._h

    # --- time -------------------------------------------------------------------------
    def run_cycles(self, n: int) -> int:
        """Run ``n`` AVR cycles (slightly more when the last instruction ends past them); returns the cycles run."""
        if n < 0:
            raise ValueError(f"negative cycle count {n}")
        return int(self._lib.hb_run_cycles(self.handle, int(n)))

    def run_seconds(self, s: float) -> int:
        """Run ``s`` seconds of AVR time."""
        return self.run_cycles(round(s * F_CPU))

    @property
    def cycle(self) -> int:
        """AVR cycles since power-on (not reset by a WDT reset)."""
        return int(self._lib.hb_cycle(self.handle))

    @property
    def time_s(self) -> float:
        """AVR time in seconds (cycle / 16 MHz)."""
        return self.cycle / F_CPU

    @property
    def cpu_state(self) -> int:
        """simavr cpu state (2 running, 3 sleeping; 7 done, 8 crashed: the core stopped)."""
        return int(self._lib.hb_state(self.handle))

    # --- UART0 ------------------------------------------------------------------------
    def uart_write(self, data: bytes) -> None:
        """Queue host -> board bytes; they reach the AVR at 115200 baud as it runs."""
        data = bytes(data)
        done = 0
        while done < len(data):
            chunk = data[done:]
            k = self._lib.hb_uart_write(self.handle, chunk, len(chunk))
            if k <= 0:
                raise BufferError(f"host -> board queue full ({self.uart_pending} bytes not yet delivered)")
            done += k

    @property
    def uart_pending(self) -> int:
        """Host -> board bytes queued, not yet delivered to the AVR."""
        return int(self._lib.hb_uart_pending(self.handle))

    def uart_read_stamped(self) -> tuple[bytes, np.ndarray]:
        """Board -> host bytes produced so far (drained) and the cycle at which each was sent."""
        chunks, stamps = [], []
        while True:
            n = self._lib.hb_uart_read(self.handle, self._rx_buf, self._rx_stamps, len(self._rx_buf))
            if n <= 0:
                break
            chunks.append(bytes(self._rx_buf[:n]))
            stamps.append(np.ctypeslib.as_array(self._rx_stamps)[:n].copy())
            if n < len(self._rx_buf):
                break
        if not chunks:
            return b"", np.zeros(0, np.uint64)
        return b"".join(chunks), np.concatenate(stamps)

    def uart_read(self) -> bytes:
        """Board -> host bytes produced so far (drained)."""
        return self.uart_read_stamped()[0]

    # --- PWM pins ---------------------------------------------------------------------
    def edges(self) -> np.ndarray:
        """PWM pin edges since the last call (drained): structured array (cycle, channel, level)."""
        parts = []
        while True:
            n = self._lib.hb_edges(
                self.handle,
                self._e_cyc.ctypes.data,
                self._e_ch.ctypes.data,
                self._e_lvl.ctypes.data,
                len(self._e_cyc),
            )
            if n <= 0:
                break
            a = np.zeros(n, EDGE_DTYPE)
            a["cycle"], a["channel"], a["level"] = self._e_cyc[:n], self._e_ch[:n], self._e_lvl[:n]
            parts.append(a)
            if n < len(self._e_cyc):
                break
        return np.concatenate(parts) if parts else np.zeros(0, EDGE_DTYPE)

    @property
    def edges_dropped(self) -> int:
        """Edges lost because the ring (65536) was not drained in time."""
        return int(self._lib.hb_edges_dropped(self.handle))

    def pulse_us(self) -> np.ndarray:
        """Last complete high-pulse width per channel in us, (5,) float (NaN before the first)."""
        out = np.full(N_CHANNELS, np.nan)
        for ch in range(N_CHANNELS):
            c = self._lib.hb_pulse_cycles(self.handle, ch)
            if c:
                out[ch] = c * 1e6 / F_CPU
        return out

    def last_edge_cycle(self, ch: int) -> int:
        """Cycle of the channel's last edge (0 before the first)."""
        return int(self._lib.hb_last_edge_cycle(self.handle, int(ch)))

    def pin_level(self, ch: int) -> int:
        """Current level (0/1) of the channel's pin."""
        return int(self._lib.hb_pin_level(self.handle, int(ch)))

    # --- sensors ----------------------------------------------------------------------
    def set_imu_raw(self, raw9: Sequence[int] | np.ndarray) -> None:
        """Nine signed int16 counts (RAW_FIELDS order ax..mz, board axes) into the chips' data registers."""
        r = np.asarray(raw9, dtype=np.int64).reshape(-1)
        if r.shape != (9,):
            raise ValueError(f"need 9 raw counts, got shape {r.shape}")
        if np.any(r < -32768) or np.any(r > 32767):
            raise ValueError(f"raw counts outside int16: {r.tolist()}")
        arr = (ctypes.c_int16 * 9)(*[int(x) for x in r])
        self._lib.hb_set_imu_raw(self.handle, arr)

    def twi_register(self, addr7: int, reg: int) -> int:
        """A register of a TWI slave model (0x53, 0x68, 0x1E), e.g. what the firmware's init wrote."""
        v = int(self._lib.hb_twi_reg(self.handle, int(addr7), int(reg)))
        if v < 0:
            raise ValueError(f"no TWI slave model at 0x{addr7:02x}")
        return v

    def set_adc_volts(self, ch: int, volts: float) -> None:
        """ADC input ``ch`` (0 = A0 pitch, 1 = A1 roll, 2 = A2 yaw) in volts, clipped to 0..AVcc (5 V).

        The firmware reads the count an ATmega2560 converts ``volts`` to (datasheet: floor(V x 1024 /
        AVcc), 0..1023; heli_msgs_py.pot_sim.counts_of, as plant_node and firmware_emulator): simavr's ADC
        takes integer millivolts and converts floor(mV x 1023 / 5000), one count low at mid scale, so the
        input is the millivolts that give that count (:func:`adc_input_mv`)."""
        if not 0 <= int(ch) < 3:
            raise ValueError(f"ADC channel {ch} not in 0..2")
        v = float(volts)
        if not np.isfinite(v):
            raise ValueError(f"non-finite ADC voltage {volts}")
        self._lib.hb_set_adc_mv(self.handle, int(ch), adc_input_mv(v))

    # --- resets, load -----------------------------------------------------------------
    @property
    def reset_count(self) -> int:
        """Core resets since power-on (WDT resets)."""
        return int(self._lib.hb_reset_count(self.handle))

    @property
    def last_reset_cycle(self) -> int:
        """Cycle of the last core reset (0 if none)."""
        return int(self._lib.hb_last_reset_cycle(self.handle))

    @property
    def busy_max_cycles(self) -> int:
        """Most CPU cycles not sleeping in one completed 20 ms window (of 320000)."""
        return int(self._lib.hb_busy_max(self.handle))

    @property
    def busy_total_cycles(self) -> int:
        """CPU cycles not sleeping since power-on."""
        return int(self._lib.hb_busy_total(self.handle))
