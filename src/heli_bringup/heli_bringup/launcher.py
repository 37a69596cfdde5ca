"""launch_rig: the whole closed loop as separate processes, recorded and reviewed.

    launch_rig [--hardware --link /dev/ttyUSB0 | --hil] [--duration 60] [--out DIR] [--realtime [--rtf 1.0]]
               [--profile fig_4_13] [--set NODE:NAME:=VALUE ...] [--no-review] [--check] [--cpu-latency-us US] [--live]
               [--part rig|station --split interface|loop [--graph NAME]]   (one half of a graph on two machines,
               README "Two machines"; heli_bringup.split)

Simulation: recorder, estimator_node (node ``cekf``), controller_node (node ``pid``), then
plant_node (started last, once the others are subscribed, so lockstep sample 0 is not lost), all with ``use_sim_time:=true``
except the recorder (wall log times) and the plant (it owns /clock). ``--hardware``:
interface_node instead of plant_node, no sim time; nothing else changes. The interface gets
``board.arm_on_start:=true``: starting a hardware run is the operator's arm of the rig firmware
(heli_interface README, "The rig's firmware"; a board without '#' lines sees nothing of it).
``--hil`` (implies ``--hardware``): the firmware in the loop: hil_node (heli_model_sim: the plant
and the rig's firmware .elf in simavr, in real time) is started first with its pty at DIR/hil_tty
(or ``--link``), interface_node opens it; both get the board's true calibration
(DIR/hil_board_calibration.yaml, what plant_node's sensors are converted with), cekf and pid the
scenario files of the simulated run (sim_cekf.yaml, sim_pid.yaml), and hil_node publishes the
ground truth stamped with the interface's sample stamps, so the review scores it as a simulation.
Every process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and one ROS_DOMAIN_ID (yours,
or a free one), its package's params file(s) then heli_bringup's scenario file
(``--ros-args --params-file``), and a log under DIR/logs/.
The run ends after ``--duration`` s of sim time (watching /clock; wall time on hardware)
or on Ctrl-C. Stop order: in simulation the plant first (time stops, no lockstep misses),
on hardware the controller first (the interface's watchdog puts the rig in fail-safe);
the recorder always last so the bag is closed. A node that dies, exits non-zero when
stopped or reports ERROR in /diagnostics while the loop runs (or was in ERROR before it
started and still is ``STARTUP_ERROR_GRACE_S`` after: heli_bringup.error_watch) is named
(with the end of its log) and the run exits 1; SIGINT/SIGTERM to the launcher stops the graph in that
order and exits 0. Then the review writes DIR/report/; with ``--check`` a failed review check
(of a run not stopped by a signal) exits 1 too (the main job, scripts/demo.sh, runs with it).
Process hygiene (heli_bringup.process_guard): children die with the launcher, even on
SIGKILL (PR_SET_PDEATHSIG = SIGTERM, and ``HELI_PARENT_PID`` for the nodes' own parent
watch, which also reaches grandchildren through wrappers); the launcher refuses (exit 3,
one line) to start a graph in a ROS_DOMAIN_ID where another launch_rig runs (a per-domain
lock file) or where live graph nodes already answer: if other DDS participants of the
domain run on this host (bound discovery ports), ``--discovery-window`` s of discovery,
then a parameter-service call to each /heli/<graph node> found, so a killed node's stale
discovery entry does not count.
For the run it holds a PM QoS CPU latency request of ``--cpu-latency-us`` (default 0;
heli_bringup.pm_qos): CPUs do not idle-halt, so every wake-up in the loop is shorter
(lockstep 10.3-11.7x -> 14.5-15.3x here); ``-1`` leaves the CPUs alone.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from heli_bringup import split
from heli_bringup.bagio import finish_after_recorder
from heli_bringup.error_watch import STARTUP_ERROR_GRACE_S, ErrorEpisodes
from heli_bringup.graph import GRAPH_NODES
from heli_bringup.pm_qos import DEVICE as PM_QOS_DEVICE
from heli_bringup.pm_qos import CpuLatencyRequest
from heli_bringup.process_guard import DomainLock, die_with_parent, participants_in_domain
from heli_bringup.recorder_health import foreign_recorder
from heli_controller.controller import DEFAULT_TYPE as DEFAULT_CONTROLLER
from heli_controller.controller import types as controller_types
from heli_model_sim.model_params import load_model_params
from heli_msgs_py import cli, dds
from heli_msgs_py import topics as T
from heli_msgs_py.background import BackgroundNode
from heli_msgs_py.executor import parent_env

PKG = "heli_bringup"
ERROR_EXIT_GRACE_S = 1.0  # wall s after a node's ERROR to see whether a node exits too (both are named)


# ----------------------------------------------------------------------------- environment


def pick_domain_id() -> int:
    """ROS_DOMAIN_ID from the environment, else a free one in 1..100."""
    return dds.domain_id()


def ros_env(domain_id: int, keep_range: bool = False) -> dict[str, str]:
    """Environment of every child: loopback discovery, one domain, Fast DDS, unbuffered.
    ``keep_range`` (one half of a split graph, ``--part``): the caller's
    ROS_AUTOMATIC_DISCOVERY_RANGE stays (SUBNET on a lab's two machines; README "Two machines")."""
    extra = {"RCUTILS_COLORIZED_OUTPUT": "0"}
    if keep_range and os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        extra["ROS_AUTOMATIC_DISCOVERY_RANGE"] = os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]
    return dds.ros_env(domain_id, extra=extra)


def split_graph(a: argparse.Namespace, nodes: list[NodeSpec], src: NodeSpec) -> tuple[list[NodeSpec], NodeSpec | None]:
    """The nodes of ``a.part``'s half of ``--split`` (heli_bringup.split): (started first, the source
    or None); the recorder renamed to the half's own name, the station's of ``--split loop`` reading
    with the rig-link QoS (``reliability: best_effort``: a link cut is a gap, not a resend burst)."""
    keep = [n for n in nodes if split.on_half(a.part, a.split, n.name)]
    for n in keep:
        if n.name == T.RECORDER_NODE:
            n.name = split.RECORDER_OF[a.part]
            if a.part == "station" and a.split == "loop":
                n.params["reliability"] = "best_effort"
    return keep, src if split.on_half(a.part, a.split, src.name) else None


def start_after_readers(src: NodeSpec, watcher) -> None:
    """A half's plant: its start counts (start_subscribers, start_clock_subscribers) raised to the
    graph's readers discovered by now on either half. Otherwise, in ``--split loop``, the station's
    recorder matched first stood in for the rig's own, and the rig's bag missed its first samples
    (bench_two_hosts: 'run cut short: sensor stamps span 59.80 s')."""
    names = {T.ESTIMATOR_NODE, T.RECORDER_NODE, *split.RECORDER_OF.values()}
    for param, topic, who in (("start_subscribers", T.IMU_RAW, names),
                              ("start_clock_subscribers", T.CLOCK, names | {T.CONTROLLER_NODE})):
        if param in src.params:
            seen = watcher.readers(T.absolute(topic), who)
            src.params[param] = str(max(int(src.params[param]), len(seen)))


