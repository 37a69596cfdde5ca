"""Two hosts over DDS (issue 25): an rclpy publisher in the rig's namespace, a subscriber in the
station's, joined only by a veth (tests/twohost.py: 198.18.0.0/24, SUBNET discovery, UDPv4 only,
a domain of the test); and a 1 s cut of the link."""

from __future__ import annotations

import itertools
import json
import os
import re
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import linkcut
import pytest
import twohost
from netcapture import Capture, TcpDump

from harness import Proc, executable, wait_for

pytestmark = pytest.mark.node  # starts processes (in namespaces)

PROBE = Path(__file__).parent / "procs" / "link_probe.py"
RATE_HZ = 50.0
SPLIT_S = 10.0  # sim s of the split graph's scenario


@pytest.fixture(scope="module", autouse=True)
def host_tcpdump(tmp_path_factory) -> Iterator[TcpDump]:
    """tcpdump on every interface of the host's own namespace (``-i any``) for all the tests of this
    module: packets of 198.18.0.0/24 or to the DDS discovery group (netcapture.TWO_HOST_LEAK_FILTER).
    The last test of the module asserts it saw none."""
    cap = TcpDump(tmp_path_factory.mktemp("host_tcpdump") / "host.txt")
    yield cap
    cap.close()


def _received(sub: Proc) -> list[tuple[int, int]]:
    """(sequence number, monotonic ns of reception) of every message the subscriber printed."""
    out = []
    for line in sub.log().splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "recv":
            out.append((int(parts[1]), int(parts[2])))
    return out


def _veth_tx_packets(th: twohost.TwoHosts, host: twohost.Host) -> int:
    stats = json.loads(twohost.ip("-j", "-s", "link", "show", host.veth, netns=host.netns).stdout)
    return int(stats[0]["stats64"]["tx"]["packets"])


def _pub_sub(th: twohost.TwoHosts, rig_env: dict[str, str] | None = None, station_env: dict[str, str] | None = None) -> tuple[Proc, Proc]:
    sub = th.start(th.station, "sub", [sys.executable, PROBE, "sub"], env=station_env)
    pub = th.start(th.rig, "pub", [sys.executable, PROBE, "pub", str(RATE_HZ)], env=rig_env)
    return pub, sub


def test_the_namespaces_are_closed(two_hosts):
    """Each namespace has its veth and lo, the 198.18.0.0/24 route and the multicast route, and no
    default route; the host's namespace holds neither veth end."""
    for h in two_hosts.hosts:
        links = {link["ifname"] for link in json.loads(twohost.ip("-j", "link", "show", netns=h.netns).stdout)}
        assert links == {"lo", h.veth}
        routes = twohost.ip("route", "show", "table", "all", netns=h.netns).stdout
        assert "198.18.0.0/24 dev " + h.veth in routes
        assert "224.0.0.0/4 dev " + h.veth in routes
        assert "default" not in twohost.ip("route", "show", netns=h.netns).stdout
    host_links = {link["ifname"] for link in json.loads(twohost.ip("-j", "link", "show").stdout)}
    assert not host_links & {two_hosts.rig.veth, two_hosts.station.veth}


def test_messages_cross_the_veth(two_hosts):
    """50 Hz std_msgs/String from the rig reach the station's subscriber, in order, through the
    veth (its packet counter grows; shared memory is off)."""
    tx0 = _veth_tx_packets(two_hosts, two_hosts.rig)
    pub, sub = _pub_sub(two_hosts)
    got = wait_for(lambda: len(r := _received(sub)) >= 100 and r, 30.0, "100 messages across the veth")
    seqs = [k for k, _ in got]
    assert seqs == sorted(seqs)
    assert pub.alive() and sub.alive()
    tx = _veth_tx_packets(two_hosts, two_hosts.rig) - tx0
    assert tx >= 100, f"only {tx} packets left the rig's veth for {len(got)} messages"
    span_s = (got[99][1] - got[0][1]) / 1e9
    print(f"two hosts: 100 messages in {span_s:.2f} s at {RATE_HZ:.0f} Hz; rig veth tx {tx} packets")


