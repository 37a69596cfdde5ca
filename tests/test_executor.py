"""heli_msgs_py.executor: the lean spin loop serves subscriptions, timers, services and
parameter services of a real node, picks up entities created while spinning, and returns
when the context shuts down or a stop is requested; executor.run stops in order on SIGINT
(also inherited as ignored) and SIGTERM, and when the launcher that started it is killed."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int64
from std_srvs.srv import Trigger

from harness import wait_for
from heli_msgs_py import executor as executor_mod
from heli_msgs_py.executor import (
    EXECUTOR_ENV,
    LeanExecutor,
    StopRequest,
    UnsupportedRclpy,
    lean_problem,
    parent_alive,
    parent_env,
    proc_start_time,
    spin,
)
from heli_msgs_py.qos import PUBLISHER_QOS

PROCS = Path(__file__).resolve().parent / "procs"


@contextlib.contextmanager
def spinning(name: str, batch_s: float = 0.0, on_batch: Callable[[], None] | None = None) -> Iterator:
    """A node in its own context spun by LeanExecutor on a thread; on exit the context is shut
    down and spin must return."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node(name, namespace="/heli", context=ctx)
    ex = LeanExecutor(node, batch_s, on_batch)
    th = threading.Thread(target=ex.spin, daemon=True)
    try:
        yield node, th.start
    finally:
        rclpy.shutdown(context=ctx)
        if th.ident is not None:
            th.join(5.0)
    assert not th.is_alive(), "spin did not return after the context shut down"
    ex.destroy()
    node.destroy_node()


def test_lean_executor_serves_a_real_node(probe):
    with spinning("lean") as (node, start):
        _serve(probe, node, start)


