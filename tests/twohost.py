"""Two hosts on one machine: a pair of network namespaces joined by a veth (DESIGN.md, "DDS on
these machines", the two-host exception).

- Namespaces ``heli2h-<pid>-<n>-rig`` / ``...-station`` (unique per test run), veth ends ``rig0`` /
  ``sta0`` created inside them (never in the host's namespace), addresses 198.18.0.1/24 (rig) and
  198.18.0.2/24 (station), lo up, a multicast route 224.0.0.0/4 on the veth, no default route: a
  packet can reach the other namespace or nowhere.
- Processes started with :meth:`TwoHosts.start` run inside a namespace (``ip netns exec``) with the
  test's environment plus ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``,
  ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` (no shared memory across the one kernel) and the test's own
  ``ROS_DOMAIN_ID``, and a TMPDIR of its host. Only there; every other process keeps the LOCALHOST rule.
- :meth:`TwoHosts.close` (the fixture's finalizer, also on failure) stops the processes, kills any
  left in the namespaces and deletes both namespaces (which deletes the veth).
- :func:`remove_stale` deletes namespaces of this prefix whose creating pid is gone (a crashed run).
- Without permission for ``ip netns`` the fixture FAILS, naming the command (CI runs as root).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from harness import Proc, Procs, executable, wait_for

PREFIX = "heli2h-"
SUBNET = "198.18.0.0/24"
MULTICAST = "224.0.0.0/4"
_seq = itertools.count()


class NetnsError(AssertionError):
    """An ``ip`` command of the two-host rig failed (no permission, no iproute2)."""


@dataclass(frozen=True)
class Host:
    """One side of the pair: its namespace, veth end and address."""

    role: str  # "rig" or "station"
    netns: str
    veth: str
    addr: str  # without prefix length


def ip(*args: str, netns: str | None = None, check: bool = True) -> subprocess.CompletedProcess:
    """Run ``ip args`` (inside ``netns`` if given); raise :class:`NetnsError` on failure."""
    argv = ["ip", *(["-n", netns] if netns else []), *args]
    try:
        r = subprocess.run(argv, capture_output=True, text=True, timeout=10)
    except FileNotFoundError as e:
        raise NetnsError(f"two-host tests need iproute2 (`ip`): {e}") from e
    if check and r.returncode != 0:
        raise NetnsError(f"`{' '.join(argv)}` failed (rc {r.returncode}): {r.stderr.strip()}"
                         " -- the two-host tests need root (CAP_NET_ADMIN) for ip netns / veth")
    return r


def list_netns() -> list[str]:
    """Names of the network namespaces known to ``ip netns``."""
    return [line.split()[0] for line in ip("netns", "list").stdout.splitlines() if line.strip()]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _kill_inside(netns: str) -> None:
    """SIGKILL every process still running inside ``netns``."""
    r = ip("netns", "pids", netns, check=False)
    for tok in r.stdout.split():
        with contextlib.suppress(ProcessLookupError, ValueError):
            os.kill(int(tok), signal.SIGKILL)


def delete_netns(netns: str) -> None:
    """Kill what runs inside ``netns`` and delete it (its veth end goes with it)."""
    _kill_inside(netns)
    ip("netns", "delete", netns, check=False)


def remove_stale() -> list[str]:
    """Delete namespaces of :data:`PREFIX` left by runs whose process is gone; return their names."""
    gone = []
    for ns in list_netns():
        if not ns.startswith(PREFIX):
            continue
        try:
            pid = int(ns[len(PREFIX):].split("-")[0])
        except ValueError:
            pid = -1
        if pid <= 0 or not _pid_alive(pid):
            delete_netns(ns)
            gone.append(ns)
    return gone


class TwoHosts:
    """The rig and the station, each a namespace; processes of the test run in one of them."""

    def __init__(self, log_dir: Path, domain_id: int) -> None:
        base = f"{PREFIX}{os.getpid()}-{next(_seq)}"
        self.rig = Host("rig", f"{base}-rig", "rig0", "198.18.0.1")
        self.station = Host("station", f"{base}-station", "sta0", "198.18.0.2")
        self.domain_id = domain_id
        self.procs = Procs(domain_id=domain_id, log_dir=log_dir)
        self._made: list[str] = []

    @property
    def hosts(self) -> tuple[Host, Host]:
        return self.rig, self.station

    def env(self) -> dict[str, str]:
        """What a process inside a namespace gets on top of the test's environment."""
        return {
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
            "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
            "ROS_DOMAIN_ID": str(self.domain_id),
        }

    def up(self) -> None:
        """Create both namespaces, the veth between them, addresses and routes."""
        for h in self.hosts:
            ip("netns", "add", h.netns)
            self._made.append(h.netns)
        ip("link", "add", self.rig.veth, "netns", self.rig.netns, "type", "veth",
           "peer", "name", self.station.veth, "netns", self.station.netns)
        for h in self.hosts:
            ip("addr", "add", f"{h.addr}/24", "dev", h.veth, netns=h.netns)
            ip("link", "set", "lo", "up", netns=h.netns)
            ip("link", "set", h.veth, "up", netns=h.netns)
            ip("route", "replace", MULTICAST, "dev", h.veth, netns=h.netns)
        for h in self.hosts:  # the rule: no way out of the pair
            routes = ip("route", "show", "default", netns=h.netns).stdout.strip()
            if routes:
                raise NetnsError(f"{h.netns} has a default route: {routes}")

    def start(self, host: Host, name: str, argv: Sequence[str | os.PathLike], env: dict[str, str] | None = None) -> Proc:
        """Start ``argv`` inside ``host``'s namespace with the two-host DDS environment."""
        tmp = self.procs.log_dir / f"{host.role}_tmp"  # a temp dir per host, as on two machines (launch_rig's domain lock)
        tmp.mkdir(exist_ok=True)
        return self.procs.start(f"{host.role}_{name}", ["ip", "netns", "exec", host.netns, *argv],
                                env={**self.env(), "TMPDIR": str(tmp), **(env or {})})

    def link_down(self, host: Host) -> None:
        """Take ``host``'s veth end down (the peer loses carrier too)."""
        ip("link", "set", host.veth, "down", netns=host.netns)

    def link_up(self, host: Host) -> None:
        """Bring ``host``'s veth end up again and restore its multicast route (the kernel drops a
        device's IPv4 routes when it goes down; the connected /24 comes back with the address)."""
        ip("link", "set", host.veth, "up", netns=host.netns)
        ip("route", "replace", MULTICAST, "dev", host.veth, netns=host.netns)

    def close(self) -> None:
        """Stop the processes and delete both namespaces (safe to call twice, also after a failed up)."""
        try:
            self.procs.stop_all()
        finally:
            for ns in self._made:
                delete_netns(ns)
            self._made.clear()