def test_no_packet_of_the_namespaces_reaches_the_hosts_interfaces(two_hosts):
    """While 100 messages cross the veth, a raw capture on every interface of the host's own
    namespace (lo included) sees no packet from or to 198.18.0.0/24, and none of RTPS off loopback."""
    caps = {n: Capture(n) for n in sorted(os.listdir("/sys/class/net"))}
    try:
        tx0 = _veth_tx_packets(two_hosts, two_hosts.rig)
        _, sub = _pub_sub(two_hosts)
        wait_for(lambda: len(_received(sub)) >= 100, 30.0, "100 messages across the veth")
        assert _veth_tx_packets(two_hosts, two_hosts.rig) - tx0 >= 100  # the traffic there was
    finally:
        for c in caps.values():
            c.close()
    leaked = {n: c.two_host_net for n, c in caps.items() if c.two_host_net}
    assert not leaked, f"packets of 198.18.0.0/24 on the host's interfaces: {leaked}"
    rtps = {n: c.rtps for n, c in caps.items() if n != "lo" and c.rtps}
    assert not rtps, f"RTPS off loopback: {rtps}"
    print(f"capture on {sorted(caps)}: 0 packets of 198.18.0.0/24")


def test_static_peers_cross_the_veth_without_multicast_discovery(two_hosts):
    """The other lab setting: ROS_STATIC_PEERS = the other host's address, discovery range LOCALHOST
    (no multicast): messages cross the veth all the same."""
    local = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    _, sub = _pub_sub(two_hosts, {**local, "ROS_STATIC_PEERS": two_hosts.station.addr}, {**local, "ROS_STATIC_PEERS": two_hosts.rig.addr})
    wait_for(lambda: len(_received(sub)) >= 50, 30.0, "50 messages to a static peer")


def test_localhost_discovery_alone_does_not_cross(two_hosts):
    """The rule of the rest of the suite (LOCALHOST, no peers) keeps each namespace to itself: the
    publisher runs, the subscriber receives nothing in 5 s. The SUBNET setting is what opens the veth."""
    local = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    pub, sub = _pub_sub(two_hosts, local, local)
    wait_for(lambda: "publishing" in pub.log() and "subscribed" in sub.log(), 30.0, "publisher and subscriber up")
    t_end = time.monotonic() + 5.0
    while time.monotonic() < t_end:
        assert not _received(sub), "a message crossed with LOCALHOST discovery"
        time.sleep(0.1)
    assert pub.alive() and sub.alive()


def test_a_1s_link_cut_leaves_a_gap_then_messages_again(two_hosts):
    """Rig's veth down for 1 s: the station receives nothing meanwhile (a gap in the sequence and
    in arrival time), and the flow resumes after the link comes back."""
    pub, sub = _pub_sub(two_hosts)
    wait_for(lambda: len(_received(sub)) >= 25, 30.0, "25 messages before the cut")
    t_down = time.monotonic_ns()
    two_hosts.link_down(two_hosts.rig)
    time.sleep(1.0)  # the fault's length, not a wait for something
    t_up = time.monotonic_ns()
    two_hosts.link_up(two_hosts.rig)
    after = wait_for(lambda: [m for m in _received(sub) if m[1] > t_up][25:], 20.0, "26 messages after the link returned")
    got = _received(sub)
    during = [k for k, t in got if t_down + 100_000_000 < t < t_up]  # 100 ms for the down to take effect
    assert not during, f"{len(during)} messages received while the link was down"
    before = [k for k, t in got if t < t_down]
    resumed_k = after[0][0]
    lost = resumed_k - before[-1] - 1
    assert lost >= 0.5 * RATE_HZ, f"only {lost} sequence numbers missing over a 1 s cut"
    gap_s = max(b[1] - a[1] for a, b in itertools.pairwise(got)) / 1e9
    assert gap_s >= 0.9
    assert pub.alive() and sub.alive()
    first_after_ms = (min(t for _, t in got if t > t_up) - t_up) / 1e6
    print(f"link cut 1 s: gap {gap_s:.2f} s, {lost} samples lost, first sample {first_after_ms:.0f} ms after link up")


def _ended(log: str) -> list[str]:
    """The nodes a launcher stopped (or found exited) at its end, in order."""
    return [m.group(1) for m in re.finditer(r"^\[launch_rig\] (?:stopped|had exited) (\w+):", log, re.MULTILINE)]


def _launch_half(th: twohost.TwoHosts, host: twohost.Host, out: Path, *extra: str, split: str = "interface",
                 duration: float = SPLIT_S) -> Proc:
    argv = [executable("heli_bringup", "launch_rig"), "--part", host.role, "--split", split, "--duration", str(duration),
            "--out", out, "--cpu-latency-us", "-1", *extra]
    return th.start(host, "launch_rig", argv)