def _serve(probe, node, start) -> None:
    got: list[int] = []
    ticks: list[int] = []
    node.create_subscription(Int64, "lean_in", lambda m: got.append(m.data), PUBLISHER_QOS)
    node.create_timer(0.01, lambda: ticks.append(1))
    node.declare_parameter("gain", 1.0)

    def on_trigger(_req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success, res.message = True, f"{len(got)} messages"
        return res

    node.create_service(Trigger, "~/trigger", on_trigger)
    start()
    pub = probe.publisher(Int64, "lean_in")
    wait_for(lambda: pub.get_subscription_count() > 0, 20, "lean node subscription matched")
    for k in range(50):  # one at a time: keep-last 10 would drop a burst by design
        pub.publish(Int64(data=k))
        wait_for(lambda k=k: len(got) == k + 1, 10, f"message {k} through the lean loop")
    assert got == list(range(50))
    wait_for(lambda: len(ticks) >= 5, 10, "timer callbacks")
    res = probe.call(Trigger, "/heli/lean/trigger", Trigger.Request())
    assert res.success and res.message == "50 messages"
    ok = probe.set_parameters("/heli/lean", {"gain": 2.5})
    assert ok[0].successful and node.get_parameter("gain").value == 2.5
    # an entity created while spinning is served too (the wait set is rebuilt)
    late: list[int] = []
    node.create_subscription(Int64, "lean_late", lambda m: late.append(m.data), PUBLISHER_QOS)
    pub2 = probe.publisher(Int64, "lean_late")
    wait_for(lambda: pub2.get_subscription_count() > 0, 20, "late subscription matched")
    pub2.publish(Int64(data=7))
    wait_for(lambda: late == [7], 10, "message on the subscription created while spinning")


def test_batching_drains_every_queued_message_once_per_wake(probe):
    """spin_batch_s: a burst is taken in few wakes, nothing lost or reordered (the recorder's mode)."""
    got: list[int] = []
    batches: list[int] = []

    def on_batch() -> None:
        if got and sum(batches) < len(got):
            batches.append(len(got) - sum(batches))

    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    with spinning("lean_batch", batch_s=0.2, on_batch=on_batch) as (node, start):
        node.create_subscription(Int64, "lean_batch_in", lambda m: got.append(m.data), deep)
        start()
        pub = probe.publisher(Int64, "lean_batch_in", qos=deep)
        wait_for(lambda: pub.get_subscription_count() > 0, 20, "batching node subscription matched")
        for k in range(300):
            pub.publish(Int64(data=k))
        wait_for(lambda: len(got) == 300, 20, "all 300 messages through the batching loop")
        assert got == list(range(300))
        # one wake per 0.2 s batch: 300 messages published in well under a second arrive in a
        # handful of batches, not 300 wakes
        assert len(batches) <= 10, batches


def test_a_subscription_destroyed_by_a_timer_of_the_same_wake_is_skipped(probe):
    """A timer callback that destroys a subscription which is ready in the same wake (live_view
    drops a topic no client watches from its discovery timer): the wake skips it instead of
    taking from the destroyed handle (main 0027684: RCLError 'subscription pointer is invalid',
    live_view died in a fresh-clone CI run), and the loop goes on serving the rest."""
    got: list[int] = []
    kept: list[int] = []
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("lean_gone", namespace="/heli", context=ctx)
    try:
        doomed = node.create_subscription(Int64, "lean_gone_in", lambda m: got.append(m.data), PUBLISHER_QOS)
        node.create_subscription(Int64, "lean_kept_in", lambda m: kept.append(m.data), PUBLISHER_QOS)
        ex = LeanExecutor(node)
        ex.spin_once(0)  # the wait set built with both subscriptions
        pub = probe.publisher(Int64, "lean_gone_in")
        pub_kept = probe.publisher(Int64, "lean_kept_in")
        wait_for(lambda: pub.get_subscription_count() > 0 and pub_kept.get_subscription_count() > 0, 20, "subscriptions matched")
        pub.publish(Int64(data=1))
        assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10)), "the message never reached the subscription"
        timer = node.create_timer(0.001, lambda: node.destroy_subscription(doomed))
        wait_for(lambda: timer.time_until_next_call() <= 0, 10, "the timer due", poll=0.001)
        # the timer's creation changed the entities: this wake rebuilds with the timer, both ready
        ex.spin_once(1_000_000_000)
        assert doomed not in node.subscriptions and got == [], got
        timer.cancel()
        pub_kept.publish(Int64(data=7))
        wait_for(lambda: (ex.spin_once(10_000_000), kept)[1] == [7], 10, "the other subscription still served")
        ex.destroy()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_stop_request_returns_spin_between_callbacks(probe):
    """StopRequest (what SIGINT/SIGTERM set in executor.run) ends spin from another thread
    while the context stays valid (the node's finalize still publishes)."""
    stop = StopRequest()
    got: list[int] = []
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("lean_stop", namespace="/heli", context=ctx)
    try:
        node.create_subscription(Int64, "lean_stop_in", lambda m: got.append(m.data), PUBLISHER_QOS)
        ex = LeanExecutor(node, stop=stop)
        th = threading.Thread(target=ex.spin, daemon=True)
        th.start()
        pub = probe.publisher(Int64, "lean_stop_in")
        wait_for(lambda: pub.get_subscription_count() > 0, 20, "subscription matched")
        pub.publish(Int64(data=1))
        wait_for(lambda: got == [1], 10, "a message before the stop")
        stop.request("test")
        th.join(10.0)
        assert not th.is_alive(), "spin did not return after the stop request"
        assert ctx.ok() and stop.reason == "test"
        ex.destroy()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_parent_alive_checks_pid_and_start_time():
    me = os.getpid()
    assert parent_alive(me) and parent_alive(me, proc_start_time(me))
    assert not parent_alive(me, str(int(proc_start_time(me)) + 1))  # same pid, another process
    assert parent_env(me) == {"HELI_PARENT_PID": str(me), "HELI_PARENT_START": proc_start_time(me)}


def _start_counter(procs, probe, *args: str, env: dict[str, str] | None = None):
    counts = probe.collect(Int64, "exec_count")
    p = procs.python("executor_node", PROCS / "executor_node.py", *args, env=env)
    wait_for(lambda: len(counts) >= 50, 30, "the node's counter flowing")
    return p, counts


@pytest.mark.node
@pytest.mark.parametrize(("sig", "ignore"), [(signal.SIGINT, False), (signal.SIGINT, True), (signal.SIGTERM, True)],
                         ids=["sigint", "sigint-inherited-ignored", "sigterm"])
def test_run_stops_in_order_on_signal(procs, probe, sig, ignore):
    """SIGINT (also when inherited as ignored) and SIGTERM while callbacks publish at 1 kHz:
    exit 0, no traceback, finalize ran and could still publish."""
    p, counts = _start_counter(procs, probe, *(["--ignore-sigint"] if ignore else []))
    p.signal(sig)
    assert p.wait(20.0) == 0, p.log()
    log = p.log()
    assert "Traceback" not in log, log
    assert "finalized after" in log and signal.Signals(sig).name in log, log
    wait_for(lambda: -1 in [m.data for m in list(counts)[-20:]], 10, "finalize's last word (-1) on a live context")


@pytest.mark.node
def test_run_stops_when_the_parent_is_killed(procs, probe):
    """HELI_PARENT_PID (what launch_rig sets): SIGKILL of that process -> orderly stop, exit 0."""
    parent = procs.start("parent", ["sleep", "600"])
    p, _ = _start_counter(procs, probe, env=parent_env(parent.popen.pid))
    os.kill(parent.popen.pid, signal.SIGKILL)
    parent.wait(10.0)
    assert p.wait(20.0) == 0, p.log()
    log = p.log()
    assert f"parent process {parent.popen.pid} is gone" in log and "finalized after" in log and "Traceback" not in log, log