def share_dir(pkg: str) -> Path | None:
    """share/<pkg> of the installed package (None if not installed)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(pkg))
    except PackageNotFoundError:
        return None


def prefix_dir(pkg: str) -> Path | None:
    """Install prefix of ``pkg``."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        return Path(get_package_prefix(pkg))
    except PackageNotFoundError:
        return None


def executable(pkg: str, exe: str) -> Path:
    """install/<pkg>/lib/<pkg>/<exe>, where ``ros2 run`` finds it."""
    pre = prefix_dir(pkg)
    p = pre / "lib" / pkg / exe if pre else None
    if p is None or not p.exists():
        raise FileNotFoundError(f"executable {exe} of package {pkg} not installed (looked at {p}); run scripts/setup.sh")
    return p


def is_params_file(path: Path, node_names: tuple[str, ...]) -> bool:
    """True if ``path`` is a ROS params file (``/**:`` or the node's name -> ros__parameters)."""
    import yaml

    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return False
    if not isinstance(doc, dict):
        return False
    keys = {"/**", *node_names, *(f"/{T.NAMESPACE.strip('/')}/{n}" for n in node_names), f"{T.NAMESPACE}/**"}
    return any(k in keys and isinstance(v, dict) and "ros__parameters" in v for k, v in doc.items())


def package_params(pkg: str, node: str) -> list[Path]:
    """The package's own params file(s) of node ``node`` (its DESIGN.md name: ``cekf``, ``pid``,
    ...): ``<node>.yaml`` if present and in params form, else every params-form YAML in
    share/<pkg>/config. Keyed on the node, not the executable, so every executable that runs the
    node (``estimator_node`` and its alias ``cekf_node``) gets the same file."""
    sd = share_dir(pkg)
    if sd is None or not (sd / "config").is_dir():
        return []
    files = sorted((sd / "config").glob("*.yaml"))
    named = [f for f in files if f.stem == node and is_params_file(f, (node,))]
    return named or [f for f in files if is_params_file(f, (node,))]


# ----------------------------------------------------------------------------- processes


@dataclass
class NodeSpec:
    """One process of the graph."""

    name: str
    pkg: str
    exe: str
    params_files: list[Path] = field(default_factory=list)
    params: dict[str, str] = field(default_factory=dict)
    args: list[str] = field(default_factory=list)

    def argv(self) -> list[str]:
        """Command line: executable, args, --ros-args (namespace, name, params files, -p ...)."""
        a = [str(executable(self.pkg, self.exe)), *self.args, "--ros-args", "-r", f"__ns:={T.NAMESPACE}", "-r", f"__node:={self.name}"]
        for f in self.params_files:
            a += ["--params-file", str(f)]
        for k, v in self.params.items():
            a += ["-p", f"{k}:={v}"]
        return a


@dataclass
class Running:
    """A started node."""

    spec: NodeSpec
    popen: subprocess.Popen
    log: Path
    stopping: bool = False

    def tail(self, n: int = 30) -> str:
        """Last ``n`` lines of its log."""
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    def cause(self) -> str:
        """Why it stopped, in its own words: log_cause of its log ('' if it said nothing)."""
        try:
            return log_cause(self.log.read_text(errors="replace"))
        except OSError:
            return ""


CAUSE_MAX = 400  # characters of a child's last ERROR line in the launcher's one-line failure


def log_cause(text: str) -> str:
    """A node's last ERROR / FATAL log line (rcutils ``[ERROR] [stamp] [logger]: message``: the
    message), else the last line of a traceback; '' if neither. The launcher puts it in the first
    line of its FAILED line: a child that exits on its error (the recorder on a full disk) may be
    seen gone before its ERROR status reaches the launcher's /diagnostics reader, and the cause then
    was only in the log tail below that line."""
    lines = text.splitlines()
    for ln in reversed(lines):
        for tag in ("[ERROR]", "[FATAL]"):
            i = ln.find(tag)
            if i >= 0:
                msg = ln[i + len(tag):]
                j = msg.find("]: ")
                return (msg[j + 3:] if j >= 0 else msg).strip()[:CAUSE_MAX]
    if any(ln.startswith("Traceback") for ln in lines):
        return next((ln.strip() for ln in reversed(lines) if ln.strip()), "")[:CAUSE_MAX]
    return ""


def start(spec: NodeSpec, env: dict[str, str], log_dir: Path, nice: int = 0) -> Running:
    """Start ``spec`` in its own process group (Ctrl-C reaches only the launcher), bound to
    this process's life (SIGTERM when it dies, module docstring), at ``nice`` (``--nice``; all its
    threads inherit it; refused without the privilege = the default). Main thread only."""
    log = log_dir / f"{spec.name}.log"
    guard = die_with_parent(os.getpid())

    def preexec() -> None:
        guard()
        if nice:
            with contextlib.suppress(OSError):
                os.nice(nice)

    with open(log, "wb") as f:
        f.write((" ".join(spec.argv()) + "\n").encode())
        f.flush()
        p = subprocess.Popen(spec.argv(), stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env={**env, **parent_env()},
                             start_new_session=True, preexec_fn=preexec)
    print(f"[launch_rig] started {spec.name} (pid {p.pid}, log {log})", flush=True)
    return Running(spec, p, log)


def stop(r: Running, grace: float = 10.0) -> int:
    """SIGINT to the process group, SIGKILL after ``grace`` s; return the exit code."""
    r.stopping = True
    if r.popen.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(r.popen.pid, signal.SIGINT)
        try:
            return r.popen.wait(grace)
        except subprocess.TimeoutExpired:
            print(f"[launch_rig] {r.spec.name} did not stop in {grace:.0f} s: SIGKILL", flush=True)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(r.popen.pid, signal.SIGKILL)
            return r.popen.wait(10.0)
    return r.popen.returncode


# ----------------------------------------------------------------------------- graph watcher


