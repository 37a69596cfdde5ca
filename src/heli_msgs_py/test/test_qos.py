"""The contract's QoS: reliable writers deep enough that a reader stalled for 1 s is resent
every sample (issue 11, the recorder under SIGSTOP); shallow subscriptions."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

from heli_msgs_py import qos

RATE_HZ = 50.0  # sensor rate of the rig
LOCKSTEP_SPEED = 40.0  # sim s per wall s the writer history is sized for (runs go ~15x here)


def test_writer_history_holds_one_second_of_a_fast_lockstep_run():
    p = qos.PUBLISHER_QOS
    assert p.reliability == ReliabilityPolicy.RELIABLE and p.durability == DurabilityPolicy.VOLATILE
    assert p.history == HistoryPolicy.KEEP_LAST  # never blocks the publisher
    assert p.depth >= RATE_HZ * LOCKSTEP_SPEED * 1.0


def test_subscriptions_keep_the_contract_depth():
    for q in (qos.RELIABLE_SUB_QOS, qos.SENSOR_SUB_QOS):
        assert q.history == HistoryPolicy.KEEP_LAST and q.depth == qos.DEPTH == 10
    assert qos.RELIABLE_SUB_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert qos.SENSOR_SUB_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.RELIABLE_SUB_QOS is not qos.PUBLISHER_QOS
