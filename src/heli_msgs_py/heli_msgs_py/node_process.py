"""A heli rig node process's life around its spin loop (heli_msgs_py.executor): signals, parent
watch, start and orderly stop.

    def main(args=None) -> int:
        return run(make_node, "cekf_node", args, finalize=on_stop)

Shutdown (:func:`run`): SIGINT and SIGTERM are handled here, not by rclpy. Their handlers
only *request* a stop (executor.StopRequest, which wakes the wait through a guard
condition); the loop returns between callbacks, then the node's ``finalize`` runs (the
interface's neutral line, the recorder's bag), the node is destroyed and only then the
context is shut down. So no callback ever runs on a shut-down context (rclpy's own handler
shuts the context down from its signal thread while a callback may be publishing:
``RCLError: publisher's context is invalid``), and a process started with SIGINT ignored
(``node &`` in a script) stops on SIGINT all the same. Parent watch: a process started by
``launch_rig`` finds the launcher's pid in ``HELI_PARENT_PID`` and stops when that
process is gone (also when killed with SIGKILL; grandchildren through wrappers included),
exiting hard if its orderly stop takes longer than ``HELI_PARENT_GRACE`` s.
"""

from __future__ import annotations

import gc
import inspect
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from heli_msgs_py.executor import SHUTDOWN_ERRORS, STOP, StopRequest, program_name, spin

PARENT_PID_ENV = "HELI_PARENT_PID"  # pid of the launcher whose death stops this process
PARENT_START_ENV = "HELI_PARENT_START"  # its start time (/proc/<pid>/stat field 22): no pid reuse
PARENT_GRACE_ENV = "HELI_PARENT_GRACE"  # s for the orderly stop after the parent died, then exit hard
PARENT_POLL_S = 0.2  # s between looks at the parent
FLUSH_S = 1.0  # s at most for the publishers' acknowledgements after finalize


def install_stop_handlers(stop: StopRequest = STOP) -> None:
    """SIGINT and SIGTERM -> ``stop.request`` (also when SIGINT was inherited as ignored), and a
    daemon thread that wakes the spin loop at once: the signal's byte arrives on a wake-up fd
    while the main thread waits in rcl (Python runs signal handlers only between bytecodes)
    and, with ``HELI_PARENT_PID`` set, watches that the launcher is alive. Main thread only."""
    def on_signal(signum: int, _frame: object) -> None:
        stop.request(signal.Signals(signum).name)

    rfd, wfd = os.pipe()
    os.set_blocking(wfd, False)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    signal.set_wakeup_fd(wfd, warn_on_full_buffer=False)
    parent = _parent_from_env()
    threading.Thread(target=_watch, args=(rfd, stop, parent), name="heli_stop_watch", daemon=True).start()


def proc_start_time(pid: int) -> str:
    """Start time of process ``pid`` (clock ticks since boot, /proc/<pid>/stat field 22);
    '' where /proc does not say."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return ""


def parent_env(pid: int | None = None) -> dict[str, str]:
    """The environment entries that make a child stop when process ``pid`` (default: this one)
    is gone (the launcher sets them for every node it starts)."""
    pid = os.getpid() if pid is None else pid
    return {PARENT_PID_ENV: str(pid), PARENT_START_ENV: proc_start_time(pid)}


def _parent_from_env() -> tuple[int, str] | None:
    try:
        pid = int(os.environ.get(PARENT_PID_ENV, ""))
    except ValueError:
        return None
    return (pid, os.environ.get(PARENT_START_ENV, "")) if pid > 1 else None


def parent_alive(pid: int, start: str = "") -> bool:
    """True while process ``pid`` runs and (if ``start`` is given) is the one started then."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # exists, another user's
    if start:
        now = proc_start_time(pid)
        return not now or now == start
    return True


def _watch(rfd: int, stop: StopRequest, parent: tuple[int, str] | None) -> None:
    """Daemon thread: wake the loop on a signal; stop (then exit hard) when the parent is gone."""
    gone_at: float | None = None
    grace = float(os.environ.get(PARENT_GRACE_ENV, "") or 10.0)
    while True:
        ready, _, _ = select.select([rfd], [], [], PARENT_POLL_S if parent else None)
        if ready:
            data = os.read(rfd, 64)
            for b in data:
                if b in (signal.SIGINT, signal.SIGTERM):  # another handled signal (hil_node's SIGUSR1) is no stop
                    stop.request(signal.Signals(b).name)
        if parent is None:
            continue
        if gone_at is None:
            if not parent_alive(*parent):
                gone_at = time.monotonic()
                print(f"[{program_name()}] parent process {parent[0]} is gone: stopping", file=sys.stderr, flush=True)
                stop.request(f"parent {parent[0]} gone")
        elif time.monotonic() - gone_at > grace:
            print(f"[{program_name()}] orderly stop took more than {grace:.0f} s after the parent died: exiting",
                  file=sys.stderr, flush=True)
            os._exit(1)


