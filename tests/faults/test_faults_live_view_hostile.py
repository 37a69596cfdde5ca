"""Issue 21 findings 1 and 2 through Foxglove: a real-time run (launch_rig --realtime --live, the
whole graph as processes, recorded and reviewed) with a hostile WebSocket client
(tests/live/client.mjs ``hostile``, @foxglove/ws-protocol) sending, while the loop runs:
use_sim_time := false to /heli/pid and /heli/cekf, an unknown name, then one setParameters of
5000 entries (refused: max_request_entries) and one of 200 000 (11 MB: the connection is closed with
1009, max_message_bytes), all ``roll.p = 51.0`` (the red team sent 50.0, the value it has).

On main a205a20 use_sim_time was accepted (the controller then stopped for good) and the
200 000 entries went to pid_node as one call, worked through on its loop thread (76 samples
unanswered, roll e_ss 11.7 deg, the run stopped).
"""

from __future__ import annotations

import contextlib
import json
import shutil
import socket
from pathlib import Path

import pytest

from harness import executable, wait_for

pytestmark = [pytest.mark.node, pytest.mark.slow]

CLIENT = Path(__file__).resolve().parents[1] / "live" / "client.mjs"
DURATION = 30.0  # sim s = wall s: the yaw step of fig. 4.13 at 10 s and its steady state, the requests within


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _events(log: str) -> dict[str, dict]:
    out = {}
    for line in log.splitlines():
        if line.startswith("{"):
            with contextlib.suppress(json.JSONDecodeError):
                e = json.loads(line)
                out[e["event"]] = e
    return out


def test_hostile_parameter_requests_through_live_view_during_a_real_time_run(procs, tmp_path):
    node = shutil.which("node")
    assert node and (CLIENT.parent / "node_modules" / "@foxglove" / "ws-protocol").is_dir(), "run scripts/setup.sh"
    port = _free_port()
    out = tmp_path / "run"
    cfg = {"url": f"ws://127.0.0.1:{port}", "big": [5000, 200_000], "big_value": 51.0, "timeout_s": 240}
    # the client at live_view's priority: a Foxglove client on its own computer, not a process that
    # takes the loop's cores on this 2-core machine (its CPU is not what this test is about); it
    # builds its messages before the run starts, then connects and waits for the loop
    cl = procs.start("client_hostile", ["nice", "-n", "10", node, CLIENT, "hostile", json.dumps(cfg)])
    wait_for(lambda: '"event":"built"' in cl.log() or not cl.alive(), 120.0, "the client's messages built", poll=0.2)
    rig = procs.start("launch_rig", [executable("heli_bringup", "launch_rig"), "--realtime", "--live", "--duration", str(DURATION),
                                     "--out", out, "--on-error", "report",
                                     "--set", f"live_view:port:={port}"])
    wait_for(lambda: not cl.alive(), 240.0, "the hostile client to finish", poll=0.2)
    ev = _events(cl.log())
    assert cl.popen.returncode == 0 and "hostile" in ev, cl.log()[-3000:]
    h = ev["hostile"]
    # finding 1: the start-up set through the protocol: refused by each node with its reason
    for name in ("/heli/pid", "/heli/cekf"):
        st = h[name]["status"]
        assert st and f"{name}.use_sim_time: rejected: use_sim_time: set at start-up only" in st, h[name]
    assert "declares no parameter 'no_such_gain'" in h["unknown"]["status"], h["unknown"]
    # finding 2: more than max_request_entries in one request is refused whole, before any node
    assert "setParameters with 5000 entries: more than max_request_entries (1000)" in h["big5000"]["status"], h["big5000"]
    big = h["big200000"]
    assert big["bytes"] > 8_000_000, big
    # over max_message_bytes (1 MiB): the shim closes the connection with 1009 before the SDK reads it
    assert big["closed"] and big["close"]["code"] == 1009 and "over max_message_bytes (1048576)" in big["close"]["reason"], big
    assert h["roll_p"]["after"] == h["roll_p"]["before"] != cfg["big_value"], h["roll_p"]  # nothing was set
    # ... and the run's review passes (a real-time loop on this VM may miss a few samples in the
    # host's CPU stalls: tests/test_heli_bringup_e2e.py; bounded, not zero)
    wait_for(lambda: not rig.alive(), 240.0, "launch_rig to finish", poll=0.5)
    res = json.loads((out / "report" / "metrics.json").read_text())
    failed = {k for k, ok in res["checks"].items() if not ok} - {"zero missed samples"}
    # (a failure names its times: compare them with when the requests went, in sim s)
    times = [r.get(k) for r in h.values() if isinstance(r, dict) for k in ("sent_sim_s", "answered_sim_s")]
    window = sorted(t for t in times if isinstance(t, float | int))
    assert window, h
    # A real-time loop on this 2-core VM can go stale for 80-100 ms in a host CPU stall without any
    # client (a205a20 and this head alike, mostly while the processes start: seen at 0.1-1.1 s). Such
    # an ERROR is not what this test is about, so it is tolerated only when every ERROR status lies
    # wholly before the first request was sent; one during or after the requests still fails.
    errs = res["integrity"]["diagnostics_errors"]
    before = bool(errs) and all(e["last_s"] < window[0] for e in errs)
    if before:
        failed -= {"no node ERROR in /diagnostics"}
        print(f"tolerated: ERRORs before the first request at {window[0]:.2f} s: {errs}")
    assert not failed, (res["failures"], f"requests sent and answered in sim {window[0]:.2f}-{window[-1]:.2f} s", rig.log()[-3000:])
    assert res["loop"]["missed_samples"] <= 0.05 * DURATION * 50, res["loop"]
    pid_log = (out / "logs" / "pid.log").read_text()
    assert "parameters changed" not in pid_log, pid_log[-2000:]