class Watcher(BackgroundNode):
    """An rclpy node in the launcher: sim time from /clock (and from the plant's /diagnostics,
    reliable: a short run may end before this best-effort /clock reader is matched), ERRORs
    on /diagnostics, subscriptions in the graph."""

    def __init__(self, name: str = T.LAUNCHER_NODE, parameters: dict[str, str] | None = None,
                 own_recorder: str | None = T.RECORDER_NODE) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self.clock_ns: int | None = None
        self.first_clock_ns: int | None = None
        self.first_clock_wall: float | None = None  # wall time of the first sample: loop start
        self.clock_wall = self.last_clock_wall = time.monotonic()  # last sim time progress (any source; /clock)
        self.diag_sim_ns: int | None = None  # the plant's sim_time in its /diagnostics
        self.loop_wall: float | None = None  # wall time sim time was first seen (either way)
        self.cpu_at_loop: dict[str, float | None] | None = None  # CPU s per node when the loop was first seen running
        self.sim_at_cpu = 0.0  # sim s known then (the first /clock may be missed: the figures count from here)
        # /clock comes at 50 Hz x the loop's speed; the watcher only needs the latest one,
        # so it polls (depth 1) every 20 ms instead of waking for each (CPU for the loop)
        self.errors = ErrorEpisodes()  # ERROR episodes per status name (heli_bringup.error_watch)
        self.own_recorder = own_recorder  # another recorder's ERROR (the other half's) is not this run's
        self.stream_wall: float | None = None  # the interface's first link status with its stream started (not held)
        super().__init__(name, T.NAMESPACE, poll_period=0.02, parameters=parameters)
        try:
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
            self.node.create_subscription(Clock, T.CLOCK, self._on_clock, qos)
            self.node.create_subscription(DiagnosticArray, T.DIAGNOSTICS, self._on_diagnostics, QoSProfile(depth=100))
        except BaseException:
            self.close()
            raise

    def _on_diagnostics(self, m) -> None:
        now = time.monotonic()
        for st in m.status:
            if st.hardware_id.startswith("heli_model_sim"):
                self._plant_sim_time(st)
            if self.stream_wall is None and st.name == f"{T.INTERFACE_NODE}: link" and any(
                    kv.key == "stream_held" and kv.value == "False" for kv in st.values):
                self.stream_wall = now  # held until its readers matched (start_subscribers): the run starts now
            if foreign_recorder(st.name, st.hardware_id, self.own_recorder):
                continue
            level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)  # a byte field
            self.errors.add(now, st.name, level, st.message)

    def _plant_sim_time(self, st) -> None:
        v = next((kv.value for kv in st.values if kv.key == "sim_time"), None)
        try:
            ns = round(float(v) * 1e9)
        except (TypeError, ValueError, OverflowError):
            return
        if ns > 0 and (self.diag_sim_ns is None or ns > self.diag_sim_ns):
            self.diag_sim_ns = ns
            self.clock_wall = time.monotonic()
            if self.loop_wall is None:
                self.loop_wall = self.clock_wall

    def _on_clock(self, m) -> None:
        ns = int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec)
        if self.first_clock_ns is None:
            self.first_clock_ns = ns
            self.first_clock_wall = time.monotonic()
            if self.loop_wall is None:
                self.loop_wall = self.first_clock_wall
        if self.clock_ns is None or ns > self.clock_ns:
            self.clock_ns = ns
            self.clock_wall = self.last_clock_wall = time.monotonic()

    def sim_elapsed(self) -> float | None:
        """Sim seconds of the scenario: the plant's sim time, which starts at 0 (None before
        the first /clock or plant /diagnostics; the watcher may see its first /clock late,
        after discovery)."""
        known = [x for x in (self.clock_ns, self.diag_sim_ns) if x is not None]
        return max(known) * 1e-9 if known else None

    def loop_speed(self) -> float | None:
        """Sim s per wall s between the first and the last /clock this watcher saw."""
        if self.first_clock_wall is None or self.clock_ns is None or self.last_clock_wall <= self.first_clock_wall:
            return None
        return (self.clock_ns - self.first_clock_ns) * 1e-9 / (self.last_clock_wall - self.first_clock_wall)

    def subscribed(self, topic: str, node: str) -> bool:
        """True if ``node`` (in /heli) has a subscription on ``topic``."""
        return any(i.node_name == node for i in self.node.get_subscriptions_info_by_topic(topic))

    def readers(self, topic: str, names: set[str]) -> set[str]:
        """The nodes among ``names`` (in /heli) with a subscription on ``topic`` that this watcher discovered."""
        return {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)} & names

    def publishing(self, topic: str, node: str) -> bool:
        """True if ``node`` (in /heli) has a publisher on ``topic`` that this watcher discovered."""
        return any(i.node_name == node for i in self.node.get_publishers_info_by_topic(topic))

    def live_graph(self, window: float, call_timeout: float = 3.0, half: HalfOf | None = None) -> list[str]:
        """Graph nodes (heli_bringup.graph.GRAPH_NODES in /heli) of another run alive in this
        domain: every such node discovered within ``window`` s is asked for a parameter
        (GetParameters) and given ``call_timeout`` s from its discovery to answer; a node
        killed a moment ago stays in discovery for its lease (~20 s) but answers nothing.
        Returns the graph nodes seen as soon as one answers; [] if none does.
        ``half`` (this run is one half of a split graph): nodes of the other half's names do not
        count once the other half's launcher answers with this graph's name and split
        (heli_bringup.split.same_graph); another answer, or none within ``call_timeout`` s of one
        of them answering, makes them a foreign graph (its description last in the list)."""
        from rcl_interfaces.srv import GetParameters

        other = half.nodes if half else frozenset()
        t0 = time.monotonic()
        asked: dict[str, tuple[float, object, object]] = {}  # name -> (seen at, client, future or None)
        verdict: str | None = None  # the other half's launcher: None not yet, "" this graph, else who it is
        launcher = self.node.create_client(GetParameters, f"{T.NAMESPACE}/{half.launcher}/get_parameters") if half else None
        launcher_fut = None
        other_answered: float | None = None
        try:
            while True:
                now = time.monotonic()
                seen = sorted({n for n, ns in self.node.get_node_names_and_namespaces()
                               if ns == T.NAMESPACE and n in GRAPH_NODES})
                for n in seen:
                    if n not in asked and now - t0 <= window:
                        asked[n] = (now, self.node.create_client(GetParameters, f"{T.NAMESPACE}/{n}/get_parameters"), None)
                if launcher is not None and launcher_fut is None and any(n in other for n in seen) and launcher.service_is_ready():
                    launcher_fut = launcher.call_async(GetParameters.Request(names=["graph", "split"]))
                if launcher_fut is not None and verdict is None and launcher_fut.done():
                    vals = [v.string_value for v in (launcher_fut.result().values if launcher_fut.result() else [])]
                    verdict = split.same_graph(half.mine, dict(zip(("graph", "split"), vals, strict=False)))
                    verdict = verdict or ""
                for n, (t_seen, client, fut) in list(asked.items()):
                    if fut is None and client.service_is_ready():
                        asked[n] = (t_seen, client, client.call_async(GetParameters.Request(names=["use_sim_time"])))
                    elif fut is not None and fut.done():
                        if n not in other:
                            return [f"{T.NAMESPACE}/{x}" for x in sorted({*seen, n}) if x not in other or verdict != ""]
                        other_answered = other_answered or now
                live_other = [f"{T.NAMESPACE}/{x}" for x in seen if x in other]
                if other_answered is not None and verdict:
                    return [*live_other, verdict]
                if other_answered is not None and verdict is None and now - other_answered > call_timeout:
                    return [*live_other, f"its launcher {T.NAMESPACE}/{half.launcher} did not say which graph it is"]
                pending_other = other_answered is not None and verdict is None
                if now - t0 > window and not pending_other and all(now - t_seen > call_timeout for t_seen, _, _ in asked.values()):
                    return []
                time.sleep(0.02)
        finally:
            for _, client, _ in asked.values():
                self.node.destroy_client(client)
            if launcher is not None:
                self.node.destroy_client(launcher)


