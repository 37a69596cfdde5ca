"""Packet capture for the traffic rules (DESIGN.md "DDS on these machines"): what reaches an
interface of this host's network namespace. :class:`Capture`: a raw AF_PACKET socket per interface
(needs root, no tool); :class:`TcpDump`: tcpdump with a BPF filter (the Debian package), also
inside a namespace (the positive control of the two-host tests). Both count what they see, so the
two can be checked against each other."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path

TWO_HOST_NET = bytes([198, 18, 0])  # 198.18.0.0/24 (tests/twohost.py)


def default_iface() -> str | None:
    """The interface of the default route, else the first one that is not loopback."""
    for line in Path("/proc/net/route").read_text().splitlines()[1:]:
        f = line.split()
        if f[1] == "00000000":
            return f[0]
    names = [n for n in os.listdir("/sys/class/net") if n != "lo"]
    return names[0] if names else None


class Capture:
    """Raw AF_PACKET capture of UDP on one interface (needs root); counts RTPS packets."""

    def __init__(self, iface: str) -> None:
        self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(0x0003))
        self.sock.bind((iface, 0))
        self.sock.settimeout(0.1)
        self.rtps = 0  # UDP packets whose payload starts with "RTPS"
        self.dds_ports = 0  # UDP packets to/from the DDS port range 7400..7400+250*233
        self.multicast = 0  # IPv4 multicast destinations
        self.two_host_net = 0  # IPv4 packets from or to 198.18.0.0/24 (the two-host tests' namespaces)
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                pkt = self.sock.recv(65535)
            except TimeoutError:
                continue
            except OSError:
                return
            self._inspect(pkt)

    def _inspect(self, pkt: bytes) -> None:
        eth_type = struct.unpack("!H", pkt[12:14])[0]
        off = 14
        if eth_type == 0x8100:  # VLAN
            eth_type = struct.unpack("!H", pkt[16:18])[0]
            off = 18
        if eth_type == 0x0800:
            ihl = (pkt[off] & 0x0F) * 4
            proto, src, dst = pkt[off + 9], pkt[off + 12 : off + 16], pkt[off + 16 : off + 20]
            if 224 <= dst[0] <= 239:
                self.multicast += 1
            if TWO_HOST_NET in (src[:3], dst[:3]):
                self.two_host_net += 1
            l4 = off + ihl
        elif eth_type == 0x86DD:
            proto, dst = pkt[off + 6], pkt[off + 24 : off + 40]
            if dst[0] == 0xFF:
                self.multicast += 1
            l4 = off + 40
        else:
            return
        if proto != 17:
            return
        sport, dport = struct.unpack("!HH", pkt[l4 : l4 + 4])
        if any(7400 <= p <= 7400 + 250 * 233 for p in (sport, dport)):
            self.dds_ports += 1
        if pkt[l4 + 8 : l4 + 12] == b"RTPS":
            self.rtps += 1

    def close(self) -> None:
        self._stop.set()
        self._t.join(2.0)
        self.sock.close()


# ----------------------------------------------------------------------------- tcpdump (issue 25)

# what must never reach the host's own interfaces from the two-host tests: their subnet, and the
# DDS discovery multicast group (Fast DDS's default, 239.255.0.1; ports 7400 + 250 * domain)
TWO_HOST_LEAK_FILTER = "net 198.18.0.0/24 or dst host 239.255.0.1"


class TcpDump:
    """``tcpdump -i IFACE -n -l FILTER`` (needs root and the Debian package tcpdump), optionally
    inside a network namespace; :meth:`close` stops it and returns the packet lines it printed.
    ``-i any`` in the host's namespace covers every interface of it (lo, eth0, ...), not the
    namespaces' (their veth ends live there)."""

    def __init__(self, log: Path, bpf: str = TWO_HOST_LEAK_FILTER, iface: str = "any", netns: str | None = None,
                 timeout: float = 10.0) -> None:
        exe = shutil.which("tcpdump")
        if exe is None:
            raise AssertionError("tcpdump not found: install the Debian package tcpdump (scripts/setup.sh does)")
        self.log, self.err = Path(log), Path(log).with_suffix(".err")
        argv = [*(["ip", "netns", "exec", netns] if netns else []), exe, "-i", iface, "-n", "-l", "-tt", bpf]
        with open(self.log, "wb") as out, open(self.err, "wb") as err:
            self.popen = subprocess.Popen(argv, stdout=out, stderr=err, stdin=subprocess.DEVNULL)
        deadline = time.monotonic() + timeout
        while b"listening on" not in self.err.read_bytes():  # capturing from here on
            if self.popen.poll() is not None or time.monotonic() > deadline:
                self.popen.kill()
                raise AssertionError(f"tcpdump did not start: {argv}: {self.err.read_text(errors='replace')[-500:]}")
            time.sleep(0.02)

    def packets(self) -> list[str]:
        """The packet lines printed so far."""
        return [ln for ln in self.log.read_text(errors="replace").splitlines() if ln.strip()]

    def close(self) -> list[str]:
        """Stop the capture (SIGINT: tcpdump flushes) and return its packet lines."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(5.0)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(5.0)
        return self.packets()