def help_requested(argv: list[str]) -> bool:
    """-h/--help among a node's own arguments (before ``--ros-args``; argv[0] is the program)."""
    own = argv[1:]
    if "--ros-args" in own:
        own = own[: own.index("--ros-args")]
    return any(a in ("-h", "--help") for a in own)


def usage(make_node: Callable[[], Node], name: str) -> str:
    """What ``NODE --help`` prints instead of starting the node (which could open a device or a bag)."""
    module = inspect.getmodule(make_node)
    doc = (module.__doc__ if module is not None else None) or inspect.getdoc(make_node) or ""
    first = " ".join(doc.strip().split("\n\n")[0].split())
    return (f"usage: {name} [--ros-args [-r __ns:=/heli] [-p NAME:=VALUE] [--params-file FILE]]\n"
            + (f"\n{first}\n" if first else "")
            + "\nA ROS 2 node. Its parameters (type, range, description): `scripts/heli-run heli_bringup param "
              "describe /heli/<node> NAME` or `... param dump /heli/<node>` while it runs; the package README lists them.")


def run(make_node: Callable[[], Node], name: str, args: list[str] | None = None, finalize: Callable[[Node], None] | None = None) -> int:
    """A node's whole life, as every heli rig ``main()`` runs it: our SIGINT/SIGTERM handlers
    (:func:`install_stop_handlers`), rclpy.init without rclpy's, build the node, :func:`spin`
    until a stop is requested, then ``finalize(node)`` (fail-safe, close a bag), wait for
    the reliable publishers' acknowledgements (:func:`flush_publishers`), destroy the
    node and shut the context down -- in that order, so nothing runs on a dead context.
    A bad parameter value or file (ValueError/OSError while building) is printed as one
    clear line and returns 2; a clean stop returns 0. ``-h``/``--help`` prints :func:`usage` and
    returns 0 without starting anything."""
    if help_requested(sys.argv if args is None else args):
        print(usage(make_node, name), flush=True)
        return 0
    install_stop_handlers()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    rc = 0
    try:
        node = make_node()
        # what start-up built (modules, the node) lives as long as the process: out of the
        # cyclic collector's way, so its full collections in the loop scan only new objects
        gc.freeze()
        spin(node)
    except KeyboardInterrupt:
        pass  # an embedding host's SIGINT handling: an orderly stop like ours
    except SHUTDOWN_ERRORS:
        # only at the shutdown boundary: the context went away under a callback (someone
        # called rclpy.shutdown); anything else is a bug and keeps its traceback
        if node is not None and node.context.ok() and not STOP:
            raise
    except (ValueError, OSError) as e:
        if node is not None:
            raise
        print(f"{name}: {e}", flush=True)
        rc = 2
    finally:
        try:
            if node is not None and finalize is not None:
                finalize(node)  # an error here is a bug: it keeps its traceback, the rest still runs
        finally:
            if node is not None:
                flush_publishers(node)
                node.destroy_node()
            rclpy.try_shutdown()
    return rc


def run_or_exit(make_node: Callable[[], Node], name: str, args: list[str] | None = None,
                finalize: Callable[[Node], None] | None = None) -> None:
    """:func:`run` as a console_scripts entry point: returns on a clean stop, else SystemExit
    with run's exit code (2: bad parameters or files)."""
    rc = run(make_node, name, args, finalize)
    if rc:
        raise SystemExit(rc)


def flush_publishers(node: Node, timeout: float = FLUSH_S) -> bool:
    """Wait (at most ``timeout`` s in all) until every reliable publisher of ``node`` has its
    samples acknowledged, so the last words of a finalize reach their readers before the
    node is destroyed. True if all were acknowledged."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout
    ok = True
    for pub in list(node.publishers):
        left = deadline - time.monotonic()
        try:
            ok = pub.wait_for_all_acked(Duration(nanoseconds=max(int(left * 1e9), 0))) and ok
        except SHUTDOWN_ERRORS:
            ok = False
    return ok


__all__ = ["flush_publishers", "help_requested", "install_stop_handlers", "parent_alive", "parent_env", "run", "run_or_exit", "usage"]
