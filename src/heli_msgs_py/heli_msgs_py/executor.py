"""A lean single-threaded spin loop for one rclpy node (the heli rig nodes' ``spin``).

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set in Python and wraps every
callback in a Task coroutine on each iteration; with a dozen entities per node that is
a few hundred microseconds per message, which dominates a lockstep loop of three hops
per 20 ms sample. :func:`spin` keeps one wait set, rebuilds it only when the node's
entities change, and calls the callbacks directly. Same semantics for what our nodes
use: subscriptions (incl. raw and with message info), timers, services (parameter
services, ~/reset, ...), guard conditions and waitables (QoS event handlers); service
clients are not supported (a node that has them falls back to rclpy's executor).

Stop contract: :func:`spin` returns between callbacks once its :class:`StopRequest` is
requested (the request wakes the wait through a guard condition) or the context shuts down.
A node process's life around the loop -- SIGINT/SIGTERM handlers, the parent watch,
``run()`` with its finalize / flush / destroy / shutdown order -- is heli_msgs_py.node_process
(``executor.run`` and the other names it had here still work).

Version guard: the loop uses rclpy internals (``_rclpy.WaitSet``, ``take_message``,
``call_timer``, ``Subscription.CallbackType``, the waitable API) as they are in rclpy
:data:`SUPPORTED_RCLPY` (Jazzy). With another rclpy (or one missing these), :class:`LeanExecutor`
raises :class:`UnsupportedRclpy` and :func:`spin` falls back to rclpy's
``SingleThreadedExecutor`` with one warning on stderr. ``HELI_EXECUTOR=rclpy`` forces that
fallback (A/B runs: bench/bench_executor.py, tests/test_executor.py).

Batching (for nodes that take many messages and answer none, e.g. the recorder): a node
with an attribute ``spin_batch_s > 0`` has every ready subscription drained at each wake,
then its ``on_spin_batch()`` (if any) called, then the loop sleeps out the rest of
``spin_batch_s`` so the next wake finds several messages waiting: one wake-up per batch
instead of one per message. Messages wait at most ``spin_batch_s`` (plus the wait itself)
in the subscription's history, so its depth must hold that many.
"""

from __future__ import annotations

import contextlib
import inspect
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription

SUPPORTED_RCLPY = ("7.1",)  # rclpy major.minor the lean loop was written and tested against (ROS 2 Jazzy)
EXECUTOR_ENV = "HELI_EXECUTOR"  # 'lean' (default) or 'rclpy' (rclpy's SingleThreadedExecutor)
_POLL_NS = 200_000_000  # re-check context.ok() and the stop request at least every 0.2 s
WAITABLE_EVERY = 16  # waits between looks at the QoS event handlers
# what rclpy raises when an entity or its context went away under a call (shutdown boundary)
SHUTDOWN_ERRORS: tuple[type[BaseException], ...] = (_rclpy.RCLError, InvalidHandle, ExternalShutdownException)


class UnsupportedRclpy(RuntimeError):
    """The installed rclpy is not one the lean loop was written for."""


def rclpy_version() -> str:
    """Version of the installed rclpy ('' if unknown): the pip distribution, else the ROS
    package.xml next to the rclpy of an apt install (/opt/ros/<distro>/share/rclpy)."""
    from importlib import metadata

    for dist in ("rclpy", "ros-jazzy-rclpy"):
        with contextlib.suppress(metadata.PackageNotFoundError):
            return metadata.version(dist)
    import re

    for parent in Path(rclpy.__file__).resolve().parents:
        xml = parent / "share" / "rclpy" / "package.xml"
        if xml.is_file():
            m = re.search(r"<version>([^<]+)</version>", xml.read_text())
            return m.group(1).strip() if m else ""
    return ""


def lean_problem(version: str | None = None) -> str:
    """Why the lean loop must not run on this rclpy ('' = it may): an rclpy version outside
    :data:`SUPPORTED_RCLPY`, or an internal it uses that is missing."""
    v = rclpy_version() if version is None else version
    if ".".join(v.split(".")[:2]) not in SUPPORTED_RCLPY:
        return f"rclpy {v or '(version unknown)'} is not one LeanExecutor was written for ({', '.join(SUPPORTED_RCLPY)}.x)"
    missing = [n for n, ok in (("_rclpy.WaitSet", hasattr(_rclpy, "WaitSet")),
                               ("Subscription.CallbackType", hasattr(Subscription, "CallbackType")))
               if not ok]
    return f"rclpy {v} lacks {missing}" if missing else ""


