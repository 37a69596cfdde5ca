"""live_view with a real Foxglove client (Node.js, @foxglove/ws-protocol's FoxgloveClient, in
tests/live) beside the real graph: plant_node (real time), cekf_node, pid_node, live_view,
started as launch_rig --realtime --live would (launcher.graph), without the recorder.

What the client decodes (CDR with the advertised ros2msg schemas, the scene's JSON) is compared
with what an rclpy subscriber in this process sees; parameters and services go through the
protocol to the nodes' real services, and back.
"""

from __future__ import annotations

import contextlib
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import QuaternionStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from harness import Proc, Procs, RosProbe, wait_for
from heli_bringup import launcher
from heli_bringup import live_view_channels as C
from heli_bringup.graph import CONTRACT_TYPES
from heli_msgs_py import diagnostics as diag
from heli_msgs_py import topics as T
from heli_msgs_py.channels import AXES
from heli_msgs_py.quaternion import rotate, to_euler_zyx
from heli_msgs_py.timeutil import stamp_to_ns

pytestmark = pytest.mark.node

CLIENT = Path(__file__).parent / "live" / "client.mjs"
DEEP = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=5000)
PID = f"{T.NAMESPACE}/{T.CONTROLLER_NODE}"


def _graph(procs: Procs, probe: RosProbe) -> tuple[str, dict[str, Proc]]:
    """cekf, pid, live_view (port 0), then the real-time plant; returns (ws url, processes)."""
    a = launcher.parse(["--realtime", "--live", "--duration", "3600"])
    nodes, plant = launcher.graph(a, Path("unused-bag"))
    specs = {n.name: n for n in nodes if n.name != T.RECORDER_NODE}
    specs[T.LIVE_VIEW_NODE].params["port"] = "0"
    plant.params["start_subscribers"] = "1"  # cekf (no recorder here)
    started = {name: procs.start(name, spec.argv()) for name, spec in specs.items()}
    live = started[T.LIVE_VIEW_NODE]
    m = wait_for(lambda: re.search(r"serving (ws://127\.0\.0\.1:\d+)", live.log()), 60.0, "live_view serving")
    wait_for(lambda: probe.node.count_subscribers(T.absolute(T.IMU_RAW)) >= 1, 60.0, "cekf subscribed")
    wait_for(lambda: probe.node.count_subscribers(T.absolute(T.ATTITUDE)) >= 1, 60.0, "pid subscribed")
    started[T.PLANT_NODE] = procs.start(T.PLANT_NODE, plant.argv())
    return m.group(1), started


def _client(procs: Procs, mode: str, cfg: dict) -> Proc:
    node = shutil.which("node")
    assert node, "node (Node.js 20) not found"
    assert (CLIENT.parent / "node_modules" / "@foxglove" / "ws-protocol").is_dir(), "run scripts/setup.sh (npm ci in tests/live)"
    return procs.start(f"client_{mode}", [node, CLIENT, mode, json.dumps(cfg)])


def _events(p: Proc) -> list[dict]:
    out = []
    for line in p.log().splitlines():
        if line.startswith("{"):
            with contextlib.suppress(json.JSONDecodeError):  # a line cut by a flush
                out.append(json.loads(line))
    return out


def _wait_event(p: Proc, name: str, timeout: float) -> dict:
    def find():
        ev = _events(p)
        failed = [e for e in ev if e["event"] == "fail"]
        assert not failed, f"client failed: {failed[0]['reason']}\n{p.log()[-3000:]}"
        assert p.alive() or any(e["event"] == name for e in ev), f"client exited without {name}:\n{p.log()[-3000:]}"
        return next((e for e in ev if e["event"] == name), None)

    return wait_for(find, timeout, f"client event {name}", poll=0.05)


def _attitudes(probe: RosProbe, got: list) -> dict[int, np.ndarray]:
    """stamp ns -> wxyz of every attitude rclpy received so far."""
    with probe.lock:
        msgs = list(got)
    return {stamp_to_ns(m.header.stamp): np.array([m.quaternion.w, m.quaternion.x, m.quaternion.y, m.quaternion.z]) for m in msgs}


def _live_view_status(msgs: list) -> dict[str, str] | None:
    for arr in reversed(list(msgs)):
        for st in arr.status:
            if st.name == "heli rig live_view":
                return diag.values_of(st)
    return None


def test_every_numeric_parameter_has_a_finite_range():
    from heli_bringup.live_view_node import SPECS
    from heli_msgs_py import params as P

    assert P.missing_ranges(SPECS) == []
    assert next(p for p in SPECS if p.name == "host").default == "127.0.0.1"  # loopback unless told otherwise


