"""QoS profiles of the contract (DESIGN.md: publishers RELIABLE, keep-last).

Writer history: a reliable reader that stalls (the recorder under SIGSTOP, a slow disk, a
loaded machine) is sent the samples it missed again from the writer's history when it
resumes, as long as they are still there. Keep-last ``PUBLISHER_DEPTH`` holds 1 s of a
50 Hz topic in a lockstep run up to 40x faster than real time (2000 samples; a run goes
~15x here), so a 1 s stall of the recorder loses nothing (bench/bench_recorder_stall.py).
Keep-last never blocks the publisher, so a stalled reader never slows the loop.
Readers keep ``DEPTH`` (the recorder sizes its own, heli_bringup recorder.yaml).
"""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

DEPTH = 10  # keep-last depth of the graph's subscriptions
PUBLISHER_DEPTH = 2000  # keep-last depth of every writer (samples resent to a reader that stalled)

# Every publisher of the graph.
PUBLISHER_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=PUBLISHER_DEPTH,
    durability=DurabilityPolicy.VOLATILE,
)

# Subscribers of control-loop topics (commands, attitude, references): reliable so
# lockstep never loses the command that releases the next sample.
RELIABLE_SUB_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=DEPTH,
    durability=DurabilityPolicy.VOLATILE,
)

# Subscribers to sensor topics may use best effort (matches a reliable publisher).
SENSOR_SUB_QOS = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST,
    depth=DEPTH,
    durability=DurabilityPolicy.VOLATILE,
)

# The rig link (a graph split over two machines, launch_rig --part; README "Two machines"): a
# station's reader of the rig's topics that only watches (the station's recorder of --split loop,
# recorder reliability:=best_effort) takes them best effort: after a link cut it gets the live
# stream again at once, with the cut as a gap of lost samples, instead of the writers' resend of
# up to PUBLISHER_DEPTH samples per topic over the link.
RIG_LINK = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST,
    depth=DEPTH,
    durability=DurabilityPolicy.VOLATILE,
)