def test_split_interface_flies_across_the_veth_and_its_review_passes(two_hosts, tmp_path):
    """launch_rig --part rig (the plant alone) in the rig's namespace, --part station (estimator,
    controller, recorder, review) in the station's, one domain: neither refuses the other as a second
    graph, the lockstep loop runs its scenario across the veth, and the station's review passes."""
    rig = _launch_half(two_hosts, two_hosts.rig, tmp_path / "rig")
    station = _launch_half(two_hosts, two_hosts.station, tmp_path / "station", "--check")
    wait_for(lambda: not station.alive(), 150.0, "the station half to finish", poll=0.2)
    assert station.popen.returncode == 0, station.log()[-6000:]
    assert rig.wait(60.0) == 0, rig.log()[-4000:]
    slog, rlog = station.log(), rig.log()
    assert "refused" not in slog + rlog
    assert f"ran {SPLIT_S:.2f} s of sim time" in slog and f"ran {SPLIT_S:.2f} s of sim time" in rlog
    assert "(SUBNET)" in slog and "(SUBNET)" in rlog
    assert [ln for ln in slog.splitlines() if ln.startswith("[review] PASS:")], slog[-4000:]
    assert _ended(rlog) == ["plant"], rlog  # the rig half ran the plant alone
    assert _ended(slog) == ["pid", "cekf", "recorder_station"], slog  # the station half's recorder by its own name
    assert not (tmp_path / "rig" / "bag").exists()  # and recorded nothing
    print("split interface: " + next(ln for ln in slog.splitlines() if "of sim time in" in ln))


def test_a_foreign_graph_is_still_refused(two_hosts, tmp_path):
    """A station half in the station's namespace holds the domain (its estimator, controller and
    recorder answer): a second station half on the rig's side (its own TMPDIR: no shared lock, as on
    two machines) finds them by discovery and refuses (exit 3), starting nothing."""
    first = _launch_half(two_hosts, two_hosts.station, tmp_path / "first", "--startup-timeout", "60")
    wait_for(lambda: "started pid " in first.log() or not first.alive(), 60.0, "the first station half's nodes")
    foreign = two_hosts.start(two_hosts.rig, "launch_rig_foreign",
                              [executable("heli_bringup", "launch_rig"), "--part", "station", "--duration", str(SPLIT_S),
                               "--out", tmp_path / "foreign", "--cpu-latency-us", "-1", "--discovery-window", "8"])
    assert foreign.wait(60.0) == 3, foreign.log()
    lines = [ln for ln in foreign.log().splitlines() if ln.strip()]
    assert len(lines) == 1 and "refused" in lines[0] and "running graph" in lines[0], lines
    assert not (tmp_path / "foreign" / "logs").exists()
    assert first.alive(), first.log()


def test_link_cuts_with_the_controller_on_the_station_latch_the_rig_until_clear_failsafe(two_hosts, tmp_path):
    """The hardware path split (tests/linkcut.py: firmware_emulator + the interface on the rig, the
    estimator, controller and recorder on the station): a 1 s and a 10 s cut of the veth each put
    the rig in fail-safe within 120 ms of the last command it passed on (the emulator's own command
    log), the wire stays neutral while the station's commands come back and are ignored, until
    ~/clear_failsafe; then the outputs are live again. The station's recorder names the longest
    reception gap with its length. The 20-trial figure: bench/bench_two_hosts.py --failsafe 20."""
    hs = linkcut.start(two_hosts, tmp_path / "hw")
    try:
        for cut_s in (1.0, 10.0):
            tr = linkcut.trial(hs, cut_s)
            print(f"link cut {cut_s:g} s: fail-safe {tr.latency_ms:.1f} ms after the last command, {tr.ignored_after_up} commands "
                  f"ignored while latched, {tr.live_while_latched} live lines before the clear, clear: {tr.clear_message}")
            assert tr.latency_ms is not None and tr.latency_ms <= linkcut.FAILSAFE_BUDGET_MS, tr
            assert tr.live_while_latched == 0, tr  # no resumption without ~/clear_failsafe
            assert tr.ignored_after_up > 0 and tr.resumed_after_clear, tr
    finally:
        rcs = linkcut.stop(hs)
    gap, imu = linkcut.station_gap(hs), linkcut.station_gap(hs, "/heli/imu/data_raw")
    assert rcs[0] in (0, 1) and rcs[1] in (0, 1), rcs
    assert gap is not None and gap["s"] >= 10.0, gap  # the 10 s cut, named with its length
    assert imu is not None and imu["long_gaps"] >= 2 and imu["gap_s"] >= 10.0, imu  # and each cut a gap
    print(f"station recorder: {gap}; fail-safe trips outside the cuts (host CPU stalls), cleared: {hs.retrips}")