def test_foxglove_client_sees_the_graph_sets_parameters_and_calls_services(procs, probe):
    attitude = probe.collect(QuaternionStamped, T.ATTITUDE, DEEP)
    url, ps = _graph(procs, probe)
    roll_p0 = probe.get_parameters(PID, ["roll.p"], timeout=30.0)["roll.p"]
    cfg = {"url": url, "topics": [t for t in CONTRACT_TYPES if C.bridged(t)] + list(C.DERIVED_TOPICS),
           "n_attitude": 40, "n_tf": 10, "roll_p_new": roll_p0 + 7.5, "roll_p_bad": -5.0, "roll_p_external": roll_p0 + 2.25,
           "timeout_s": 150}
    cl = _client(procs, "main", cfg)

    server = _wait_event(cl, "server", 60.0)
    assert {"parameters", "services", "time"} <= set(server["capabilities"]) and server["encodings"] == ["cdr"]
    chans = {c["topic"]: c for c in _wait_event(cl, "channels", 30.0)["channels"]}
    for topic, msgtype in CONTRACT_TYPES.items():
        if not C.bridged(topic):
            assert topic not in chans  # /clock: served as the server time
            continue
        c = chans[topic]
        assert (c["encoding"], c["schemaEncoding"], c["schemaName"]) == ("cdr", "ros2msg", msgtype), c
        assert c["schema"] == C.ros2msg_schema(msgtype)  # the full definition, as the recorder stores it
    assert chans[C.TF_TOPIC]["schemaName"] == "foxglove.FrameTransforms" and chans[C.TF_TOPIC]["encoding"] == "json"
    assert chans[C.SCENE_TOPIC]["schemaName"] == "foxglove.SceneUpdate"

    # data: every attitude the client decoded is one rclpy got, with the same quaternion
    _wait_event(cl, "scene", 90.0)
    ev = _events(cl)
    seen = [e for e in ev if e["event"] == "attitude"]
    assert len(seen) >= cfg["n_attitude"]
    stamps = [int(e["stamp"]) for e in seen]
    wait_for(lambda: set(stamps) <= set(_attitudes(probe, attitude)), 10.0, "rclpy to have the client's attitude stamps")
    ref = _attitudes(probe, attitude)
    for e, ns in zip(seen, stamps, strict=True):
        x, y, z, w = e["q"]
        assert np.array_equal(np.array([w, x, y, z]), ref[ns]), (ns, e["q"], ref[ns])
        # log time = the graph's (sim) clock at reception: near the sample's own stamp
        assert abs(int(e["log_time"]) - ns) < 0.5e9, (e["log_time"], ns)
    assert stamps == sorted(stamps)
    # the scene: the body's x axis from the served transforms = R(q) x of the attitude of that stamp
    tfs = [e for e in ev if e["event"] == "tf"]
    assert len(tfs) >= cfg["n_tf"]
    checked = 0
    for e in tfs:
        q = ref.get(int(e["stamp"]))
        if q is None:
            continue
        np.testing.assert_allclose(e["body_x"], rotate(q, [1.0, 0.0, 0.0]), atol=1e-9)
        assert {"gimbal_yaw", "gimbal_pitch", "heli_body"} <= set(e["frames"])
        checked += 1
    assert "heli_truth" in tfs[-1]["frames"]  # the ground truth ghost, once the plant's truth came
    assert checked >= cfg["n_tf"] // 2, f"only {checked} transforms matched an attitude stamp"
    # the angle plots' channel: the estimate in degrees of the attitude of that stamp, with truth and reference
    rpys = [e for e in ev if e["event"] == "rpy" and int(e["stamp"]) in ref]
    assert len(rpys) >= cfg["n_tf"] // 2
    for e in rpys:
        deg = np.degrees(to_euler_zyx(ref[int(e["stamp"])]))
        np.testing.assert_allclose([e["estimate"][a] for a in AXES], deg, atol=1e-9)
    assert rpys[-1]["truth"] is not None and rpys[-1]["reference"] is not None
    ents = {x["id"]: x["frame_id"] for x in next(e for e in ev if e["event"] == "scene")["entities"]}
    assert ents["helicopter"] == "heli_body" and ents["ground_truth_ghost"] == "heli_truth"

    # parameters through the protocol = the running pid_node's own
    assert _wait_event(cl, "param_get", 30.0)["value"] == roll_p0
    assert _wait_event(cl, "param_set", 30.0)["value"] == cfg["roll_p_new"]
    assert probe.get_parameters(PID, ["roll.p"])["roll.p"] == cfg["roll_p_new"]
    rej = _wait_event(cl, "param_rejected", 30.0)
    assert rej["value"] == cfg["roll_p_new"]  # unchanged
    direct = probe.set_parameters(PID, {"roll.p": cfg["roll_p_bad"]})[0]  # the node's own answer to the same value
    assert not direct.successful and direct.reason and direct.reason in rej["status"], (direct.reason, rej["status"])
    assert probe.get_parameters(PID, ["roll.p"])["roll.p"] == cfg["roll_p_new"]
    _wait_event(cl, "await_external", 30.0)
    assert probe.set_parameters(PID, {"roll.p": cfg["roll_p_external"]})[0].successful
    _wait_event(cl, "external_update", 40.0)

    # services: ~/reset of pid_node through the protocol gives the node's own answer
    svc = _wait_event(cl, "service", 40.0)
    direct = probe.call(Trigger, f"{PID}/reset", Trigger.Request())
    assert svc["type"] == "std_srvs/srv/Trigger" and svc["success"] is True and svc["message"] == direct.message
    assert {f"{PID}/reset", f"{T.NAMESPACE}/{T.PLANT_NODE}/reset"} <= set(svc["services"])
    _wait_event(cl, "done", 30.0)
    wait_for(lambda: not cl.alive(), 20.0, "client exit")
    assert cl.popen.returncode == 0, cl.log()[-3000:]
    assert all(p.alive() for p in ps.values()), {n: p.popen.poll() for n, p in ps.items()}


