"""Process hygiene of launch_rig (Linux): children that die with the launcher, one launcher per
ROS domain, and finding a run's processes in /proc. No rclpy here.

- :func:`die_with_parent`: a ``preexec_fn`` that asks the kernel for SIGTERM when the
  launcher dies (``prctl(PR_SET_PDEATHSIG)``), also on SIGKILL; the nodes' own parent watch
  (heli_msgs_py.executor, ``HELI_PARENT_PID``) covers grandchildren and wrappers.
- :class:`DomainLock`: an exclusive ``flock`` per ROS_DOMAIN_ID, held while a launcher runs
  (released by the kernel however the launcher ends).
- :func:`processes_with_env`: pids whose environment holds given entries (a run's processes:
  its ROS_DOMAIN_ID and HELI_PARENT_PID).
- :func:`participants_in_domain`: how many DDS participants of a domain run on this host
  (their discovery ports are bound; a killed process's port is free at once, unlike its
  discovery entry, which lasts its lease).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import fcntl
import os
import signal
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path

from heli_msgs_py import dds

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>

_libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
_prctl = _libc.prctl  # resolved before any fork: the child only calls it
_prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
_prctl.restype = ctypes.c_int


def die_with_parent(parent_pid: int, sig: int = signal.SIGTERM) -> Callable[[], None]:
    """``preexec_fn`` for a child of ``parent_pid``: the kernel sends it ``sig`` when the
    parent (the thread that forks it: call Popen from the launcher's main thread) dies; if
    the parent is already gone by then, the child exits at once."""

    def preexec() -> None:
        _prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        if os.getppid() != parent_pid:  # the parent died between fork and prctl
            os._exit(1)

    return preexec


class DomainLock:
    """An exclusive lock on ROS_DOMAIN_ID ``domain`` for this host (a file in the temp dir
    holding the owner's pid). :meth:`acquire` returns '' or who holds it. ``part`` (one half of a
    split graph, launch_rig --part): a lock of that half, so the two halves on one host (the
    two-host tests' namespaces share /tmp) do not refuse each other."""

    def __init__(self, domain: int, directory: Path | None = None, part: str = "") -> None:
        self.domain = int(domain)
        suffix = f"_{part}" if part else ""
        self.path = Path(directory or tempfile.gettempdir()) / f"heli_rig_domain_{self.domain}{suffix}.lock"
        self._fd: int | None = None

    def acquire(self) -> str:
        """Take the lock; '' on success, else a description of the holder. An unusable lock
        file (another user's) is not an error: '' and :attr:`held` False."""
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError:
            return ""
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            return f"another launch_rig (pid {holder}) holds ROS_DOMAIN_ID={self.domain} ({self.path})"
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return ""

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Give the lock back (the kernel does it too when the process ends)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


MAX_PARTICIPANTS = 120  # participant ids per domain whose RTPS ports fit in its 250-port range


def participants_in_domain(domain: int) -> int:
    """DDS participants of ROS_DOMAIN_ID ``domain`` on this host: participant ids whose
    metatraffic unicast port (heli_msgs_py.dds.unicast_port) is bound on loopback."""
    return sum(not dds.udp_port_free(dds.unicast_port(domain, pid)) for pid in range(MAX_PARTICIPANTS))


def environ_of(pid: int) -> dict[str, str] | None:
    """Environment of process ``pid`` from /proc (None if gone or not readable)."""
    try:
        raw = Path(f"/proc/{pid}/environ").read_bytes()
    except OSError:
        return None
    out: dict[str, str] = {}
    for item in raw.split(b"\0"):
        k, sep, v = item.partition(b"=")
        if sep:
            out[k.decode(errors="replace")] = v.decode(errors="replace")
    return out


def processes_with_env(entries: Mapping[str, str]) -> list[int]:
    """Pids of the live (not zombie) processes whose environment holds every entry."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        env = environ_of(int(d.name))
        if env and all(env.get(k) == v for k, v in entries.items()) and not _zombie(int(d.name)):
            pids.append(int(d.name))
    return sorted(pids)


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except (OSError, IndexError):
        return True