_WARNED: set[str] = set()


def _warn_once(msg: str) -> None:
    if msg not in _WARNED:
        _WARNED.add(msg)
        print(f"[{program_name()}] warning: {msg}", file=sys.stderr, flush=True)


class StopRequest:
    """An orderly stop asked for (signal, parent gone): the reason, and the wake-ups of the
    spin loops waiting on it. Safe to set from signal handlers and other threads."""

    def __init__(self) -> None:
        self.reason = ""
        self._lock = threading.RLock()  # re-entrant: a signal handler may run inside a holder
        self._wakes: list[Callable[[], None]] = []

    def __bool__(self) -> bool:
        return bool(self.reason)

    def request(self, reason: str) -> None:
        """Ask every attached loop to stop (the first reason is kept)."""
        with self._lock:
            self.reason = self.reason or reason
            for wake in self._wakes:
                with contextlib.suppress(*SHUTDOWN_ERRORS):
                    wake()

    def attach(self, wake: Callable[[], None]) -> None:
        """Call ``wake`` (e.g. a guard condition's trigger) on a request, at once if one is pending."""
        with self._lock:
            self._wakes.append(wake)
            if self.reason:
                wake()

    def detach(self, wake: Callable[[], None]) -> None:
        """Stop calling ``wake`` (before destroying what it wakes)."""
        with self._lock, contextlib.suppress(ValueError):
            self._wakes.remove(wake)


STOP = StopRequest()  # this process's stop request (set by the handlers of install_stop_handlers)


_ENTITY_ATTRS = ("_subscriptions", "_timers", "_services", "_guards", "_Node__waitables")  # rclpy Node's lists (Jazzy)


def _entity_lists(node: Node) -> tuple[list, ...] | None:
    """The node's subscription, timer, service, guard and waitable lists (the objects its
    properties iterate), or None where this rclpy keeps them otherwise."""
    try:
        lists = tuple(getattr(node, a) for a in _ENTITY_ATTRS)
    except AttributeError:
        return None
    return lists if all(isinstance(x, list) for x in lists) else None


def _alive(entity: object, entities: Iterable[object]) -> bool:
    """Is ``entity`` still one of the node's ``entities`` (by identity)?"""
    return any(x is entity for x in entities)


