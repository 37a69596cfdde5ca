"""Test harness for node tests: real processes over Fast DDS on loopback.

- Every process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and the session's
  ROS_DOMAIN_ID (chosen free per pytest session in conftest.py).
- Processes start in their own process group; :meth:`Procs.stop_all` always
  stops every one (SIGINT, then SIGKILL after a grace period).
- Waiting is done on conditions with deadlines (:func:`wait_for`), never bare sleeps.
- Each process writes to a log file that the conftest prints when a test fails.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from heli_msgs_py import dds
from heli_msgs_py.background import BackgroundNode

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"


class Timeout(AssertionError):
    """A waited-for condition did not become true before its deadline."""


def wait_for(cond: Callable[[], Any], timeout: float, what: str, poll: float = 0.01) -> Any:
    """Poll ``cond`` until it returns a truthy value or ``timeout`` s pass; return the value."""
    deadline = time.monotonic() + timeout
    while True:
        v = cond()
        if v:
            return v
        if time.monotonic() > deadline:
            raise Timeout(f"timed out after {timeout:.1f} s waiting for {what}")
        time.sleep(poll)


def pick_domain_id(rng: random.Random | None = None) -> int:
    """A ROS_DOMAIN_ID in 1..100 whose discovery port is not in use on this machine."""
    return dds.free_domain_id(rng)


def ros_env(domain_id: int, extra: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for a ROS child process: loopback discovery, the given domain."""
    return dds.ros_env(domain_id, extra=extra)


def executable(pkg: str, name: str) -> Path:
    """Path of an installed executable, where ``ros2 run pkg name`` finds it."""
    p = INSTALL / pkg / "lib" / pkg / name
    if not p.exists():
        raise FileNotFoundError(f"{p} not found: run scripts/setup.sh (colcon build) first")
    return p


@dataclass
class Proc:
    """A started child process and its log."""

    name: str
    popen: subprocess.Popen
    log_path: Path

    def log(self) -> str:
        """Everything the process wrote so far."""
        try:
            return self.log_path.read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def alive(self) -> bool:
        """True while the process runs."""
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        """Send ``sig`` to the process group."""
        if self.alive():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.popen.pid, sig)

    def wait(self, timeout: float) -> int:
        """Wait for exit; return the code (raises subprocess.TimeoutExpired)."""
        return self.popen.wait(timeout=timeout)


@dataclass
class Procs:
    """The processes of one test; stops them all at teardown."""

    domain_id: int
    log_dir: Path
    procs: list[Proc] = field(default_factory=list)

    def start(
        self,
        name: str,
        argv: Sequence[str | os.PathLike],
        env: dict[str, str] | None = None,
        cwd: str | os.PathLike | None = None,
    ) -> Proc:
        """Start ``argv`` in its own process group with the ROS env of this session."""
        log_path = self.log_dir / f"{len(self.procs):02d}_{name}.log"
        f = open(log_path, "wb")  # noqa: SIM115 - kept open for the child's lifetime
        p = subprocess.Popen(
            [str(a) for a in argv],
            stdout=f,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=ros_env(self.domain_id, env),
            cwd=cwd,
            start_new_session=True,
        )
        f.close()
        proc = Proc(name, p, log_path)
        self.procs.append(proc)
        return proc

    def node(
        self, pkg: str, exe: str, *ros_args: str, name: str | None = None, args: Sequence[str] = (), env: dict[str, str] | None = None
    ) -> Proc:
        """Start an installed executable like ``ros2 run pkg exe args --ros-args ros_args``."""
        argv: list[str | os.PathLike] = [executable(pkg, exe), *args]
        if ros_args:
            argv += ["--ros-args", *ros_args]
        return self.start(name or exe, argv, env=env)

    def python(self, name: str, script: str | os.PathLike, *args: str, env: dict[str, str] | None = None) -> Proc:
        """Start a Python helper script with this interpreter."""
        return self.start(name, [sys.executable, str(script), *args], env=env)

    def stop(self, proc: Proc, grace: float = 5.0) -> int | None:
        """SIGINT, wait ``grace`` s, then SIGKILL. Returns the exit code."""
        if proc.alive():
            proc.signal(signal.SIGINT)
            try:
                return proc.wait(grace)
            except subprocess.TimeoutExpired:
                proc.signal(signal.SIGKILL)
                return proc.wait(5.0)
        return proc.popen.returncode

    def stop_all(self) -> None:
        """Stop every process started by this test, newest first."""
        for p in reversed(self.procs):
            self.stop(p)

    def logs(self) -> str:
        """All logs, for a failing test's report."""
        return "\n".join(f"----- {p.name} (pid {p.popen.pid}, rc {p.popen.poll()}) -----\n{p.log()}" for p in self.procs)


class RosProbe(BackgroundNode):
    """An rclpy node inside the test process, in its own context, spun on a thread.

    Use it to publish, subscribe, call services and set parameters of the nodes
    under test. Collected messages are appended to lists under a lock.
    """

    def __init__(self, name: str = "probe", namespace: str = "/heli") -> None:
        self.lock = threading.Lock()
        super().__init__(name, namespace)

    def collect(self, msg_type: type, topic: str, qos: Any = None) -> list[Any]:
        """Subscribe and return the list that receives every message (arrival order)."""
        from heli_msgs_py.qos import RELIABLE_SUB_QOS

        out: list[Any] = []

        def cb(m: Any) -> None:
            with self.lock:
                out.append(m)

        self.node.create_subscription(msg_type, topic, cb, qos or RELIABLE_SUB_QOS)
        return out

    def publisher(self, msg_type: type, topic: str, qos: Any = None) -> Any:
        """A publisher on ``topic`` with the contract QoS."""
        from heli_msgs_py.qos import PUBLISHER_QOS

        return self.node.create_publisher(msg_type, topic, qos or PUBLISHER_QOS)

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 10.0, resend_s: float = 0.0) -> Any:
        """Call a service, waiting for it to appear; return the response.

        ``resend_s`` > 0 (idempotent requests only): send again if no response came within that
        many s. ``service_is_ready`` sees only the request path matched; a server whose reply
        writer has not yet matched this client's reply reader drops the response ("failed to
        send response (timeout)"), and the first call would then wait in vain."""
        cli = self.node.create_client(srv_type, name)
        wait_for(lambda: cli.service_is_ready(), timeout, f"service {name}")
        deadline = time.monotonic() + timeout
        while True:
            fut = cli.call_async(request)
            step = min(resend_s, deadline - time.monotonic()) if resend_s > 0 else deadline - time.monotonic()
            try:
                wait_for(fut.done, max(step, 0.0), f"response of {name}")
                return fut.result()
            except Timeout:
                if time.monotonic() >= deadline:
                    raise

    def set_parameters(self, node_fqn: str, params: dict[str, Any], timeout: float = 10.0) -> list[Any]:
        """Set parameters through the node's real /set_parameters service; return the results."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in params.items()]
        return list(self.call(SetParameters, f"{node_fqn}/set_parameters", req, timeout, resend_s=2.0).results)

    def get_parameters(self, node_fqn: str, names: list[str], timeout: float = 10.0) -> dict[str, Any]:
        """Read parameters through the node's /get_parameters service."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        req = GetParameters.Request(names=names)
        res = self.call(GetParameters, f"{node_fqn}/get_parameters", req, timeout, resend_s=2.0)
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values, strict=True)}