def test_a_half_of_another_graph_name_is_refused_the_own_half_is_not(two_hosts, tmp_path):
    """A rig half of graph 'lab-a' waits for its station: a station half of graph 'lab-b' in the same
    domain finds the plant, asks the rig half's launcher (launch_rig_rig: graph 'lab-a') and refuses
    (exit 3, one line naming the other graph), starting nothing; then the station half of 'lab-a'
    starts, and the graph flies its scenario with the review passing."""
    rig = _launch_half(two_hosts, two_hosts.rig, tmp_path / "rig", "--graph", "lab-a")
    wait_for(lambda: "started plant" in rig.log() or not rig.alive(), 60.0, "the rig half's plant")
    foreign = _launch_half(two_hosts, two_hosts.station, tmp_path / "foreign", "--graph", "lab-b", "--discovery-window", "8")
    assert foreign.wait(60.0) == 3, foreign.log()
    lines = [ln for ln in foreign.log().splitlines() if ln.strip()]
    assert len(lines) == 1 and "refused" in lines[0] and "graph 'lab-a'" in lines[0] and "/heli/plant" in lines[0], lines
    assert not (tmp_path / "foreign" / "logs").exists()
    assert rig.alive(), rig.log()
    station = _launch_half(two_hosts, two_hosts.station, tmp_path / "station", "--graph", "lab-a", "--check")
    wait_for(lambda: not station.alive(), 150.0, "the station half of lab-a to finish", poll=0.2)
    assert station.popen.returncode == 0, station.log()[-6000:]
    assert rig.wait(60.0) == 0, rig.log()[-4000:]
    assert "graph lab-a" in station.log() and "graph lab-a" in rig.log()


def _review_line(log: str, check: str) -> str:
    return next((ln for ln in log.splitlines() if ln.startswith("[review] ") and check in ln), "")


def test_split_loop_a_link_cut_leaves_the_rig_flying_the_station_names_the_gap(two_hosts, tmp_path):
    """--split loop (plant, estimator, controller, recorder_rig on the rig; recorder_station, best
    effort, on the station), lockstep: a 1 s cut of the veth in the middle of the run leaves the loop
    flying: the rig half's own recording and review pass (--check, exit 0). The station's recorder
    names the gap with its length and the station's review fails its recording check for it (the
    station half runs --on-error report: its recorder's ERROR is reported, the run goes on, exit 1)."""
    duration = 120.0  # lockstep runs 6-12x real time here: 10-20 s wall, the cut lands well inside the run
    rig = _launch_half(two_hosts, two_hosts.rig, tmp_path / "rig", "--check", split="loop", duration=duration)
    station = _launch_half(two_hosts, two_hosts.station, tmp_path / "station", "--on-error", "report", split="loop",
                           duration=duration)
    # the loop has flown about 10 s of sim time when the rig's own bag holds 1.3 MB (about 127 kB per sim s);
    # launch_rig's progress lines are no condition: their values are not round, and a fast run may print none
    bag = tmp_path / "rig" / "bag" / "bag.mcap"
    wait_for(lambda: (bag.exists() and bag.stat().st_size > 1_300_000) or not (rig.alive() and station.alive()), 120.0,
             "the rig's loop to fly about 10 s of sim time")
    assert rig.alive() and station.alive(), rig.log()[-3000:] + station.log()[-3000:]
    two_hosts.link_down(two_hosts.rig)
    try:
        time.sleep(1.0)  # the fault's length, not a wait for something
    finally:
        two_hosts.link_up(two_hosts.rig)
    wait_for(lambda: not station.alive() and not rig.alive(), 180.0, "both halves to finish", poll=0.2)
    rlog, slog = rig.log(), station.log()
    assert rig.popen.returncode == 0, rlog[-6000:]
    assert [ln for ln in rlog.splitlines() if ln.startswith("[review] PASS:")], rlog[-4000:]
    assert f"ran {duration:.2f} s of sim time" in rlog
    assert _ended(rlog) == ["plant", "pid", "cekf", "recorder_rig"], rlog
    assert station.popen.returncode == 1, slog[-6000:]
    lost = _review_line(slog, "no samples lost before the bag")
    assert lost.startswith("[review] FAIL"), slog[-6000:]
    m = re.search(r"reception gap of ([0-9.]+) s on (\S+)", lost)
    assert m and float(m.group(1)) >= 0.9, lost
    assert _ended(slog) == ["recorder_station"], slog
    print(f"split loop, 1 s cut: rig {next(ln for ln in rlog.splitlines() if ln.startswith('[review] PASS:'))}; station: {lost}")


