"""Traffic of the graph split over two hosts (issue 25): bytes per second across the link.

    source scripts/env.sh && python bench/bench_two_hosts.py [--duration 60] [--realtime] [--split interface|loop|both]
    source scripts/env.sh && python bench/bench_two_hosts.py --failsafe 20
    source scripts/env.sh && python bench/bench_two_hosts.py --clock-offsets 0.5,-0.5,5,-5 [--offset-run 20]

Runs ``launch_rig --part rig --split SPLIT`` (lockstep unless ``--realtime``) in the rig's
network namespace and ``--part station`` in the station's (tests/twohost.py: a veth,
198.18.0.0/24, SUBNET discovery, UDPv4 only; needs root), then prints
- the wire traffic: bytes and packets each way on the rig's veth end over the whole run (IP, UDP
  and RTPS headers, discovery and acknowledgements included) per second of sim time: what a real
  time run sends per second, plus the start-up's discovery spread over the run;
- the payload per topic: serialized message bytes per sim second of the topics that cross
  (heli_msgs_py.qos.RIG_LINK_TOPICS) from the bag that holds them all (--split interface: the
  station's; loop: the rig's, which the station's best-effort recorder reads), and the total each
  way, against the rig link's Wi-Fi budget (qos.RIG_LINK_BUDGET_BPS).

``--failsafe N``: N link-cut trials with the controller on the station (tests/linkcut.py: the
hardware path, firmware_emulator + interface on the rig): the rig's veth down for 1 s each; the
fail-safe latency from the last command the interface passed on to the neutral line (both stamps
from the emulator's command log, one process, one clock), the resumptions without
~/clear_failsafe, the station recorder's gap. PASS/FAIL lines against issue 25's figures.

``--clock-offsets``: per offset (s) the wall-clock path split at the interface
(twohost.wall_clock_split: firmware emulator + interface_node on the rig, its wall clock off by
libfaketime; cekf_node + pid_node on the station) for ``--offset-run`` wall s after the offset is
decided; prints what the estimator and the controller measured (clock_offset_ms: the offset minus
the smallest transport latency), their verdict, the time from start to it, the stamp rejections
after it and the controller's commands, and a PASS/FAIL line per offset: works, or refused at
start-up with an ERROR naming it, never stuck in OK.

Every mode: tcpdump on the host's own interfaces (``-i any``, tests/netcapture.TWO_HOST_LEAK_FILTER:
198.18.0.0/24 or the DDS discovery group) through the whole bench; a PASS/FAIL line on its count.
Each split's run: a PASS/FAIL line per half that reviewed (the graph's own review, with the fig.
4.13 steps' worst abs(e_ss) from its metrics.json).
"""

from __future__ import annotations

import argparse
import contextlib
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
from netcapture import TWO_HOST_LEAK_FILTER, TcpDump  # noqa: E402

from harness import executable, pick_domain_id, wait_for  # noqa: E402
from heli_msgs_py.qos import RIG_LINK_BUDGET_BPS, RIG_LINK_TOPICS  # noqa: E402


def veth_stats(th: twohost.TwoHosts) -> dict[str, int]:
    """tx/rx bytes and packets of the rig's veth end."""
    s = json.loads(twohost.ip("-j", "-s", "link", "show", th.rig.veth, netns=th.rig.netns).stdout)[0]["stats64"]
    return {"tx_bytes": s["tx"]["bytes"], "tx_packets": s["tx"]["packets"], "rx_bytes": s["rx"]["bytes"], "rx_packets": s["rx"]["packets"]}


