"""shell_kit.ReaderWait: a start held until publishers have their matched readers (pure: any
object with get_subscription_count stands in for an rclpy publisher)."""

from __future__ import annotations

import time

from heli_msgs_py.shell_kit import ReaderWait


class Pub:
    def __init__(self, n: int = 0) -> None:
        self.n = n

    def get_subscription_count(self) -> int:
        return self.n


def test_the_wait_ends_when_every_publisher_has_its_readers():
    imu, joints = Pub(), Pub()
    w = ReaderWait([("imu/data_raw", imu, 2), ("joint_states", joints, 1)])
    assert w.waiting and w.poll(10.0) == "" and w.text() == "0 of 2 imu/data_raw readers, 0 of 1 joint_states readers"
    imu.n = 2
    assert w.poll(10.0) == ""  # joint_states not yet
    joints.n = 1
    assert w.poll(10.0) == "matched" and not w.waiting and w.held_s() == 0.0
    assert w.poll(10.0) == ""  # said once


def test_nothing_asked_for_is_no_wait_and_zeros_are_left_out():
    assert not ReaderWait([("imu/data_raw", Pub(), 0)]).waiting
    w = ReaderWait([("imu/data_raw", Pub(), 0), ("joint_states", Pub(), 1)])
    assert w.waiting and w.text() == "0 of 1 joint_states readers"


def test_the_timeout_is_reported_once_and_the_wait_goes_on():
    p = Pub()
    w = ReaderWait([("ground_truth", p, 1)])
    deadline = time.monotonic() + 5.0
    while w.held_s() <= 0.001 and time.monotonic() < deadline:
        pass  # a wait of over 1 ms of wall time
    assert w.poll(0.001) == "timeout" and w.timed_out
    assert w.poll(0.001) == "" and w.waiting
    p.n = 1
    assert w.poll(0.001) == "matched"