class LeanExecutor:
    """Spin one node with a cached wait set (see the module docstring)."""

    def __init__(self, node: Node, batch_s: float = 0.0, on_batch: Callable[[], None] | None = None,
                 stop: StopRequest | None = None) -> None:
        """``batch_s`` > 0: drain subscriptions and coalesce wake-ups (module docstring);
        ``on_batch`` runs after the callbacks of each wake; ``stop``: :meth:`spin` also returns
        when it is requested (else only when the context shuts down). Raises
        :class:`UnsupportedRclpy` on an rclpy it was not written for (:func:`lean_problem`)."""
        why = lean_problem()
        if why:
            raise UnsupportedRclpy(why + "; use rclpy's SingleThreadedExecutor (heli_msgs_py.executor.spin falls back to it)")
        self.node = node
        self.batch_ns = max(int(batch_s * 1e9), 0)
        self.on_batch = on_batch
        self.context = node.context
        self.stop = stop if stop is not None else StopRequest()
        self._wake = GuardCondition(None, None, self.context)  # triggered by the stop request
        self.stop.attach(self._wake.trigger)
        self._lists = _entity_lists(node)  # the same list objects for the node's life (entities added/removed in place)
        self._seen: tuple[list, ...] = ()  # copies of the entity lists the wait set was built from
        self._ws = None
        self._waitables: list = []
        self._sub_items: list = []
        self._timer_items: list = []
        self._service_items: list = []
        self._guard_items: list = []
        self._n = 0

    def _entities(self) -> tuple[list, ...]:
        """The node's entities now: subscriptions, timers, services, guards, waitables."""
        if self._lists is not None:
            return self._lists
        n = self.node
        return (list(n.subscriptions), list(n.timers), list(n.services), list(n.guards), list(n.waitables))

    def _rebuild(self) -> None:
        n = self.node
        subs, timers, services, guards = list(n.subscriptions), list(n.timers), list(n.services), list(n.guards)
        self._waitables = list(n.waitables)
        n_events = 0
        n_subs, n_guards, n_timers, n_clients, n_services = len(subs), len(guards) + 1, len(timers), 0, len(services)
        for w in self._waitables:
            c = w.get_num_entities()
            n_subs += c.num_subscriptions
            n_guards += c.num_guard_conditions
            n_timers += c.num_timers
            n_clients += c.num_clients
            n_services += c.num_services
            n_events += c.num_events
        self._ws = _rclpy.WaitSet(n_subs, n_guards, n_timers, n_clients, n_services, n_events, self.context.handle)
        self._sub_handles = [x.handle for x in subs]
        self._timer_handles = [x.handle for x in timers]
        self._service_handles = [x.handle for x in services]
        self._guard_handles = [x.handle for x in guards] + [self._wake.handle]
        # what dispatch needs per entity, looked up once here instead of per wake (pybind
        # attribute reads): (rcl pointer, handle, entity[, message-only callback]), in creation order
        only = Subscription.CallbackType.MessageOnly
        self._sub_items = [(x.handle.pointer, x.handle, x, x._callback_type is only) for x in subs]
        self._timer_items = [(x.handle.pointer, x.handle, x) for x in timers]
        self._service_items = [(x.handle.pointer, x.handle, x) for x in services]
        self._guard_items = [(x.handle.pointer, x) for x in guards if x.callback is not None]
        self._seen = tuple(list(x) for x in self._entities())

    def spin_once(self, timeout_ns: int = _POLL_NS) -> None:
        """Wait for work (at most ``timeout_ns``) and run every ready callback once (every
        queued message of a ready subscription when batching)."""
        # entities compared by identity, in C (no rclpy entity class defines __eq__)
        if self._ws is None or self._entities() != self._seen:
            self._rebuild()
        ws = self._ws
        ws.clear_entities()
        # QoS event handlers (incompatible QoS, matched, ...) only report: they stay ready until
        # taken, so looking at them every WAITABLE_EVERY-th wait is enough and keeps the
        # per-message cost of the loop down
        self._n += 1
        waitables = self._waitables if self._n % WAITABLE_EVERY == 0 else ()
        try:
            for h in self._sub_handles:
                ws.add_subscription(h)
            for h in self._timer_handles:
                ws.add_timer(h)
            for h in self._service_handles:
                ws.add_service(h)
            for h in self._guard_handles:
                ws.add_guard_condition(h)
            for w in waitables:
                w.add_to_wait_set(ws)
        except InvalidHandle:
            self._ws = None  # an entity was destroyed under us: rebuild next time
            return
        ws.wait(timeout_ns)
        if self.stop or not self.context.ok():
            return
        ready_w = [w for w in waitables if w.is_ready(ws)] if waitables else ()
        if self._timer_items:
            timers = ws.get_ready_entities("timer")
            if timers:
                for p, h, t in self._timer_items:
                    if p in timers:
                        try:
                            if not h.is_timer_ready():
                                continue
                            h.call_timer()
                        except SHUTDOWN_ERRORS:
                            if _alive(t, self.node.timers):
                                raise
                            continue  # destroyed by a callback of this wake (the next wake rebuilds)
                        t.callback()
        subs = ws.get_ready_entities("subscription")
        if subs:
            drain = self.batch_ns > 0
            for p, h, s, only_msg in self._sub_items:
                if p in subs:
                    while True:
                        try:
                            info = h.take_message(s.msg_type, s.raw)
                        except SHUTDOWN_ERRORS:
                            # destroyed by a callback of this wake (live_view drops an unwatched topic from
                            # its discovery timer): skipped, the next wake rebuilds without it
                            if _alive(s, self.node.subscriptions):
                                raise
                            break
                        if info is None:
                            break
                        if only_msg:
                            s.callback(info[0])
                        else:
                            s.callback(*info)
                        if not drain:
                            break
        if self._service_items:
            services = ws.get_ready_entities("service")
            if services:
                for p, h, s in self._service_items:
                    if p in services:
                        try:
                            request, header = h.service_take_request(s.srv_type.Request)
                        except SHUTDOWN_ERRORS:
                            if _alive(s, self.node.services):
                                raise
                            continue
                        if header is None:
                            continue
                        s.send_response(s.callback(request, s.srv_type.Response()), header)
        if self._guard_items:
            guards = ws.get_ready_entities("guard_condition")
            if guards:
                for p, g in self._guard_items:
                    if p in guards:
                        g.callback()
        for w in ready_w:
            data = w.take_data()
            res = w.execute(data)
            if inspect.iscoroutine(res):
                with contextlib.suppress(StopIteration):
                    res.send(None)

    def spin(self) -> None:
        """Run until a stop is requested or the context shuts down (rclpy.shutdown())."""
        stop, ctx = self.stop, self.context
        if not self.batch_ns:
            while not stop and ctx.ok():
                self.spin_once()
            return
        while not stop and ctx.ok():
            t0 = time.monotonic_ns()
            self.spin_once()
            if self.on_batch is not None:
                self.on_batch()
            rest = self.batch_ns - (time.monotonic_ns() - t0)
            if rest > 0 and not stop and ctx.ok():
                time.sleep(rest * 1e-9)  # batching (module docstring); a stop waits at most one batch

    def destroy(self) -> None:
        """Release the wake-up guard condition."""
        self.stop.detach(self._wake.trigger)
        self._wake.destroy()