# ----------------------------------------------------------------------------- clock offset between the hosts

OFFSET_RUN_COMMANDS = 300  # the controller's commands after the decision (6 s of loop at 50 Hz)
OFFSET_RUN_WINDOWS = 3  # /diagnostics windows of each node after the decision (or the refusal)
STAMP_DROPS = ("stale_stamp", "future_stamp", "clock_offset_measuring", "clock_offset_refused")


@pytest.mark.parametrize("offset_s", [0.5, -0.5])
def test_a_rig_clock_half_a_second_off_is_measured_and_compensated(two_hosts, tmp_path, offset_s):
    """Rig computer's wall clock +-0.5 s off the station's (libfaketime on interface_node): the
    estimator and the controller measure the offset of their input stamps (clock_offset_ms in
    /diagnostics, within 150 ms below the offset: the transport latency), compensate it, report OK
    and drop nothing once decided, and the loop runs: the controller's commands reach the board."""
    probe = twohost.wall_clock_split(two_hosts, tmp_path, offset_s)
    for who in ("cekf:", "pid:"):
        wait_for(lambda w=who: [s for s in twohost.statuses(probe, w) if s["values"].get("clock_offset_state") == "compensated"],
                 60.0, f"{who}: the offset decided")
    def compensated(who: str) -> list[dict]:
        return [s for s in twohost.statuses(probe, who) if s["values"].get("clock_offset_state") == "compensated"]

    def commands() -> int:
        pid = twohost.statuses(probe, "pid:")
        return int(pid[-1]["values"].get("commands", 0)) if pid else 0

    # the loop runs for a count of commands and windows after the decision (a condition, not a wall time:
    # this VM's CPU stalls under load)
    c0, n0 = commands(), {w: len(compensated(w)) for w in ("cekf:", "pid:")}
    wait_for(lambda: commands() >= c0 + OFFSET_RUN_COMMANDS and all(len(compensated(w)) >= n + OFFSET_RUN_WINDOWS
                                                                   for w, n in n0.items()),
             60.0, f"{OFFSET_RUN_COMMANDS} commands and {OFFSET_RUN_WINDOWS} windows of each node after the decision", poll=0.2)
    for who, drops in (("cekf:", STAMP_DROPS), ("pid:", ("stale_attitude", *STAMP_DROPS))):
        comp = compensated(who)
        measured = float(comp[-1]["values"]["clock_offset_ms"]) / 1000.0
        assert offset_s - 0.15 <= measured <= offset_s + 0.01, (who, measured)
        assert f"clock offset {measured:+.3f} s compensated" in comp[-1]["message"] or comp[-1]["level"] != 0, comp[-1]
        dropped = [sum(int(s["values"].get(k, 0)) for k in drops) for s in comp]
        # never OK while dropping: an OK window drops no input for its stamp (other WARNs, e.g. a
        # mag sample late under load, are the estimator's own and not asserted away)
        ok_dropping = [(a, b) for a, b, s in zip(dropped, dropped[1:], comp[1:], strict=False) if s["level"] == 0 and b > a]
        assert not ok_dropping, (who, ok_dropping)
        assert [s for s in comp if s["level"] == 0], (who, [s["message"] for s in comp])  # it works: OK while compensating
        assert not [s for s in comp if s["level"] == 2], (who, [s["message"] for s in comp if s["level"] == 2])
        assert dropped[-3] == dropped[-1], (who, dropped)  # nothing dropped for its stamp in the last windows
        print(f"clock offset {offset_s:+.1f} s: {who} measured {measured * 1000:+.1f} ms, {comp[-1]['message']}")
    assert [s for s in twohost.statuses(probe, "interface: fail-safe") if s["values"]["state"] == "active"]  # the board took them


