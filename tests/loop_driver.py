"""The test plays the rest of the loop for cekf_node / pid_node: /clock, imu + mag or attitude
from the test's own rclpy probe (an independent source, not the project's plant), and it
collects what the node under test answers. Used by tests/faults/test_faults_loop_*.py."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, MagneticField

from harness import RosProbe, wait_for
from heli_msgs_py import convert, topics
from heli_msgs_py import diagnostics as diag
from heli_msgs_py.quaternion import from_euler_zyx
from heli_msgs_py.timeutil import ns_to_stamp, stamp_to_ns

S = 1_000_000_000
TS = 20_000_000  # 50 Hz, ns
G = (0.0, 0.0, 9.80665)  # specific force at rest, FLU (m/s^2)
M = (0.0, 2.1e-5, -0.8e-5)  # earth field in the body frame at rest (T)


class Driver:
    """/clock + the node's inputs from the probe; the node's outputs and /diagnostics collected."""

    def __init__(self, probe: RosProbe, node_name: str, answer_type: type, answer_topic: str) -> None:
        self.probe = probe
        self.node_name = node_name  # e.g. "pid": /diagnostics statuses named "<node_name>: ..."
        self.clock = probe.publisher(Clock, topics.CLOCK)
        self.answers = probe.collect(answer_type, answer_topic)
        self.diag = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
        self.t = 100 * S  # ns of sim time

    def tick(self, ns: int | None = None) -> bool:
        """Publish /clock = ns (default: the current t). Returns False (for wait_for lambdas)."""
        if ns is not None:
            self.t = ns
        self.clock.publish(Clock(clock=ns_to_stamp(self.t)))
        return False

    def answer(self, stamp_ns: int) -> Any:
        """The node's output message stamped ``stamp_ns``, if it came."""
        with self.probe.lock:
            return next((m for m in self.answers if stamp_to_ns(m.header.stamp) == stamp_ns), None)

    def answered(self) -> list[int]:
        """Stamps of every output so far (arrival order)."""
        with self.probe.lock:
            return [stamp_to_ns(m.header.stamp) for m in self.answers]

    def statuses(self) -> list[Any]:
        """This node's DiagnosticStatus messages so far (arrival order)."""
        with self.probe.lock:
            return [st for d in self.diag for st in d.status if st.name.startswith(f"{self.node_name}:")]

    def last_diag(self) -> dict[str, str]:
        """Key/values of this node's latest status ({} before the first)."""
        sts = self.statuses()
        return diag.values_of(sts[-1]) if sts else {}

    def count(self, key: str) -> int:
        """A counter of the latest status (0 if absent)."""
        return int(self.last_diag().get(key, 0))

    def wait_diag(self, cond: Any, timeout: float, what: str, tick: bool = True) -> Any:
        """Wait for a status of this node for which ``cond(status)`` holds (the clock keeps ticking)."""

        def find():
            if tick:
                self.tick()
            return next((st for st in reversed(self.statuses()) if cond(st)), None)

        return wait_for(find, timeout, what, poll=0.02)


def _int(lv: Any) -> int:
    return int.from_bytes(lv, "little") if isinstance(lv, bytes) else int(lv)


def level(st: Any) -> int:
    """DiagnosticStatus level as an int (compare with OK, WARN, ERROR below)."""
    return _int(st.level)


OK, WARN, ERROR = _int(diag.OK), _int(diag.WARN), _int(diag.ERROR)


class AttitudeDriver(Driver):
    """For pid_node: attitude in, actuator_cmd out."""

    def __init__(self, probe: RosProbe) -> None:
        super().__init__(probe, topics.CONTROLLER_NODE, JointState, topics.ACTUATOR_CMD)
        self.att = probe.publisher(QuaternionStamped, topics.ATTITUDE)

    def ready(self) -> None:
        """Wait until pid_node subscribes attitude and publishes actuator_cmd, then for a first command."""
        wait_for(lambda: self.att.get_subscription_count() > 0 and self.answers_matched(), 20.0, "pid_node matched")

        def warm():
            self.t += TS
            self.tick()
            self.attitude(self.t)
            return self.answer(self.t - TS) or self.answer(self.t)

        wait_for(warm, 20.0, "first actuator_cmd")

    def answers_matched(self) -> bool:
        return self.probe.node.count_publishers(topics.absolute(topics.ACTUATOR_CMD)) > 0

    def attitude(self, stamp_ns: int, roll: float = 0.0) -> None:
        self.att.publish(quaternion_stamped(stamp_ns, roll))

    def sample(self, roll: float = 0.0, timeout: float = 10.0) -> Any:
        """Next sample: /clock k, attitude stamped k; returns the command answering it."""
        self.t += TS
        self.tick()
        self.attitude(self.t, roll)
        t = self.t
        return wait_for(lambda: self.answer(t), timeout, f"actuator_cmd stamped {t * 1e-9:.3f} s")


def quaternion_stamped(stamp_ns: int, roll: float = 0.0) -> QuaternionStamped:
    return convert.quaternion_stamped(stamp_ns, from_euler_zyx(roll, 0.0, 0.0), "rig_initial")


class ImuDriver(Driver):
    """For cekf_node: imu/data_raw + imu/mag in, attitude out."""

    def __init__(self, probe: RosProbe) -> None:
        super().__init__(probe, topics.ESTIMATOR_NODE, QuaternionStamped, topics.ATTITUDE)
        self.imu = probe.publisher(Imu, topics.IMU_RAW)
        self.mag = probe.publisher(MagneticField, topics.MAG)

    def ready(self) -> None:
        """Wait until cekf_node is matched both ways and answers a sample."""
        wait_for(
            lambda: self.imu.get_subscription_count() > 0
            and self.mag.get_subscription_count() > 0
            and self.probe.node.count_publishers(topics.absolute(topics.ATTITUDE)) > 0,
            20.0,
            "cekf_node matched",
        )

        def warm():
            self.t += TS
            self.tick()
            self.send(self.t)
            return self.answer(self.t - TS) or self.answer(self.t)

        wait_for(warm, 20.0, "first attitude")

    def send(self, stamp_ns: int, gyro: Sequence[float] = (0.0, 0.0, 0.0), mag_stamp_ns: int | None = None) -> None:
        """mag then imu (the plant's order); the mag stamped ``mag_stamp_ns`` (default: the same)."""
        ms = stamp_ns if mag_stamp_ns is None else mag_stamp_ns
        self.mag.publish(convert.mag_msg(ms, M, "imu_link"))
        self.imu.publish(convert.imu_msg(stamp_ns, gyro, G, "imu_link"))

    def sample(self, timeout: float = 10.0) -> Any:
        """Next sample: /clock k, mag + imu stamped k; returns the attitude answering it."""
        self.t += TS
        self.tick()
        self.send(self.t)
        t = self.t
        return wait_for(lambda: self.answer(t), timeout, f"attitude stamped {t * 1e-9:.3f} s")
