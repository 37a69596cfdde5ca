"""An rclpy node beside the graph: its own context, spun on a daemon thread.

For tools that watch or poke the graph from a process that does other work: the
launcher's /clock watcher, the tests' probe. It uses rclpy's executor (these nodes make
service calls, which the lean loop of :mod:`heli_msgs_py.executor` does not serve) and
installs no signal handlers (the host process keeps its own SIGINT handling).
"""

from __future__ import annotations

import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from heli_msgs_py.topics import NAMESPACE


class BackgroundNode:
    """``self.node`` spins on a thread until :meth:`close`."""

    def __init__(self, name: str, namespace: str = NAMESPACE, poll_period: float = 0.0,
                 parameters: dict[str, str] | None = None) -> None:
        """``poll_period`` > 0: sleep that long (s) between executor turns, so a watcher of a
        fast topic (depth 1) takes the latest message a few times per period instead of
        waking for every one; 0 = serve every message at once (the tests' probe).
        ``parameters``: string parameters the node has from its creation on (others may ask for them)."""
        self.poll_period = poll_period
        self.context = rclpy.Context()
        # args=[]: never the process's command line, whose --ros-args (node name and namespace
        # remaps, parameters) belong to the process's own node (live_view's rpc node beside it)
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        overrides = [Parameter(k, value=v) for k, v in (parameters or {}).items()]
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context, parameter_overrides=overrides,
                                      automatically_declare_parameters_from_overrides=bool(overrides))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = False
        self._closed = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:
                if self._stop or not self.context.ok():
                    return  # shut down under us
                raise
            if self.poll_period > 0.0:
                time.sleep(self.poll_period)

    def close(self) -> None:
        """Stop spinning, destroy the node, shut the context down (once; later calls do nothing).
        Call it before the process exits: a spin thread left running aborts the interpreter."""
        if self._closed:
            return
        self._closed = True
        self._stop = True
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