@dataclass(frozen=True)
class HalfOf:
    """What one half of a split graph knows of its other half: its node names, its launcher's node
    name, and (graph name, split) it must answer with."""

    nodes: frozenset[str]
    launcher: str
    mine: tuple[str, str]


# ----------------------------------------------------------------------------- graph


def _load_calibration(path: str) -> object:
    from heli_msgs_py.sen10724 import Sen10724Calibration

    return Sen10724Calibration.load_yaml(path)


def _load_sensor(path: str) -> object:
    from heli_msgs_py.sen10724_sim import load_sensor_config

    return load_sensor_config(path)


def _load_limits(path: str) -> object:
    from heli_msgs_py import actuator_limits

    return actuator_limits.load(path)


# file parameters a --set may give a node: checked by the node's own loader before anything starts
FILE_PARAMS = {
    **{(node, "model_file"): load_model_params for node in (T.PLANT_NODE, T.HIL_NODE)},
    **{(node, "sensor_file"): _load_sensor for node in (T.PLANT_NODE, T.HIL_NODE)},
    **{(node, "calibration_file"): _load_calibration for node in (T.PLANT_NODE, T.HIL_NODE, T.INTERFACE_NODE)},
    **{(node, "actuator_limits_file"): _load_limits for node in (T.PLANT_NODE, T.HIL_NODE)},
}


def check_params_file(path: str) -> None:
    """A ``--params-file`` of the controller: readable, params-file YAML with blocks for it only
    (``/heli/pid`` or ``/**``), every parameter one it declares (heli_controller.node_params) with a
    value its spec takes; else ValueError / OSError (one line)."""
    from heli_bringup import param_io
    from heli_controller.node_params import param_specs
    from heli_msgs_py.yaml_file import read_text

    node = T.absolute(T.CONTROLLER_NODE)
    text = read_text(path)
    other = param_io.foreign_blocks(text, node)
    if other:
        raise ValueError(f"block {other[0]!r} is not the controller's: launch_rig passes the file to {node} only "
                         f"(keys {node}: or /**:)")
    bad = param_io.unknown_or_bad(param_io.load(text, node), param_specs())
    if bad:
        more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
        raise ValueError(f"{node} " + "; ".join(bad[:3]) + more)


def _load_joints_calibration(path: str) -> None:
    """A `calibrate joints` params file: its joints.* values, checked as the sensor source will (ValueError)."""
    from heli_msgs_py.joints import config_from_values
    from heli_msgs_py.yaml_file import load_mapping

    doc = load_mapping(Path(path))
    values = next((v.get("ros__parameters") for v in doc.values() if isinstance(v, dict) and "ros__parameters" in v), None)
    if not isinstance(values, dict) or not any(str(k).startswith("joints.") for k in values):
        raise ValueError(f"{path}: no joints.* parameters under <node>: ros__parameters (a `calibrate joints` output?)")
    config_from_values(values, 3)


def check_inputs(a: argparse.Namespace) -> float:
    """The input files of the options, read and checked as the nodes will (cli.InputError, one line,
    before anything starts); -> the hover collective of the plant model (--model-file or belt_cpx.yaml).
    ``--spec`` is loaded into ``a.spec_loaded`` (heli_bringup.perf_spec)."""
    with cli.inputs("--model-file"):  # ModelParamsError names the file
        hover = load_model_params(a.model_file or None).hover_collective
    for f in a.params_file or []:
        with cli.inputs(f"--params-file {f}"):
            check_params_file(f)
    a.spec_loaded = None
    if a.spec:
        from heli_bringup.perf_spec import load_spec

        with cli.inputs("--spec"):  # the message names the file and the key
            a.spec_loaded = load_spec(a.spec)
    if getattr(a, "joints_calibration", ""):
        with cli.inputs("--joints-calibration"):
            _load_joints_calibration(a.joints_calibration)
    for s in a.set or []:
        who, _, kv = s.partition(":")
        k, sep, v = kv.partition(":=")
        if sep and v and (who, k) in FILE_PARAMS:
            with cli.inputs(f"--set {who}:{k}"):
                FILE_PARAMS[(who, k)](v)
    return hover