# ----------------------------------------------------------------------------- clock offset (issue 25)


def faketime_lib() -> Path:
    """libfaketime's preload library (Debian ``libfaketime``; scripts/setup.sh installs it)."""
    found = sorted(Path("/usr/lib").glob("*/faketime/libfaketime.so.1")) + sorted(Path("/usr/lib").glob("faketime/libfaketime.so.1"))
    if not found:
        raise NetnsError("the clock-offset tests need libfaketime (Debian packages faketime, libfaketime): run scripts/setup.sh")
    return found[0]


def clock_offset_env(offset_s: float) -> dict[str, str]:
    """Environment of a rig-side process whose wall clock (CLOCK_REALTIME) is ``offset_s`` ahead of
    the station's (negative: behind), as on a rig computer whose clock is off. libfaketime 0.9.10
    (Debian bookworm) as measured here (/tmp experiments, README "Two machines"):

    - ``FAKETIME_DONT_FAKE_MONOTONIC=1``: only the wall clock. A real computer's offset is in its
      wall clock; its monotonic clock is its own and never compared across hosts. Faked, libfaketime
      makes CLOCK_MONOTONIC read the faked epoch time, and Python's ``threading.Event.wait(0.2)``
      hung (602 s until killed).
    - ``FAKETIME_FORCE_MONOTONIC_FIX=0``: the fix libfaketime turns on for this glibc rewrites the
      timeouts of ``pthread_cond_timedwait``: interface_node under it, with the station's nodes
      matched, read 54 of 484 board samples in 12 s (stalls up to 1.45 s); with 0, 590 at a 19.99 ms
      mean period (emulator and interface in the rig's namespace, the station's cekf and pid matched).
    - FAKETIME is a fixed offset from the environment: nothing to re-read (FAKETIME_NO_CACHE only
      matters for a FAKETIME_TIMESTAMP_FILE that changes).
    - Python's ``time.sleep`` fails with EINVAL under it in every setting tried (its absolute
      CLOCK_MONOTONIC clock_nanosleep): only rclpy processes that wait in rcl or on
      threading/select run under it; the firmware emulator (the board, which has no wall clock of
      its own) runs without it."""
    return {"LD_PRELOAD": str(faketime_lib()), "FAKETIME": f"{offset_s:+g}", "FAKETIME_DONT_FAKE_MONOTONIC": "1",
            "FAKETIME_FORCE_MONOTONIC_FIX": "0"}


PROBE = Path(__file__).parent / "procs" / "link_probe.py"


def statuses(probe: Proc, prefix: str) -> list[dict]:
    """The /diagnostics statuses the station's probe printed, of the node whose name starts ``prefix``."""
    out = []
    for line in probe.log().splitlines():
        if line.startswith("{"):
            st = json.loads(line)
            if st["name"].startswith(prefix):
                out.append(st)
    return out


def wall_clock_split(th: TwoHosts, tmp_path: Path, offset_s: float) -> Proc:
    """The wall-clock path split at the interface: on the rig the firmware emulator (the board: no
    wall clock of its own, not offset) and interface_node with its wall clock ``offset_s`` off
    (libfaketime); on the station cekf_node, pid_node (no sim time) and a /diagnostics probe.
    Watchdog and staleness at 25 samples, as the single-host hardware test (this VM's CPU stalls)."""
    link = tmp_path / "ttyHELI"
    probe = th.start(th.station, "diag_probe", [sys.executable, PROBE, "diag"])
    th.start(th.station, "cekf", [executable("heli_estimator", "cekf_node")])
    th.start(th.station, "pid", [executable("heli_controller", "pid_node"), "--ros-args", "-p", "stale_samples:=25"])
    emu = th.start(th.rig, "emulator", [executable("heli_interface", "firmware_emulator"), "--link", link, "--rate", "50"])
    wait_for(lambda: link.exists() or not emu.alive(), 30.0, "the emulator's pty link")
    th.start(th.rig, "interface", [executable("heli_interface", "interface_node"), "--ros-args", "-p", f"serial.port:={link}",
                                   "-p", "failsafe.timeout_samples:=25"], env=clock_offset_env(offset_s))
    return probe