@pytest.mark.parametrize("offset_s", [5.0, -5.0])
def test_a_rig_clock_five_seconds_off_is_refused_naming_the_offset(two_hosts, tmp_path, offset_s):
    """Rig computer's wall clock +-5 s off: beyond clock_offset_limit (1 s) the estimator refuses
    its imu samples with an ERROR that names the offset; it is never OK, publishes nothing, so the
    controller sends nothing and the board gets no command (the interface's fail-safe)."""
    probe = twohost.wall_clock_split(two_hosts, tmp_path, offset_s)
    err = wait_for(lambda: [s for s in twohost.statuses(probe, "cekf:") if s["level"] == 2], 60.0, "the estimator's ERROR")[0]
    assert err["values"]["clock_offset_state"] == "refused", err
    measured = float(err["values"]["clock_offset_ms"]) / 1000.0
    assert offset_s - 0.15 <= measured <= offset_s + 0.01, measured
    assert f"clock offset {measured:+.3f} s" in err["message"] and "beyond clock_offset_limit 1 s" in err["message"], err
    # the nodes' next windows after the refusal (a count of their /diagnostics, not a wall time)
    n_cekf = len(twohost.statuses(probe, "cekf:"))
    wait_for(lambda: len(twohost.statuses(probe, "cekf:")) >= n_cekf + OFFSET_RUN_WINDOWS
             and len(twohost.statuses(probe, "pid:")) >= OFFSET_RUN_WINDOWS, 30.0,
             f"{OFFSET_RUN_WINDOWS} more estimator windows after the refusal and the controller's", poll=0.2)
    cekf = twohost.statuses(probe, "cekf:")
    assert not [s for s in cekf if s["level"] == 0], "the estimator was OK with its inputs refused"
    assert int(cekf[-1]["values"]["published"]) == 0 and cekf[-1]["level"] == 2, cekf[-1]
    pid = twohost.statuses(probe, "pid:")
    assert not [s for s in pid if s["level"] == 0] and int(pid[-1]["values"]["commands"]) == 0
    # the board got no command of the controller (only the interface's own neutral lines): never active
    assert not [s for s in twohost.statuses(probe, "interface: fail-safe") if s["values"]["state"] == "active"]
    print(f"clock offset {offset_s:+.0f} s: {err['message']}")



def test_no_packet_of_the_two_host_tests_left_the_namespaces(two_hosts, host_tcpdump, tmp_path):
    """Keep this test last in the module. tcpdump on the host's interfaces (-i any) has run through
    every test of this module before it (the fixture host_tcpdump) and through 100 messages across
    the veth here: no packet of 198.18.0.0/24 and none to the DDS discovery group 239.255.0.1. The
    same filter inside the rig's namespace (the control) sees this test's traffic, and the raw
    AF_PACKET capture on each host interface agrees with tcpdump (0 of 198.18.0.0/24)."""
    inside = TcpDump(tmp_path / "rig.txt", iface=two_hosts.rig.veth, netns=two_hosts.rig.netns)
    raw = {n: Capture(n) for n in sorted(os.listdir("/sys/class/net"))}
    try:
        _, sub = _pub_sub(two_hosts)
        wait_for(lambda: len(_received(sub)) >= 100, 30.0, "100 messages across the veth")
    finally:
        for c in raw.values():
            c.close()
        control = inside.close()
    assert len(control) >= 100, f"the control capture in the rig's namespace saw {len(control)} packets"
    assert [ln for ln in control if "239.255.0.1" in ln], "no discovery multicast inside the namespace: the filter is not tested"
    leaked = host_tcpdump.packets()
    assert not leaked, f"{len(leaked)} packets of the two-host tests on the host's interfaces: {leaked[:5]}"
    raw_leaked = {n: c.two_host_net for n, c in raw.items() if c.two_host_net}
    assert not raw_leaked, f"raw capture: packets of 198.18.0.0/24 on the host's interfaces: {raw_leaked}"
    print(f"tcpdump: host interfaces 0 packets over the module's tests; inside the rig's namespace {len(control)} "
          f"(of them {sum('239.255.0.1' in ln for ln in control)} to 239.255.0.1); raw capture on {sorted(raw)}: 0")