def graph(a: argparse.Namespace, bag: Path, hover: float | None = None) -> tuple[list[NodeSpec], NodeSpec]:
    """(nodes started first, the sensor source started last) for the options; ``hover``: the plant
    model's hover collective (None: read from the model file here)."""
    if hover is None:
        hover = check_inputs(a)
    cfg = share_dir(PKG) / "config"
    sim = not a.hardware
    sim_time = {"use_sim_time": "true"} if sim else {}
    rec = NodeSpec(T.RECORDER_NODE, PKG, "recorder", [cfg / "recorder.yaml"],
                   {"output": str(bag), "planned_duration": str(float(a.duration))})  # the review fails a run cut short
    cekf = NodeSpec(T.ESTIMATOR_NODE, "heli_estimator", "estimator_node", package_params("heli_estimator", T.ESTIMATOR_NODE),
                    dict(sim_time))
    pid = NodeSpec(T.CONTROLLER_NODE, "heli_controller", "controller_node", package_params("heli_controller", T.CONTROLLER_NODE),
                   dict(sim_time))
    if a.gains == "tuned":
        # table 4.6 (pid.yaml) fails the < 0.5 deg criterion in pitch and yaw on this plant;
        # pid_tuned.yaml changes pitch.i and yaw.d only (heli_controller README, "Closed loop")
        pid.params_files.append(share_dir("heli_controller") / "config" / "pid_tuned.yaml")
    if sim or a.hil:  # the scenario of the simulated run (the firmware in the loop runs it in real time)
        cekf.params_files.append(cfg / "sim_cekf.yaml")
        pid.params_files.append(cfg / "sim_pid.yaml")
    # --params-file: after --gains (and the scenario), before --set (-p overrides every file)
    pid.params_files += [Path(f).resolve() for f in a.params_file or []]
    if a.controller:  # controller.type of pid_node (heli_controller README, "Controllers")
        pid.params["controller.type"] = a.controller
    if a.profile:
        pid.params["reference.profile"] = a.profile
    if a.excitation:  # identification (heli_sysid README): hover reference + excitation at the actuator
        pid.params["excitation.profile"] = repr(a.excitation)  # quoted: ROS reads a bare 3211 as an integer
        pid.params["reference.profile"] = a.profile or "zero"
    if sim:
        src = NodeSpec(T.PLANT_NODE, "heli_model_sim", "plant_node", [*package_params("heli_model_sim", T.PLANT_NODE),
                       cfg / "sim_plant.yaml"])
        src.params["pacing"] = "realtime" if a.realtime else "lockstep"
        if a.model_file:
            src.params["model_file"] = str(Path(a.model_file).resolve())
            # until the first command, the plant holds that model's hover collective (not the default model's)
            src.params["initial_command"] = repr([hover, 0.0, 0.0, 0.0])
        src.params["end_time"] = str(float(a.duration))  # sim time stops exactly at the scenario's end
        src.params["start_subscribers"] = "2"  # cekf and recorder matched on imu/data_raw before sample 0
        # and the recorder, cekf and the controller (sim time) on /clock: endpoints match one by one, so
        # a recorder matched on imu/data_raw may not be on /clock yet (the bag would miss the first ticks)
        src.params["start_clock_subscribers"] = "3"
        if a.realtime:
            src.params["real_time_factor"] = str(a.rtf)
    else:
        src = NodeSpec(T.INTERFACE_NODE, "heli_interface", "interface_node",
                       package_params("heli_interface", T.INTERFACE_NODE))
        if (cfg / "hw_interface.yaml").exists():
            src.params_files.append(cfg / "hw_interface.yaml")
        src.params["board.arm_on_start"] = "true"  # starting the run is the operator's arm of the rig firmware
        # the stream (and so the arm) starts once cekf and the recorder (and hil_node: the truth) are matched on
        # imu/data_raw: the bag holds the run from its first sample, as the plant's start_subscribers in simulation
        src.params["start_subscribers"] = "3" if a.hil else "2"
        if a.part:  # a half: the other half's readers come with it (its whole start-up), not within the default wait
            src.params["start_timeout_s"] = str(min(max(a.startup_timeout, 10.0), 3600.0))
        if a.hil:
            link = a.link or str(bag.parent / "hil_tty")
            cal = hil_calibration(bag.parent / "hil_board_calibration.yaml")
            # hil_node takes the samples (and publishes their truth) once the recorder is matched on its truth topics
            hil = NodeSpec(T.HIL_NODE, "heli_model_sim", "hil_node", package_params("heli_model_sim", T.HIL_NODE),
                           {"link": link, "calibration_file": str(cal), "start_truth_subscribers": "1"})
            if a.part:
                hil.params["start_timeout_s"] = src.params["start_timeout_s"]
            if a.model_file:  # the plant model hil_node runs (the controller holds its hover collective)
                hil.params["model_file"] = str(Path(a.model_file).resolve())
            src.params["serial.port"] = link
            src.params["calibration_file"] = str(cal)
        elif a.link:
            src.params[a.link_param] = a.link
    if a.joints:  # /heli/joint_states from the pots (heli_msgs_py.joints): recorded, scored by the review
        src.params["joint_fields" if sim else "serial.joint_fields"] = "3"
        # the recorder (and cekf aiding) matched on joint_states before sample 0, as on imu/data_raw
        src.params["start_joint_subscribers"] = "2" if a.joint_aiding else "1"
    if a.joints_calibration:  # after `calibrate joints`: the pots' joints.* calibration (a params file, key /**)
        src.params_files.append(Path(a.joints_calibration).resolve())
    if a.joint_aiding:
        cekf.params["estimator.joint_aiding"] = "true"
        if a.joints_calibration:  # the aiding's kinematics: the file's joints.chain and joints.mount_rpy (cekf reads no other)
            cekf.params_files.append(Path(a.joints_calibration).resolve())
    # U_col held by the controller: the hover collective of the plant model (the one source, belt_cpx.yaml)
    pid.params["driver.collective"] = repr(hover)
    nodes = [rec, cekf, pid]
    if a.hil:
        nodes.insert(0, hil)  # the board (and its pty) before the interface that opens it
    if a.live:  # Foxglove bridge: it only listens, never on the loop's path (heli_bringup README, "Live view")
        nodes.append(NodeSpec(T.LIVE_VIEW_NODE, PKG, "live_view", [cfg / "live_view.yaml"], dict(sim_time)))
    for s in a.set or []:
        who, _, kv = s.partition(":")
        k, sep, v = kv.partition(":=")
        if not sep:
            raise cli.InputError(f"--set {s!r}: expected NODE:NAME:=VALUE")
        for n in [*nodes, src]:
            if n.name == who:
                n.params[k] = v
                break
        else:
            raise cli.InputError(f"--set {s!r}: no node {who!r} (nodes: {[n.name for n in [*nodes, src]]})")
    return nodes, src


def controller_help() -> str:
    """--controller's help: the registered controller.type names (entry-point group heli_rig.controllers)."""
    return f"controller_node controller.type ({', '.join(controller_types())}; default {DEFAULT_CONTROLLER})"


def hil_calibration(path: Path) -> Path:
    """Write the simulated board's true calibration (sen10724_sim.yaml's board) as a calibration
    YAML at ``path`` for the interface of a --hil run: the conversion plant_node uses."""
    from heli_model_sim.model_params import default_sensor_file
    from heli_msgs_py.sen10724_sim import load_sensor_config

    board, _ = load_sensor_config(default_sensor_file())
    path.parent.mkdir(parents=True, exist_ok=True)
    board.save_yaml(path, header="the simulated board's true calibration (launch_rig --hil)")
    return path


