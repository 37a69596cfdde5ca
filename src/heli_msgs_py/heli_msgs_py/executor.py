"""A lean single-threaded spin loop for one rclpy node (the heli rig nodes' ``spin``).

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set in Python and wraps every
callback in a Task coroutine on each iteration; with a dozen entities per node that is
a few hundred microseconds per message, which dominates a lockstep loop of three hops
per 20 ms sample. :func:`spin` keeps one wait set, rebuilds it only when the node's
entities change, and calls the callbacks directly. Same semantics for what our nodes
use: subscriptions (incl. raw and with message info), timers, services (parameter
services, ~/reset, ...), guard conditions and waitables (QoS event handlers); service
clients are not supported (a node that has them falls back to rclpy's executor).
SIGINT wakes the wait at once through rclpy's signal guard condition.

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
import time
from collections.abc import Callable

import rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.subscription import Subscription

_POLL_NS = 200_000_000  # re-check context.ok() at least every 0.2 s
WAITABLE_EVERY = 16  # waits between looks at the QoS event handlers


class LeanExecutor:
    """Spin one node with a cached wait set (see the module docstring)."""

    def __init__(self, node: Node, batch_s: float = 0.0, on_batch: Callable[[], None] | None = None) -> None:
        """``batch_s`` > 0: drain subscriptions and coalesce wake-ups (module docstring);
        ``on_batch`` runs after the callbacks of each wake."""
        self.node = node
        self.batch_ns = max(int(batch_s * 1e9), 0)
        self.on_batch = on_batch
        self.context = node.context
        self._sigint = SignalHandlerGuardCondition(self.context)
        self._key: tuple[int, ...] = ()
        self._ws = None
        self._subs: list[Subscription] = []
        self._timers: list = []
        self._services: list = []
        self._guards: list[GuardCondition] = []
        self._waitables: list = []
        self._n = 0

    def _entities_key(self) -> tuple[int, ...]:
        n = self.node
        return (
            *map(id, n.subscriptions),
            -1,
            *map(id, n.timers),
            -2,
            *map(id, n.services),
            -3,
            *map(id, n.guards),
            -4,
            *map(id, n.waitables),
        )

    def _rebuild(self) -> None:
        n = self.node
        self._subs = list(n.subscriptions)
        self._timers = list(n.timers)
        self._services = list(n.services)
        self._guards = list(n.guards)
        self._waitables = list(n.waitables)
        n_events = 0
        n_subs, n_guards, n_timers, n_clients, n_services = (
            len(self._subs),
            len(self._guards) + 1,
            len(self._timers),
            0,
            len(self._services),
        )
        for w in self._waitables:
            c = w.get_num_entities()
            n_subs += c.num_subscriptions
            n_guards += c.num_guard_conditions
            n_timers += c.num_timers
            n_clients += c.num_clients
            n_services += c.num_services
            n_events += c.num_events
        self._ws = _rclpy.WaitSet(n_subs, n_guards, n_timers, n_clients, n_services, n_events, self.context.handle)
        self._sub_handles = [x.handle for x in self._subs]
        self._timer_handles = [x.handle for x in self._timers]
        self._service_handles = [x.handle for x in self._services]
        self._guard_handles = [x.handle for x in self._guards] + [self._sigint.handle]
        self._key = self._entities_key()

    def spin_once(self, timeout_ns: int = _POLL_NS) -> None:
        """Wait for work (at most ``timeout_ns``) and run every ready callback once (every
        queued message of a ready subscription when batching)."""
        if self._ws is None or self._entities_key() != self._key:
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
        if not self.context.ok():
            return
        ready_w = [w for w in waitables if w.is_ready(ws)]
        timers = ws.get_ready_entities("timer")
        subs = ws.get_ready_entities("subscription")
        services = ws.get_ready_entities("service")
        guards = ws.get_ready_entities("guard_condition")
        for t in self._timers:
            if t.handle.pointer in timers and t.handle.is_timer_ready():
                t.handle.call_timer()
                t.callback()
        drain = self.batch_ns > 0
        for s in self._subs:
            if s.handle.pointer in subs:
                only_msg = s._callback_type is Subscription.CallbackType.MessageOnly
                while True:
                    info = s.handle.take_message(s.msg_type, s.raw)
                    if info is None:
                        break
                    if only_msg:
                        s.callback(info[0])
                    else:
                        s.callback(*info)
                    if not drain:
                        break
        for s in self._services:
            if s.handle.pointer in services:
                request, header = s.handle.service_take_request(s.srv_type.Request)
                if header is None:
                    continue
                s.send_response(s.callback(request, s.srv_type.Response()), header)
        for g in self._guards:
            if g.handle.pointer in guards and g.callback is not None:
                g.callback()
        for w in ready_w:
            data = w.take_data()
            res = w.execute(data)
            if inspect.iscoroutine(res):
                with contextlib.suppress(StopIteration):
                    res.send(None)

    def spin(self) -> None:
        """Run until the context shuts down (SIGINT/SIGTERM or rclpy.shutdown())."""
        if not self.batch_ns:
            while self.context.ok():
                self.spin_once()
            return
        while self.context.ok():
            t0 = time.monotonic_ns()
            self.spin_once()
            if self.on_batch is not None:
                self.on_batch()
            rest = self.batch_ns - (time.monotonic_ns() - t0)
            if rest > 0 and self.context.ok():
                time.sleep(rest * 1e-9)

    def destroy(self) -> None:
        """Release the signal guard condition."""
        self._sigint.destroy()


def spin(node: Node) -> None:
    """Spin ``node`` until shutdown: the lean loop, or rclpy's executor for nodes with clients.

    A node's ``spin_batch_s`` / ``on_spin_batch`` select batching (module docstring).
    Returns normally on shutdown (no ExternalShutdownException), so a node's ``finally``
    (fail-safe, closing a bag) always runs.
    """
    if list(node.clients):
        ex = SingleThreadedExecutor(context=node.context)
        ex.add_node(node)
        try:
            ex.spin()
        except ExternalShutdownException:
            pass
        finally:
            ex.shutdown()
        return
    ex = LeanExecutor(node, float(getattr(node, "spin_batch_s", 0.0)), getattr(node, "on_spin_batch", None))
    try:
        ex.spin()
    finally:
        ex.destroy()




def run(make_node: Callable[[], Node], name: str, args: list[str] | None = None, finalize: Callable[[Node], None] | None = None) -> int:
    """A node's whole life, as every heli rig ``main()`` runs it: rclpy.init, build the node,
    :func:`spin` until SIGINT/SIGTERM, then ``finalize(node)`` (fail-safe, close a bag) and
    shutdown. A bad parameter value or file (ValueError/OSError while building) is printed
    as one clear line and returns 2; a clean stop returns 0."""
    rclpy.init(args=args)
    node = None
    rc = 0
    try:
        node = make_node()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError) as e:
        if node is not None:
            raise
        print(f"{name}: {e}", flush=True)
        rc = 2
    finally:
        if node is not None:
            if finalize is not None:
                finalize(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


__all__ = ["LeanExecutor", "run", "spin"]