def test_bad_clients_do_not_affect_the_graph_or_the_bridge(procs, probe):
    attitude = probe.collect(QuaternionStamped, T.ATTITUDE, DEEP)
    diags = probe.collect(diag.DiagnosticArray, T.DIAGNOSTICS, DEEP)
    url, ps = _graph(procs, probe)
    wait_for(lambda: len(attitude) >= 10, 60.0, "the loop running")
    flood = 3000
    cl = _client(procs, "bad", {"url": url, "flood": flood, "param_flood": 100, "timeout_s": 120})
    good = _wait_event(cl, "good_client", 120.0)
    _wait_event(cl, "done", 20.0)
    assert good["new_attitudes"] >= 25 and not good["closed"]
    assert good["roll_p"] == probe.get_parameters(PID, ["roll.p"])["roll.p"]  # parameters still served
    ev = {e["event"]: e for e in _events(cl)}
    assert ev["bad_requests"]["statuses"] >= 3, ev["bad_requests"]  # the server told the bad client what was wrong
    # the flood: answered, or its client dropped once its queue was full (the SDK's guard)
    assert ev["flood"]["dropped"] or ev["flood"]["invalid_statuses"] >= flood, ev["flood"]
    # parameter requests beyond the bridge's rate are answered empty, not passed to pid_node
    pf = ev["param_flood"]
    assert pf["answered"] == pf["sent"] and 0 < pf["with_value"] < pf["sent"], pf
    # the graph kept running: the loop's attitude still flows and every node is alive
    n0 = len(attitude)
    wait_for(lambda: len(attitude) >= n0 + 50, 30.0, "50 more attitudes after the bad clients")
    assert all(p.alive() for p in ps.values()), {n: p.popen.poll() for n, p in ps.items()}
    # ... and the bridge counted them in /diagnostics
    def counted():
        with probe.lock:
            v = _live_view_status(diags)
        need = {"event client_malformed_message": 6, "event client_unknown_channel": 1,
                "event rpc_rate_limited": pf["sent"] - pf["with_value"]}
        return v if v and all(int(v.get(k, "0")) >= n for k, n in need.items()) else None

    v = wait_for(counted, 20.0, "live_view diagnostics counting the bad clients")
    print("\nlive_view diagnostics after the bad clients:\n" + "\n".join(f"  {k}: {x}" for k, x in v.items() if k.startswith("event")))


@pytest.mark.parametrize("offer", [["foxglove.sdk.v1"], ["foxglove.websocket.v1"], ["foxglove.websocket.v1", "foxglove.sdk.v1"]],
                         ids=["sdk.v1", "websocket.v1", "both"])
def test_each_subprotocol_name_is_served_and_an_oversized_message_closes_the_client(procs, probe, offer):
    """Issue 21 item 9: a client offering only foxglove.websocket.v1 (Lichtblick before its sdk.v1
    support; a205a20: HTTP 400) gets the protocol under that name, through the handshake shim;
    item 2: a message over max_message_bytes closes that client with 1009, a new one is served."""
    procs.node("heli_controller", "pid_node", "-r", "__ns:=/heli")
    live = procs.node("heli_bringup", "live_view", "-r", "__ns:=/heli", "-p", "port:=0", "-p", "max_message_bytes:=65536")
    url = wait_for(lambda: re.search(r"serving (ws://127\.0\.0\.1:\d+)", live.log()), 60.0, "live_view serving").group(1)
    cfg = {"url": url, "offers": [offer], "oversize": 100_000, "timeout_s": 90}
    cl = _client(procs, "subprotocols", cfg)
    got = _wait_event(cl, "subprotocols", 90.0)
    wait_for(lambda: not cl.alive(), 20.0, "client exit")
    assert cl.popen.returncode == 0, cl.log()[-3000:]
    served = got[",".join(offer)]
    # the name it asked for (sdk.v1 when both are offered, as the SDK chooses), the graph behind it
    assert served["protocol"] == ("foxglove.sdk.v1" if "foxglove.sdk.v1" in offer else offer[0]), served
    assert served["server"] == "heli rig live_view" and served["channels"] > 10
    assert served["roll_p"] == probe.get_parameters(PID, ["roll.p"])["roll.p"]
    big = got["oversize"]
    assert big["code"] == 1009 and "over max_message_bytes (65536)" in big["reason"], big
    assert got["after"]["server"] == "heli rig live_view"  # the server goes on serving