def parser() -> cli.ArgumentParser:
    """launch_rig's options (rig.launch.py's launch arguments are taken from them)."""
    ap = cli.ArgumentParser(prog="launch_rig", description="Run the heli rig closed loop, record it, review it.")
    ap.add_argument("--hardware", action="store_true", help="interface_node (real rig / emulator) instead of plant_node")
    ap.add_argument("--hil", action="store_true",
                    help="firmware in the loop (implies --hardware): hil_node runs the plant and the rig's firmware in simavr")
    ap.add_argument("--link", default="", help="hardware: serial device of the interface (e.g. the emulator's pty link; "
                                               "--hil: where hil_node puts its pty, default DIR/hil_tty)")
    ap.add_argument("--link-param", default="serial.port", help="hardware: interface_node parameter that takes --link")
    ap.add_argument("--duration", type=float, default=60.0, help="scenario length, s of sim time (wall time on hardware)")
    ap.add_argument("--out", default="", help="run folder (bag/, report/, logs/); default runs/rig_<date>_<time>")
    ap.add_argument("--realtime", action="store_true", help="plant paced in real time instead of lockstep")
    ap.add_argument("--rtf", type=float, default=1.0, help="real-time factor with --realtime")
    ap.add_argument("--gains", choices=("tuned", "thesis"), default="tuned",
                    help="PID gains: thesis = table 4.6 (heli_controller pid.yaml); tuned = pid.yaml + pid_tuned.yaml (default)")
    ap.add_argument("--controller", default="", help=controller_help())
    ap.add_argument("--profile", default="", help="pid_node reference.profile (default from sim_pid.yaml: fig_4_13)")
    ap.add_argument("--excitation", default="", help="pid_node excitation.profile (doublet, 3211, multisine, chirp) on a hover reference")
    ap.add_argument("--model-file", default="", help="simulation, --hil: plant model YAML (belt_cpx.yaml schema, e.g. sysid's model.yaml)")
    ap.add_argument("--set", action="append", metavar="NODE:NAME:=VALUE", help="extra parameter for one node (repeatable)")
    ap.add_argument("--params-file", action="append", default=[], metavar="FILE",
                    help="params file of the controller (/heli/pid: or /**: -> ros__parameters, param dump's form, e.g. "
                         "tune's gains.yaml), applied after --gains and before --set (repeatable; checked before the start)")
    ap.add_argument("--spec", default="", metavar="FILE",
                    help="performance spec for the review (heli_bringup.perf_spec; share/heli_bringup/config/"
                         "spec_default.yaml): one check per axis on every reference step")
    ap.add_argument("--joints", action="store_true", help="gimbal joint pots (issue 23): the plant's simulated pots "
                    "(plant joint_fields 3), on hardware / --hil the interface reads 3 ADC fields (serial.joint_fields 3)")
    ap.add_argument("--joints-calibration", default="", metavar="FILE",
                    help="--joints with this joints.* params file (the output of `calibrate joints`) for the sensor source "
                    "(interface_node; plant_node: the calibration of its simulated pots)")
    ap.add_argument("--joint-aiding", action="store_true", help="--joints and the estimator's joint aiding on "
                    "(cekf estimator.joint_aiding:=true, with --joints-calibration's joints.chain and joints.mount_rpy; "
                    "the review then says the joint reference is not independent)")
    ap.add_argument("--live", action="store_true", help="also start live_view: Foxglove WebSocket on ws://127.0.0.1:8765")
    ap.add_argument("--no-review", action="store_true", help="do not run the review at the end")
    ap.add_argument("--part", choices=("rig", "station"), default="",
                    help="start one half of a graph split over two machines (--split; the same ROS_DOMAIN_ID, set by you, "
                         "on both; your environment's discovery range is kept: README, 'Two machines')")
    ap.add_argument("--split", choices=split.SPLITS, default="interface",
                    help="with --part: interface = the plant (hardware: the interface) alone on the rig; the estimator, "
                         "controller, recorder (and live view) on the station, which runs the review. loop = the source, "
                         "estimator, controller and a recorder on the rig (its own review); a recorder, the review and the "
                         "live view on the station")
    ap.add_argument("--graph", default="", metavar="NAME",
                    help="with --part: the graph's name, the same on both halves; a half of another name in the domain is "
                         "refused (default heli-d<ROS_DOMAIN_ID>-<split>)")
    ap.add_argument("--check", action="store_true",
                    help="exit 1 if the review fails a check (as review --check); not after Ctrl-C / SIGTERM")
    ap.add_argument("--startup-timeout", type=float, default=60.0, help="wall s for the nodes to come up")
    ap.add_argument("--stall-timeout", type=float, default=30.0, help="wall s without /clock progress before giving up")
    ap.add_argument("--discovery-window", type=float, default=3.0,
                    help="wall s to look for another graph's nodes in the domain before starting, when other DDS "
                         "participants run in it (refuse if one answers)")
    ap.add_argument("--on-error", choices=("stop", "report"), default="stop",
                    help="a node's ERROR in /diagnostics while the loop runs (or from before it, still there "
                         f"{STARTUP_ERROR_GRACE_S:g} s after its start): stop the run (default) or report it and go "
                         "on; either way the run exits 1")
    ap.add_argument("--cpu-latency-us", type=int, default=0, metavar="US",
                    help="hold a PM QoS CPU wake-up latency request of US microseconds for the run (/dev/cpu_dma_latency; "
                         "default 0 = CPUs poll instead of idling: every hop of the loop wakes sooner); -1 = leave the "
                         "CPUs' idle states alone. Refused (no write access) = a warning, the run goes on")
    ap.add_argument("--nice", type=int, default=0, metavar="N",
                    help="start the nodes at nice N (-20..19; < 0 needs CAP_SYS_NICE, refused = default priority): "
                         "a real-time run on a shared machine (bench_hil)")
    return ap


def parse(argv: list[str] | None) -> argparse.Namespace:
    """Command-line options."""
    ap = parser()
    a = ap.parse_args(argv)
    if not -20 <= a.nice <= 19:
        ap.error(f"--nice {a.nice}: must be in -20..19")
    a.hardware = a.hardware or a.hil
    a.joints = a.joints or a.joint_aiding or bool(a.joints_calibration)
    return a


def cpu_latency_request(us: int, device: Path = PM_QOS_DEVICE) -> CpuLatencyRequest | None:
    """The held request for ``--cpu-latency-us`` (None when not asked for or refused: said why)."""
    if us < 0:
        return None
    req = CpuLatencyRequest(us, device)
    try:
        req.open()
    except OSError as e:
        print(f"[launch_rig] warning: CPU latency request of {us} us not held ({e}); running without it", flush=True)
        return None
    print(f"[launch_rig] holding a CPU wake-up latency request of {us} us ({req.device}) for the run", flush=True)
    return req