def spin(node: Node, stop: StopRequest = STOP) -> None:
    """Spin ``node`` until ``stop`` is requested or its context shuts down: the lean loop, or
    rclpy's executor for nodes with clients. A node's ``spin_batch_s`` / ``on_spin_batch``
    select batching (module docstring). Returns between callbacks, never raises
    ExternalShutdownException, so a node's ``finalize`` (fail-safe, closing a bag) always runs
    on a live context.
    """
    batch_s, on_batch = float(getattr(node, "spin_batch_s", 0.0)), getattr(node, "on_spin_batch", None)
    choice = os.environ.get(EXECUTOR_ENV, "lean") or "lean"
    if choice not in ("lean", "rclpy"):
        _warn_once(f"{EXECUTOR_ENV}={choice!r} is neither 'lean' nor 'rclpy': using the lean loop")
    why = lean_problem()
    if why:
        _warn_once(why + ": spinning with rclpy's SingleThreadedExecutor")
    if why or choice == "rclpy" or list(node.clients):
        spin_rclpy(node, stop, batch_s, on_batch)
        return
    ex = LeanExecutor(node, batch_s, on_batch, stop)
    try:
        ex.spin()
    finally:
        ex.destroy()


def spin_rclpy(node: Node, stop: StopRequest = STOP, batch_s: float = 0.0, on_batch: Callable[[], None] | None = None) -> None:
    """:func:`spin` with rclpy's SingleThreadedExecutor (same stop contract; batching: callbacks
    as they come, ``on_batch`` once per ``batch_s``): the fallback and the B side of the A/B
    benchmark (bench/bench_executor.py)."""
    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    stop.attach(ex.wake)
    batch_ns = max(int(batch_s * 1e9), 0)
    timeout_s = (min(batch_ns, _POLL_NS) if batch_ns else _POLL_NS) * 1e-9
    t_batch = time.monotonic_ns()
    try:
        while not stop and node.context.ok():
            ex.spin_once(timeout_sec=timeout_s)
            if batch_ns and time.monotonic_ns() - t_batch >= batch_ns:
                t_batch = time.monotonic_ns()
                if on_batch is not None and not stop:
                    on_batch()
    except ExternalShutdownException:
        pass
    finally:
        stop.detach(ex.wake)
        ex.shutdown()


def program_name() -> str:
    """This process's program name (argv[0]'s file name; 'node' without one), for its log lines."""
    return Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "node"


_LIFE = {"PARENT_PID_ENV", "PARENT_START_ENV", "PARENT_GRACE_ENV", "PARENT_POLL_S", "FLUSH_S", "install_stop_handlers",
         "proc_start_time", "parent_env", "parent_alive", "help_requested", "usage", "run", "run_or_exit", "flush_publishers"}


def __getattr__(name: str):
    """``executor.run`` etc.: the process-life half (heli_msgs_py.node_process), imported on first use."""
    if name in _LIFE:
        from heli_msgs_py import node_process

        return getattr(node_process, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["SHUTDOWN_ERRORS", "STOP", "LeanExecutor", "StopRequest", "UnsupportedRclpy", "spin", "spin_rclpy"]