def payload_per_topic(bag: Path, split_name: str = "") -> tuple[dict[str, int], dict[str, int]]:
    """(serialized bytes per topic, messages per topic) of the bag. With ``split_name``, /diagnostics
    is counted per half it comes from: ``/diagnostics@rig`` and ``/diagnostics@station``."""
    from mcap.reader import make_reader

    size: dict[str, int] = defaultdict(int)
    count: dict[str, int] = defaultdict(int)
    with open(next(bag.glob("*.mcap")), "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            topic = channel.topic
            if split_name and topic == "/diagnostics":
                topic += "@" + diagnostics_half(message.data, split_name)
            size[topic] += len(message.data)
            count[topic] += 1
    return size, count


def diagnostics_half(cdr: bytes, split_name: str) -> str:
    """'rig' or 'station': the half whose node published this DiagnosticArray (its first status:
    '<node>: ...', the recorder's 'heli rig <node>')."""
    from heli_bringup import bagio, split

    st = bagio.deserialize(cdr, "diagnostic_msgs/msg/DiagnosticArray").status
    name = st[0].name if st else ""
    node = name.removeprefix("heli rig ") if name.startswith("heli rig ") else name.split(":")[0]
    return "rig" if node in split.rig_nodes(split_name) else "station"


def traffic(split: str, duration: float, realtime: bool) -> tuple[bool, dict[str, float]]:
    """One split's run across the veth: prints its figures; -> (both halves exited 0, kB/s per direction)."""
    out = Path(tempfile.mkdtemp(prefix=f"bench_two_hosts_{split}_"))
    th = twohost.TwoHosts(out, pick_domain_id())
    try:
        th.up()
        exe = executable("heli_bringup", "launch_rig")
        common = ["--split", split, "--duration", str(duration), "--cpu-latency-us", "-1", *(["--realtime"] if realtime else [])]
        s0 = veth_stats(th)
        rig = th.start(th.rig, "launch_rig", [exe, "--part", "rig", *common, "--out", out / "rig"])
        station = th.start(th.station, "launch_rig", [exe, "--part", "station", *common, "--out", out / "station"])
        wait_for(lambda: not station.alive() and not rig.alive(), duration + 180, "both halves to finish", poll=0.2)
        s1 = veth_stats(th)
        rc = (rig.popen.returncode, station.popen.returncode)
        print(f"\n== --split {split}: rig exit {rc[0]}, station exit {rc[1]}")
        for who, p in (("rig", rig), ("station", station)):
            for line in p.log().splitlines():
                if "of sim time in" in line or line.startswith(("[review] PASS:", "[review] FAIL")):
                    print(f"  {who}: {line}")
        review_ok = reviews(split, out, {"rig": rig, "station": station})
        holder = rig if split == "loop" else station
        size, count = payload_per_topic(out / ("rig" if split == "loop" else "station") / "bag", split)
        ran = re.search(r"ran ([0-9.]+) s of sim time", holder.log())
        span = float(ran.group(1)) if ran else duration  # sim s of the run (the launcher that recorded says)
        print(f"  wire, rig veth, the whole run per sim s ({span:.1f} s):")
        wire = {}
        for d, name in (("tx", "rig -> station"), ("rx", "station -> rig")):
            b = (s1[f"{d}_bytes"] - s0[f"{d}_bytes"]) / span
            p = (s1[f"{d}_packets"] - s0[f"{d}_packets"]) / span
            wire[name] = b
            print(f"    {name}: {b / 1000:.1f} kB/s, {p:.0f} packets/s")
        print(f"  payload per topic per sim s (serialized bytes, {holder.name}'s bag, {span:.1f} s):")
        print("  | topic | direction | msgs/s | B/msg | kB/s | RIG_LINK Hz | reliability |")
        print("  | --- | --- | --- | --- | --- | --- | --- |")
        total = {"rig -> station": 0.0, "station -> rig": 0.0}
        for lt in RIG_LINK_TOPICS[split]:
            key = lt.topic + (f"@{lt.direction.split()[0]}" if lt.topic == "/diagnostics" else "")
            if count.get(key):
                rate, bps = count[key] / span, size[key] / span
                total[lt.direction] += bps
                print(f"  | {lt.topic} | {lt.direction} | {rate:.1f} | {size[key] / count[key]:.0f} | {bps / 1000:.2f} | "
                      f"{lt.rate_hz:g} | {lt.reliability} |")
        for d, bps in total.items():
            print(f"  total payload {d} (--split {split}): {bps / 1000:.2f} kB/s")
        both = sum(wire.values())
        ok = both <= RIG_LINK_BUDGET_BPS
        print(f"{'PASS' if ok else 'FAIL'} --split {split}: wire both ways {both / 1000:.1f} kB/s per sim s within the rig "
              f"link's budget of {RIG_LINK_BUDGET_BPS / 1000:.0f} kB/s (qos.RIG_LINK_BUDGET_BPS)")
        return rc == (0, 0) and ok and review_ok, {k: v / 1000 for k, v in total.items()}
    finally:
        th.close()


def reviews(split: str, out: Path, halves: dict) -> bool:
    """The graph's own review of the run: a PASS/FAIL line per half that reviewed (its launcher's
    '[review] PASS: k of n checks passed'; the half holding the loop's bag must have one), with the
    fig. 4.13 steps' worst abs(e_ss) and the missed samples from its report/metrics.json."""
    loop_half = "rig" if split == "loop" else "station"
    ok_all = True
    for who, p in halves.items():
        verdict = next((ln for ln in p.log().splitlines() if ln.startswith(("[review] PASS:", "[review] FAIL:"))), None)
        if verdict is None:
            if who == loop_half:
                print(f"FAIL --split {split}: the {who} half (the loop's recording) printed no review verdict")
                ok_all = False
            continue
        figs = ""
        mj = out / who / "report" / "metrics.json"
        if mj.exists():
            m = json.loads(mj.read_text())
            ess = [abs(st["ess"]) for st in m.get("steps", []) if st.get("steady") and st.get("ess") is not None]
            lp = m.get("loop", {})
            figs = (f" (fig. 4.13: {len(ess)} settled segments, worst abs(e_ss) {max(ess):.3f} deg; missed samples "
                    f"{lp.get('missed_samples', '-')}, latency p99 {lp.get('latency_ms', {}).get('p99', float('nan')):.2f} ms)"
                    if ess else "")
        ok = verdict.startswith("[review] PASS:")
        ok_all &= ok
        print(f"{'PASS' if ok else 'FAIL'} --split {split}: the {who} half's review: {verdict.removeprefix('[review] ')}{figs}")
    return ok_all


def failsafe(n: int) -> bool:
    """``n`` 1 s link cuts with the controller on the station (tests/linkcut.py); prints PASS/FAIL lines."""
    import linkcut

    out = Path(tempfile.mkdtemp(prefix="bench_two_hosts_failsafe_"))
    th = twohost.TwoHosts(out, pick_domain_id())
    trials = []
    try:
        th.up()
        hs = linkcut.start(th, out / "hw")
        try:
            for k in range(n):
                tr = linkcut.trial(hs, 1.0)
                trials.append(tr)
                print(f"trial {k + 1:2d}: fail-safe {tr.latency_ms:6.1f} ms after the last command, {tr.ignored_after_up:3d} commands "
                      f"ignored while latched, {tr.live_while_latched} live lines before the clear, "
                      f"{'live again' if tr.resumed_after_clear else 'NOT live'} after ~/clear_failsafe", flush=True)
        finally:
            rcs = linkcut.stop(hs)
        gap = linkcut.station_gap(hs)
        gaps = linkcut.station_gap(hs, "/heli/imu/data_raw")
    finally:
        th.close()
    lat = [t.latency_ms for t in trials if t.latency_ms is not None]
    import numpy as np

    x = np.asarray(lat)
    print(f"fail-safe latency over {len(lat)} of {n} trials (1 s cuts): p50 {np.percentile(x, 50):.1f} ms, "
          f"p99 {linkcut.p99(lat):.1f} ms, max {x.max():.1f} ms, min {x.min():.1f} ms; halves' exit codes {rcs}; "
          f"fail-safe trips outside the cuts (host CPU stalls, cleared again): {hs.retrips}")
    checks = [
        (len(lat) == n and linkcut.p99(lat) <= linkcut.FAILSAFE_BUDGET_MS,
         f"fail-safe latency p99 {linkcut.p99(lat):.1f} ms <= {linkcut.FAILSAFE_BUDGET_MS:.0f} ms ({len(lat)} of {n} measured)"),
        (sum(t.live_while_latched for t in trials) == 0 and all(t.ignored_after_up > 0 for t in trials),
         f"0 resumptions without ~/clear_failsafe: {sum(t.live_while_latched > 0 for t in trials)} trials with live lines "
         f"before the clear; commands came back and were ignored in {sum(t.ignored_after_up > 0 for t in trials)} of {n}"),
        (all(t.resumed_after_clear for t in trials),
         f"live again after ~/clear_failsafe in {sum(t.resumed_after_clear for t in trials)} of {n}"),
        (gaps is not None and gaps["long_gaps"] >= n and gap["s"] >= 1.0,
         f"the station recorder reports the gaps: {gaps and gaps['long_gaps']} reception gaps >= 0.5 s on /heli/imu/data_raw "
         f"for {n} cuts (longest, any topic: {gap})"),
    ]
    for ok, text in checks:
        print(f"{'PASS' if ok else 'FAIL'} {text}")
    return all(ok for ok, _ in checks)


DECIDED = ("compensated", "synced", "refused")
OFFSET_DROPS = ("stale_stamp", "future_stamp", "stale_attitude", "clock_offset_refused")


def _verdict_at(probe, who: str) -> dict | None:
    """The first status of ``who`` with the offset decided."""
    return next((st for st in twohost.statuses(probe, who) if st["values"].get("clock_offset_state") in DECIDED), None)


def offset_verdict(probe) -> tuple[bool, str]:
    """Issue 25: the run works (estimator and controller compensated or synced, OK in their last
    windows (a late mag sample under load is a WARN of its own), the controller's commands
    flowing) or is refused at start-up with an ERROR naming the offset (the estimator refused, and
    neither node ever OK): never stuck in OK."""
    cekf, pid = twohost.statuses(probe, "cekf:"), twohost.statuses(probe, "pid:")
    ce = cekf[-1] if cekf else None
    if ce and ce["values"].get("clock_offset_state") == "refused":
        named = "clock offset" in ce["message"] and "beyond clock_offset_limit" in ce["message"]
        never_ok = not [st for st in cekf + pid if st["level"] == 0]
        commands = int(pid[-1]["values"].get("commands", 0)) if pid else 0
        return (ce["level"] == 2 and named and never_ok and commands == 0,
                f"refused: estimator ERROR naming the offset {'yes' if named else 'NO'}, never OK (estimator, controller) "
                f"{'yes' if never_ok else 'NO'}, controller commands {commands}")
    works = bool(ce and pid) and all(st[-1]["values"].get("clock_offset_state") in ("compensated", "synced")
                                     and [x for x in st[-5:] if x["level"] == 0] for st in (cekf, pid))
    commands = int(pid[-1]["values"].get("commands", 0)) if pid else 0
    dropping = len(ok_while_dropping(cekf)) + len(ok_while_dropping(pid))
    return (works and commands > 0 and dropping == 0,
            f"works: estimator and controller compensated or synced, OK in their last 5 windows {'yes' if works else 'NO'}, "
            f"OK windows that dropped inputs for their stamps {dropping}, controller commands {commands}")


def ok_while_dropping(sts: list[dict]) -> list[dict]:
    """The statuses (after the offset's decision) that are OK although their window dropped inputs for
    their stamps (OFFSET_DROPS, counted since the start): issue 25's 'never OK while dropping'."""
    dec = [st for st in sts if st["values"].get("clock_offset_state") in DECIDED]
    d = [sum(int(st["values"].get(k, 0)) for k in OFFSET_DROPS) for st in dec]
    return [st for a, b, st in zip(d, d[1:], dec[1:], strict=False) if st["level"] == 0 and b > a]


def offset_run(off: float, run_s: float, verdicts: list[tuple[float, bool, str]]) -> list[str]:
    """Table rows of one rig clock offset (``off`` s): per node its verdict and figures; the
    run's verdict (:func:`offset_verdict`) appended to ``verdicts``."""
    import time

    out = Path(tempfile.mkdtemp(prefix="bench_two_hosts_offset_"))
    th = twohost.TwoHosts(out, pick_domain_id())
    try:
        th.up()
        probe = twohost.wall_clock_split(th, out, off)
        t0 = time.monotonic()
        wait_for(lambda: _verdict_at(probe, "cekf:"), 90.0, "the estimator's verdict")
        t_dec = time.monotonic()
        with contextlib.suppress(AssertionError):  # refused: the controller gets no attitude at all
            wait_for(lambda: _verdict_at(probe, "pid:"), 10.0, "the controller's verdict")
        time.sleep(max(0.0, run_s - (time.monotonic() - t_dec)))  # the run's length, not a wait for something
        rows = []
        for who in ("cekf:", "pid:"):
            dec = [s for s in twohost.statuses(probe, who) if s["values"].get("clock_offset_state") in DECIDED]
            if not dec:
                rows.append(f"| {off:+g} s | {who[:-1]} | no input | | | | | |")
                continue
            v = dec[-1]["values"]
            drops = sum(int(v.get(k, 0)) - int(dec[0]["values"].get(k, 0)) for k in OFFSET_DROPS)
            after = f"{t_dec - t0:.1f}" if who == "cekf:" else ""
            rows.append(f"| {off:+g} s | {who[:-1]} | {v['clock_offset_state']} (level {dec[-1]['level']}) | "
                        f"{float(v['clock_offset_ms']):+.1f} | {after} | {drops} | {v.get('commands', v.get('published'))} | "
                        f"{dec[-1]['message'][:120]} |")
        verdicts.append((off, *offset_verdict(probe)))
        return rows
    finally:
        th.close()


def clock_offsets(offsets: list[float], run_s: float) -> int:
    """The ``--clock-offsets`` table (module docstring)."""
    print("| rig clock offset | node | verdict | clock_offset_ms | verdict after (s) | stamp drops after it | "
          "commands / published | message |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    verdicts: list[tuple[float, bool, str]] = []
    for off in offsets:
        for row in offset_run(off, run_s, verdicts):
            print(row, flush=True)
    for off, ok, text in verdicts:
        print(f"{'PASS' if ok else 'FAIL'} rig clock {off:+g} s: {text}")
    return 0 if len(verdicts) == len(offsets) and all(ok for _, ok, _ in verdicts) else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="scenario, s of sim time (60: the whole of fig. 4.13)")
    ap.add_argument("--realtime", action="store_true", help="the plant paced in real time (default: lockstep)")
    ap.add_argument("--split", choices=("interface", "loop", "both"), default="both")
    ap.add_argument("--failsafe", type=int, default=0, metavar="N", help="N link-cut fail-safe trials instead (hardware path)")
    ap.add_argument("--clock-offsets", default="", help="comma-separated rig clock offsets, s, instead (wall-clock path)")
    ap.add_argument("--offset-run", type=float, default=20.0, help="wall s of each offset run after the verdict")
    a = ap.parse_args()
    os.system("uptime")
    twohost.remove_stale()
    cap = TcpDump(Path(tempfile.mkdtemp(prefix="bench_two_hosts_tcpdump_")) / "host.txt")
    try:
        if a.clock_offsets:
            ok = clock_offsets([float(x) for x in a.clock_offsets.split(",")], a.offset_run) == 0
        elif a.failsafe:
            ok = failsafe(a.failsafe)
        else:
            results = [traffic(sp, a.duration, a.realtime) for sp in (("interface", "loop") if a.split == "both" else (a.split,))]
            ok = all(r[0] for r in results)
    finally:
        leaked = cap.close()
    print(f"{'PASS' if not leaked else 'FAIL'} tcpdump on the host's interfaces (-i any, '{TWO_HOST_LEAK_FILTER}') through "
          f"the whole bench: {len(leaked)} packets" + (f": {leaked[:3]}" if leaked else ""))
    ok = ok and not leaked
    os.system("uptime")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