def run_dir(out: str) -> Path:
    """The run folder (absolute): ``out``, or runs/rig_<date>_<time> under the current directory."""
    return (Path(out) if out else Path("runs") / _dt.datetime.now().strftime("rig_%Y%m%d_%H%M%S")).resolve()


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code: 0 done or stopped by SIGINT/SIGTERM, 1 a node died,
    failed or reported ERROR (or the loop stalled), 2 bad options or input files (one line,
    nothing started; heli_msgs_py.cli), 3 refused (the domain already has a graph)."""
    a = parse(argv)
    return cli.guard("launch_rig", a.debug, lambda: _main(a))


def _main(a: argparse.Namespace) -> int:
    out = run_dir(a.out)
    bag, logs, report = out / "bag", out / "logs", out / "report"
    if bag.exists():
        raise cli.InputError(f"{bag} exists: choose another --out")
    hover = check_inputs(a)
    if a.part and not os.environ.get("ROS_DOMAIN_ID", "").strip():
        raise cli.InputError("--part: set ROS_DOMAIN_ID, the same on both halves")
    if a.graph and not a.part:
        raise cli.InputError("--graph: only with --part (the name the two halves of one graph share)")
    if a.graph and (why := split.check_graph_name(a.graph)):
        raise cli.InputError(why)
    domain = pick_domain_id()
    graph_name = (a.graph or split.default_graph_name(domain, a.split)) if a.part else ""
    env = ros_env(domain, keep_range=bool(a.part))
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION",
                                           "RMW_FASTRTPS_PUBLICATION_MODE", dds.PROFILES_ENV)})
    nodes, src = graph(a, bag, hover)
    part_src: NodeSpec | None = src
    if a.part:
        nodes, part_src = split_graph(a, nodes, src)
    elif "start_clock_subscribers" in src.params:  # + this launcher's watcher (its progress lines and the
        # end after --duration s of sim): a lockstep run of a few wall s could end before it matched /clock
        src.params["start_clock_subscribers"] = str(int(src.params["start_clock_subscribers"]) + 1)
    rec_name = next((n.name for n in nodes if n.name.startswith(T.RECORDER_NODE)), T.RECORDER_NODE)
    lock = DomainLock(domain, part=a.part)
    held_by = lock.acquire()
    if held_by:
        print(f"[launch_rig] refused: {held_by}; stop that run or choose another ROS_DOMAIN_ID", file=sys.stderr, flush=True)
        return 3

    interrupted = ""

    def on_signal(sig, _frm):
        nonlocal interrupted
        interrupted = interrupted or signal.Signals(sig).name

    old_int = signal.signal(signal.SIGINT, on_signal)
    old_term = signal.signal(signal.SIGTERM, on_signal)
    # other DDS participants in the domain on this host (instant; LOCALHOST discovery: there
    # are no others): only then is there a graph to look for
    others = participants_in_domain(domain)
    watcher = Watcher(split.launcher_node(a.part), {"graph": graph_name, "split": a.split, "part": a.part} if a.part else None,
                      rec_name if any(n.name == rec_name for n in nodes) else None)
    try:  # a half: the other machine's participants are not on this one's loopback, so always look
        half = HalfOf(split.half_nodes(split.other_part(a.part), a.split), split.launcher_node(split.other_part(a.part)),
                      (graph_name, a.split)) if a.part else None
        other = watcher.live_graph(a.discovery_window, half=half) if others or a.part else []
    except BaseException:
        watcher.close()
        raise
    if other:
        watcher.close()
        lock.release()
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
        print(f"[launch_rig] refused: ROS_DOMAIN_ID={domain} already has a running graph ({', '.join(other)}); "
              "stop it or choose another ROS_DOMAIN_ID", file=sys.stderr, flush=True)
        return 3
    logs.mkdir(parents=True, exist_ok=True)
    kind = "firmware in the loop" if a.hil else "hardware" if a.hardware else "simulation"
    half = f" ({a.part} half of --split {a.split}, graph {graph_name})" if a.part else ""
    print(f"[launch_rig] {kind} run{half}, ROS_DOMAIN_ID={domain} ({env['ROS_AUTOMATIC_DISCOVERY_RANGE']}), out {out}", flush=True)
    latency_req = cpu_latency_request(a.cpu_latency_us)
    running: list[Running] = []
    failure = ""
    t_wall0 = time.monotonic()
    try:
        for spec in nodes:
            running.append(start(spec, env, logs, a.nice))
        ready = {(T.absolute(T.IMU_RAW), T.ESTIMATOR_NODE), (T.absolute(T.ATTITUDE), T.CONTROLLER_NODE),
                 (T.absolute(T.IMU_RAW), rec_name), (T.absolute(T.ACTUATOR_CMD), rec_name)}
        if a.hil:  # ground truth from the first sample on
            ready.add((T.absolute(T.IMU_RAW), T.HIL_NODE))
        if a.part:  # a half waits for its own nodes (the plant's start_subscribers wait for the station's)
            ready = {(t, n) for t, n in ready if n in {s.name for s in nodes}}
        deadline = time.monotonic() + a.startup_timeout
        while not failure and not interrupted:
            failure = _dead(running)
            missing = [f"{n} on {t}" for t, n in ready if not watcher.subscribed(t, n)]
            if not missing:
                break
            if time.monotonic() > deadline:
                failure = f"nodes not up after {a.startup_timeout:.0f} s: missing subscriptions {missing}"
            time.sleep(0.05)
        if not failure and not interrupted:
            for spec in nodes:
                if spec.name == T.LIVE_VIEW_NODE:
                    hint = "" if a.realtime or a.hardware else "; a lockstep run is over in seconds: --realtime to watch it"
                    print(f"[launch_rig] live view: {live_url(spec)} (Foxglove: Open connection, Foxglove WebSocket; "
                          f"layout src/heli_bringup/foxglove/heli_rig_layout.json){hint}", flush=True)
            if part_src is not None:
                if a.part and "start_subscribers" in part_src.params:
                    start_after_readers(part_src, watcher)
                running.append(start(part_src, env, logs, a.nice))
            t_wall0 = time.monotonic()
            failure = _run_until_done(a, watcher, running, lambda: interrupted)
    finally:
        sim_s = watcher.sim_elapsed()
        wall_s = time.monotonic() - t_wall0
        loop_speed = watcher.loop_speed()
        cpu = {r.spec.name: cpu_seconds(r.popen.pid) for r in running}
        loop_cpu = loop_cpu_per_sample(cpu, watcher.cpu_at_loop, None if sim_s is None else sim_s - watcher.sim_at_cpu,
                                       LOOP_SAMPLE_PERIOD_S)
        if interrupted:
            print(f"[launch_rig] {interrupted}: stopping the graph", flush=True)
        order = ([T.PLANT_NODE, T.CONTROLLER_NODE, T.ESTIMATOR_NODE] if not a.hardware
                 else [T.CONTROLLER_NODE, T.ESTIMATOR_NODE, T.INTERFACE_NODE, T.HIL_NODE]) + [T.LIVE_VIEW_NODE, rec_name]
        by_name = {r.spec.name: r for r in running}
        for name in order:
            r = by_name.get(name)
            if r is not None:
                exited = r.popen.poll() is not None
                rc = stop(r)
                print(f"[launch_rig] {'had exited' if exited else 'stopped'} {name}: exit code {rc}", flush=True)
                if rc != 0 and not failure:
                    why = r.cause()
                    failure = f"node {name} exited with {rc} when stopped{': ' + why if why else ''}; log {r.log}:\n{r.tail()}"
        note = finish_after_recorder(bag)  # repairs a bag the recorder could not close
        if note:
            print(f"[launch_rig] {note}", flush=True)
        watcher.close()
        if latency_req is not None:
            latency_req.close()
        lock.release()
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
    if sim_s is not None and not a.hardware:
        print(f"[launch_rig] ran {sim_s:.2f} s of sim time in {wall_s:.2f} s wall ({sim_s / max(wall_s, 1e-9):.2f}x real time)", flush=True)
        if loop_speed:
            print(f"[launch_rig] loop speed (sim s per wall s while samples flow, start-up excluded): {loop_speed:.2f}x real time",
                  flush=True)
    print("[launch_rig] CPU s per node: " + ", ".join(f"{k} {v:.1f}" for k, v in cpu.items() if v is not None), flush=True)
    if loop_cpu:
        print("[launch_rig] loop CPU per node (start-up excluded): "
              + ", ".join(f"{k} {us:.0f} us/sample" for k, us in loop_cpu.items()), flush=True)
    if failure:
        print(f"[launch_rig] FAILED: {failure}", file=sys.stderr, flush=True)
    rc = 1 if failure else 0
    if not a.no_review and (bag / f"{bag.name}.mcap").exists():
        from heli_bringup.review import review, unwritten_lines, verdict_lines

        res = review(bag, report, spec=getattr(a, "spec_loaded", None))
        for line in verdict_lines(res) + unwritten_lines(res):
            print(line, flush=True)
        if res.get("unwritten"):  # a full disk: the verdict above is all there is of the report
            print(f"[launch_rig] report incomplete: {len(res['unwritten'])} output(s) of {report} not written "
                  "(the verdict above is the review)", file=sys.stderr, flush=True)
            rc = 1
        else:
            print(f"[launch_rig] report: {report / 'summary.md'}", flush=True)
        why = review_failure(res["checks"]) if a.check and not interrupted else ""
        if why:
            print(f"[launch_rig] FAILED (--check): {why}", file=sys.stderr, flush=True)
            rc = 1
    print(f"[launch_rig] bag: {bag}  logs: {logs}", flush=True)
    return rc


def live_url(spec: NodeSpec) -> str:
    """ws://HOST:PORT that live_view ``spec`` serves: its params files' host/port, then its -p overrides."""
    import yaml

    from heli_bringup import param_io

    vals: dict[str, object] = {"host": "127.0.0.1", "port": 8765}
    for f in spec.params_files:
        with contextlib.suppress(OSError, ValueError, yaml.YAMLError):  # the node reports a bad file itself
            vals.update({k: v for k, v in param_io.load(f.read_text(), T.absolute(spec.name)).items() if k in vals})
    vals.update({k: v for k, v in spec.params.items() if k in vals})
    return f"ws://{vals['host']}:{vals['port']}"


