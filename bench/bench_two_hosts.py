"""Traffic of the graph split over two hosts (issue 25): bytes per second across the link.

    source scripts/env.sh && python bench/bench_two_hosts.py [--duration 20] [--realtime]

Runs ``launch_rig --part rig --split interface`` (lockstep unless ``--realtime``) in the rig's
network namespace and ``--part station`` in the station's (tests/twohost.py: a veth,
198.18.0.0/24, SUBNET discovery, UDPv4 only; needs root), then prints
- the wire traffic: bytes and packets each way on the rig's veth end over the whole run (IP, UDP
  and RTPS headers, discovery and acknowledgements included) per second of sim time: what a real
  time run sends per second, plus the start-up's discovery spread over the run;
- the payload per topic: serialized message bytes per sim second from the station's bag, for the
  topics that cross (the plant's to the station, actuator_cmd back).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import twohost  # noqa: E402

from harness import executable, pick_domain_id, wait_for  # noqa: E402

# topics that cross the link with --split interface (the plant on the rig): rig -> station, station -> rig
RIG_TO_STATION = ["/heli/imu/data_raw", "/heli/imu/mag", "/heli/ground_truth", "/heli/joint_states", "/clock"]
STATION_TO_RIG = ["/heli/actuator_cmd"]


def veth_stats(th: twohost.TwoHosts) -> dict[str, int]:
    """tx/rx bytes and packets of the rig's veth end."""
    s = json.loads(twohost.ip("-j", "-s", "link", "show", th.rig.veth, netns=th.rig.netns).stdout)[0]["stats64"]
    return {"tx_bytes": s["tx"]["bytes"], "tx_packets": s["tx"]["packets"], "rx_bytes": s["rx"]["bytes"], "rx_packets": s["rx"]["packets"]}


def payload_per_topic(bag: Path) -> tuple[dict[str, int], dict[str, int]]:
    """(serialized bytes per topic, messages per topic) of the bag."""
    from mcap.reader import make_reader

    size: dict[str, int] = defaultdict(int)
    count: dict[str, int] = defaultdict(int)
    with open(next(bag.glob("*.mcap")), "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            size[channel.topic] += len(message.data)
            count[channel.topic] += 1
    return size, count


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="scenario, s (real time)")
    ap.add_argument("--realtime", action="store_true", help="the plant paced in real time (default: lockstep)")
    a = ap.parse_args()
    os.system("uptime")
    out = Path(tempfile.mkdtemp(prefix="bench_two_hosts_"))
    twohost.remove_stale()
    th = twohost.TwoHosts(out, pick_domain_id())
    try:
        th.up()
        exe = executable("heli_bringup", "launch_rig")
        common = ["--split", "interface", "--duration", str(a.duration), "--cpu-latency-us", "-1", *(["--realtime"] if a.realtime else [])]
        s0 = veth_stats(th)
        rig = th.start(th.rig, "launch_rig", [exe, "--part", "rig", *common, "--out", out / "rig"])
        station = th.start(th.station, "launch_rig", [exe, "--part", "station", *common, "--out", out / "station"])
        wait_for(lambda: not station.alive(), a.duration + 120, "the station half to finish", poll=0.2)
        rc_rig = rig.wait(60)
        s1 = veth_stats(th)
        print(f"station exit {station.popen.returncode}, rig exit {rc_rig}")
        for line in station.log().splitlines():
            if "of sim time in" in line or line.startswith("[review] PASS:") or line.startswith("[review] FAIL"):
                print(line)
        size, count = payload_per_topic(out / "station" / "bag")
        ran = re.search(r"ran ([0-9.]+) s of sim time", station.log())
        span = float(ran.group(1)) if ran else a.duration  # sim s of the run (the station's launcher says)
        print(f"\nwire, rig veth, the whole run per sim s ({span:.1f} s):")
        for d, name in (("tx", "rig -> station"), ("rx", "station -> rig")):
            b = (s1[f"{d}_bytes"] - s0[f"{d}_bytes"]) / span
            p = (s1[f"{d}_packets"] - s0[f"{d}_packets"]) / span
            print(f"  {name}: {b / 1000:.1f} kB/s, {p:.0f} packets/s")
        print(f"\npayload per topic per sim s (serialized bytes in the station's bag, {span:.1f} s):")
        print("  | topic | direction | msgs/s | B/msg | kB/s |")
        print("  | --- | --- | --- | --- | --- |")
        total = {"rig -> station": 0.0, "station -> rig": 0.0}
        for topics, d in ((RIG_TO_STATION, "rig -> station"), (STATION_TO_RIG, "station -> rig")):
            for tp in topics:
                if count.get(tp):
                    rate, bps = count[tp] / span, size[tp] / span
                    total[d] += bps
                    print(f"  | {tp} | {d} | {rate:.1f} | {size[tp] / count[tp]:.0f} | {bps / 1000:.2f} |")
        for d, bps in total.items():
            print(f"  total payload {d}: {bps / 1000:.2f} kB/s")
        return 0 if station.popen.returncode == 0 and rc_rig == 0 else 1
    finally:
        th.close()


if __name__ == "__main__":
    sys.exit(main())