def _affine_node(ctx: rclpy.Context, name: str):
    """A node with what our nodes use: a subscription answering on a topic (out = gain * in + 1,
    gain a live parameter), a timer, a service; returns (node, ticks, the answering publisher)."""
    node = rclpy.create_node(name, namespace="/heli", context=ctx)
    node.declare_parameter("gain", 3)
    pub = node.create_publisher(Int64, f"{name}_out", PUBLISHER_QOS)
    seen: list[int] = []
    ticks: list[int] = []

    def on_msg(m: Int64) -> None:
        seen.append(m.data)
        pub.publish(Int64(data=node.get_parameter("gain").value * m.data + 1))

    def on_trigger(_req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success, res.message = True, f"{len(seen)} seen, sum {sum(seen)}"
        return res

    node.create_subscription(Int64, f"{name}_in", on_msg, PUBLISHER_QOS)
    node.create_timer(0.01, lambda: ticks.append(1))
    node.create_service(Trigger, "~/trigger", on_trigger)
    return node, ticks, pub


def _run_under(kind: str, probe, monkeypatch) -> tuple[list[int], str, int]:
    """One node spun by executor.spin with HELI_EXECUTOR=kind: (answers, service reply, timer ticks > 0)."""
    monkeypatch.setenv(EXECUTOR_ENV, kind)
    name = f"ab_{kind}"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node, ticks, answer_pub = _affine_node(ctx, name)
    stop = StopRequest()
    th = threading.Thread(target=spin, args=(node, stop), daemon=True)
    th.start()
    try:
        out = probe.collect(Int64, f"{name}_out")
        pub = probe.publisher(Int64, f"{name}_in")
        # both directions matched at the writer's side: an answer published before the node's writer
        # matched the probe's reader is lost (volatile), and the test would wait for it in vain
        wait_for(lambda: pub.get_subscription_count() > 0 and answer_pub.get_subscription_count() > 0, 20, f"{kind}: matched")
        for k in range(40):
            if k == 20:  # the parameter acts live under either executor
                assert probe.set_parameters(f"/heli/{name}", {"gain": 5})[0].successful
            pub.publish(Int64(data=k))
            wait_for(lambda k=k: len(out) == k + 1, 10, f"{kind}: answer {k}")
        res = probe.call(Trigger, f"/heli/{name}/trigger", Trigger.Request())
        wait_for(lambda: len(ticks) >= 3, 10, f"{kind}: timer callbacks")
        with probe.lock:
            answers = [m.data for m in out]
        return answers, res.message, len(ticks) > 0
    finally:
        stop.request("test")
        th.join(10.0)
        assert not th.is_alive(), f"{kind}: spin did not return after the stop request"
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_one_node_gives_the_same_results_under_both_executors(probe, monkeypatch):
    """The A/B pair of bench/bench_executor.py: LeanExecutor and rclpy's SingleThreadedExecutor
    (HELI_EXECUTOR=rclpy, also the fallback of the version guard) serve one node alike."""
    lean = _run_under("lean", probe, monkeypatch)
    stock = _run_under("rclpy", probe, monkeypatch)
    expected = [3 * k + 1 for k in range(20)] + [5 * k + 1 for k in range(20, 40)]
    assert lean == stock == (expected, f"40 seen, sum {sum(range(40))}", True)


def test_version_guard_refuses_or_falls_back(monkeypatch, capsys):
    """LeanExecutor on an rclpy it was not written for: a clear error; spin: rclpy's executor
    with one warning."""
    assert lean_problem() == ""  # the pinned rclpy is a supported one
    assert "not one LeanExecutor was written for" in lean_problem("8.0.2")
    monkeypatch.setattr(executor_mod, "rclpy_version", lambda: "99.0.0")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("guard", namespace="/heli", context=ctx)
    try:
        with pytest.raises(UnsupportedRclpy, match=r"rclpy 99\.0\.0"):
            LeanExecutor(node)
        stop = StopRequest()
        ticks: list[int] = []
        node.create_timer(0.01, lambda: ticks.append(1))
        th = threading.Thread(target=spin, args=(node, stop), daemon=True)
        th.start()
        wait_for(lambda: len(ticks) >= 3, 10, "timer served by the fallback executor")
        stop.request("test")
        th.join(10.0)
        assert not th.is_alive()
        assert "rclpy 99.0.0" in capsys.readouterr().err
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