def review_failure(checks: dict[str, bool]) -> str:
    """Why a review fails ``--check`` ('' if every check passed): the failed checks' names."""
    failed = [k for k, ok in checks.items() if not ok]
    if failed:
        return "review checks failed: " + ", ".join(failed)
    return "" if checks else "review ran no check"


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time (s) of a running process, from /proc (None if gone)."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


LOOP_SAMPLE_PERIOD_S = 0.02  # s, the plant's default sample_period (heli_model_sim config/plant.yaml): per-sample CPU figures


def loop_cpu_per_sample(end: dict[str, float | None], start: dict[str, float | None] | None, sim_s: float | None,
                        period_s: float) -> dict[str, float]:
    """CPU us per sample of each node between the launcher's first look at a running loop and
    the scenario's end: ``end``/``start`` CPU s per node, ``sim_s`` sim s run in between at
    ``period_s`` s per sample. {} when not measurable."""
    if not start or not sim_s or sim_s <= 0:
        return {}
    n = sim_s / period_s
    return {k: (v - start[k]) / n * 1e6 for k, v in end.items() if v is not None and start.get(k) is not None}


def _dead(running: list[Running]) -> str:
    """Description of the first node that exited on its own, with its log tail; '' if none."""
    for r in running:
        rc = r.popen.poll()
        if rc is not None and not r.stopping:
            # the process is gone: its log is complete, the cause in it goes in the first line
            why = r.cause()
            return (f"node {r.spec.name} ({r.spec.pkg}/{r.spec.exe}) died with exit code {rc}{': ' + why if why else ''}; "
                    f"log {r.log}:\n{r.tail()}")
    return ""


def _run_until_done(a: argparse.Namespace, w: Watcher, running: list[Running], interrupted) -> str:
    """Wait for the scenario's end; return a failure description or ''.

    On hardware the ``--duration`` wall seconds count from when the interface's imu/data_raw
    publisher is discovered and its link status says its stream started (``stream_held``
    False: it holds the stream until cekf, the recorder and, on --hil, hil_node are matched on
    imu/data_raw, its start_subscribers; DDS matching of the new participant took 0.5-3.3 s
    here), so the recording holds the whole duration.

    A node's ERROR in /diagnostics counts from when the loop runs (first /clock; on hardware
    the interface's publisher); an ERROR from before then counts if it lasts
    ``STARTUP_ERROR_GRACE_S`` past it (heli_bringup.error_watch; the scenario's end waits for
    that): ``--on-error stop`` returns it at once, ``report`` prints it and returns it at the
    scenario's end (an interrupted run too)."""
    t0 = time.monotonic()
    t_hw: float | None = None
    next_report = 10.0
    reported: list[str] = []
    said_waiting = False

    def end() -> str | None:
        """At the scenario's end: the result, or None while a start-up ERROR may still clear."""
        nonlocal said_waiting
        if w.errors.pending(loop_t0, now):
            if not said_waiting:
                said_waiting = True
                print(f"[launch_rig] scenario ended with a status in ERROR since before the loop started: waiting up to "
                      f"{STARTUP_ERROR_GRACE_S:g} s after loop start for it to clear", flush=True)
            return None
        return "; ".join(reported)

    while not interrupted():
        dead = _dead(running)
        if dead:
            return dead
        now = time.monotonic()
        loop_t0 = t_hw if a.hardware else w.loop_wall
        if loop_t0 is not None and w.cpu_at_loop is None:
            w.sim_at_cpu = w.sim_elapsed() or 0.0
            w.cpu_at_loop = {r.spec.name: cpu_seconds(r.popen.pid) for r in running}
        for err in w.errors.due(loop_t0, now) if loop_t0 is not None else ():
            if err in reported:
                continue
            if a.on_error == "stop":
                # a node that reports ERROR and then exits (the recorder on a full disk): name both
                t_err = time.monotonic()
                while not (dead := _dead(running)) and time.monotonic() - t_err < ERROR_EXIT_GRACE_S:
                    time.sleep(0.02)
                return f"{err}; {dead}" if dead else err
            reported.append(err)
            print(f"[launch_rig] {err} (--on-error report: the run goes on, and fails)", flush=True)
        if a.hardware:
            if t_hw is None:
                if w.publishing(T.absolute(T.IMU_RAW), T.INTERFACE_NODE) and w.stream_wall is not None:
                    t_hw = now
                    print(f"[launch_rig] interface publishing after {now - t0:.1f} s (its stream started: "
                          f"imu/data_raw readers matched): {a.duration:.0f} s run starts", flush=True)
                elif now - t0 > a.startup_timeout:
                    what = "publisher" if not w.publishing(T.absolute(T.IMU_RAW), T.INTERFACE_NODE) else "stream (held: readers)"
                    return f"no imu/data_raw {what} from {T.INTERFACE_NODE} after {a.startup_timeout:.0f} s{w.errors.open_now()}"
            elif now - t_hw >= a.duration and (res := end()) is not None:
                return res
        else:
            el = w.sim_elapsed()
            if el is None:
                if now - t0 > a.startup_timeout:
                    return f"no /clock from the plant after {a.startup_timeout:.0f} s{w.errors.open_now()}"
            else:
                if el >= a.duration:
                    if (res := end()) is not None:
                        return res
                elif now - w.clock_wall > a.stall_timeout:
                    return f"sim time stalled at {el:.2f} s for {a.stall_timeout:.0f} s"
                if el >= next_report:
                    print(f"[launch_rig] t = {el:.1f} s sim ({el / max(now - t0, 1e-9):.1f}x real time)", flush=True)
                    next_report += 10.0
        time.sleep(0.02)
    return "; ".join(reported)


if __name__ == "__main__":
    sys.exit(main())
