"""QoS profiles of the contract (DESIGN.md: publishers RELIABLE, keep-last 10)."""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

DEPTH = 10

# Every publisher of the graph.
PUBLISHER_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=DEPTH,
    durability=DurabilityPolicy.VOLATILE,
)

# Subscribers of control-loop topics (commands, attitude, references): reliable so
# lockstep never loses the command that releases the next sample.
RELIABLE_SUB_QOS = PUBLISHER_QOS

# Subscribers to sensor topics may use best effort (matches a reliable publisher).
SENSOR_SUB_QOS = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST,
    depth=DEPTH,
    durability=DurabilityPolicy.VOLATILE,
)
