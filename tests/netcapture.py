"""Raw packet capture for the traffic rules (DESIGN.md "DDS on these machines"): what reaches an
interface of this host's network namespace (AF_PACKET, needs root; no tcpdump needed)."""

from __future__ import annotations

import os
import socket
import struct
import threading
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
