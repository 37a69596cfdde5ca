"""QoS profiles of the contract (DESIGN.md: publishers RELIABLE, keep-last).

Writer history: a reliable reader that stalls (the recorder under SIGSTOP, a slow disk, a
loaded machine) is sent the samples it missed again from the writer's history when it
resumes, as long as they are still there. Keep-last ``PUBLISHER_DEPTH`` holds 40 s of sim of a
50 Hz topic (2000 samples): a 1 s stall at ~29x (a quiet machine's lockstep run) is 29 s of it, and
the writers resend the rest within the 11 s (0.38 s wall) left because their heartbeat, which tells
the reader what to ask again, comes every 100 ms (config/fastdds_profiles.xml; Fast DDS's 3 s came
too late: session 8's losses). Measured: bench/bench_recorder_stall.py --stall-sim 30.
Keep-last never blocks the publisher, so a stalled reader never slows the loop.
Readers keep ``DEPTH`` (the recorder sizes its own: queue_depth, heli_bringup recorder_node.py).
"""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from heli_msgs_py import topics

DEPTH = 10  # keep-last depth of the graph's subscriptions
PUBLISHER_DEPTH = 2000  # keep-last depth of every writer (samples resent to a reader that stalled)


def keep_last(reliability: ReliabilityPolicy, depth: int) -> QoSProfile:
    """A volatile keep-last profile of ``depth`` samples (every profile of the graph is one)."""
    return QoSProfile(reliability=reliability, history=HistoryPolicy.KEEP_LAST, depth=depth,
                      durability=DurabilityPolicy.VOLATILE)


# Every publisher of the graph.
PUBLISHER_QOS = keep_last(ReliabilityPolicy.RELIABLE, PUBLISHER_DEPTH)

# Subscribers of control-loop topics (commands, attitude, references): reliable so
# lockstep never loses the command that releases the next sample.
RELIABLE_SUB_QOS = keep_last(ReliabilityPolicy.RELIABLE, DEPTH)

# Subscribers to sensor topics may use best effort (matches a reliable publisher).
SENSOR_SUB_QOS = keep_last(ReliabilityPolicy.BEST_EFFORT, DEPTH)

# The rig link (a graph split over two machines, launch_rig --part; README "Two machines"): a
# station's reader of the rig's topics that only watches (the station's recorder of --split loop,
# recorder reliability:=best_effort) takes them best effort: after a link cut it gets the live
# stream again at once, with the cut as a gap of lost samples, instead of the writers' resend of
# up to PUBLISHER_DEPTH samples per topic over the link.
RIG_LINK = keep_last(ReliabilityPolicy.BEST_EFFORT, DEPTH)


@dataclass(frozen=True)
class LinkTopic:
    """A topic that crosses the rig link in a split graph, at its real-time rate."""

    topic: str  # absolute name
    direction: str  # "rig -> station" or "station -> rig"
    rate_hz: float  # messages per second at real time (bench/bench_two_hosts.py measures it per sim s); 0 = not periodic
    reliability: str  # what its readers across the link take: "reliable" (the loop's own) or "best_effort" (watching)
    run: str = "both"  # "simulation", "hardware" or "both"


def _t(name: str) -> str:
    return topics.absolute(name)


_R2S, _S2R = "rig -> station", "station -> rig"
_SENSORS = (topics.IMU_RAW, topics.MAG)
_TRUTH = (topics.GROUND_TRUTH, topics.GROUND_TRUTH_RATES, topics.ROTOR_STATE)  # the plant's (hil_node: ground truth only)
_LOOP = (topics.ATTITUDE, topics.IMU_DATA, topics.ATTITUDE_RPY, topics.ACTUATOR_CMD, topics.PID_STATE)


def _source(reliability: str) -> tuple[LinkTopic, ...]:
    """The sensor source's topics (the rig's plant, interface or hil_node)."""
    return (*(LinkTopic(_t(n), _R2S, 50.0, reliability) for n in _SENSORS),
            *(LinkTopic(_t(n), _R2S, 50.0, reliability, "simulation") for n in _TRUTH),
            LinkTopic(_t(topics.IMU_RAW_COUNTS), _R2S, 50.0, reliability, "hardware"),
            LinkTopic(_t(topics.JOINT_STATES), _R2S, 50.0, reliability),  # with --joints only
            LinkTopic(topics.CLOCK, _R2S, 10.0, "best_effort", "simulation"))  # lockstep: every 5th sample; realtime 50 Hz


# Which topics cross the rig link, at which rate, per split (launch_rig --split; heli_bringup.split),
# from bench/bench_two_hosts.py's table (lockstep fig. 4.13, per sim s = per s at real time; README
# "Two machines"). --split interface: the loop crosses it (the station's recorder takes the source's
# topics reliable: a cut shorter than PUBLISHER_DEPTH samples is resent; the controller's commands
# go back reliable). --split loop: the station only watches (its recorder with
# reliability best_effort = RIG_LINK); nothing of the loop depends on the link. /diagnostics: each
# node about 1 Hz (the interface 1 Hz); each half reads the other's (its launcher's error watch).
RIG_LINK_TOPICS: dict[str, tuple[LinkTopic, ...]] = {
    "interface": (
        *_source("reliable"),
        LinkTopic(_t(topics.ACTUATOR_CMD), _S2R, 50.0, "reliable"),
        LinkTopic(_t(topics.ATTITUDE_REF), _S2R, 0.0, "reliable"),  # an operator's reference: not periodic
        LinkTopic(topics.DIAGNOSTICS, _R2S, 1.0, "reliable"),
        LinkTopic(topics.DIAGNOSTICS, _S2R, 3.0, "reliable"),
    ),
    "loop": (
        *_source("best_effort"),
        *(LinkTopic(_t(n), _R2S, 50.0, "best_effort") for n in _LOOP),
        LinkTopic(_t(topics.TRIAD_RPY), _R2S, 45.0, "best_effort"),  # the estimator's TRIAD debug: 45 of 50 samples here
        LinkTopic(_t(topics.GYRO_RPY), _R2S, 0.0, "best_effort"),  # gyro-only debug: not published by the default estimator
        LinkTopic(_t(topics.ATTITUDE_REF), _S2R, 0.0, "reliable"),  # an operator's reference from the station
        LinkTopic(topics.DIAGNOSTICS, _R2S, 4.0, "reliable"),  # the station launcher's error watch
        LinkTopic(topics.DIAGNOSTICS, _S2R, 1.0, "reliable"),
    ),
}
# The rig link's Wi-Fi budget: bytes per second on the wire, both ways together (IP/UDP/RTPS headers,
# acknowledgements and discovery included): 2 Mbit/s, a tenth of what a 2.4 GHz 802.11n link
# delivers in a busy lab, so the loop's traffic is never what fills it.
RIG_LINK_BUDGET_BPS = 250_000
