"""DDS rules of these machines (DESIGN.md, 'DDS on these machines'), in one place.

Every ROS process we start gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a
``ROS_DOMAIN_ID`` of its own run, so discovery and data stay on 127.0.0.1 and parallel
runs never cross-talk; synchronous publication (lower loop latency, measured in
bench/bench_bringup.py) and the Fast DDS profile of :data:`PROFILES_FILE` (writer timings ROS QoS
does not set: less CPU per message, a stalled reader's repair in time) unless the environment says otherwise. Pure Python (no
rclpy): usable before rclpy is imported.
"""

from __future__ import annotations

import os
import random
import socket
import time
from collections.abc import Mapping
from pathlib import Path

DOMAIN_RANGE = range(1, 101)  # ids whose ports never collide with the ephemeral range
PUBLICATION_MODE = "SYNCHRONOUS"  # RMW_FASTRTPS_PUBLICATION_MODE of our processes (see ros_env)
PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"  # Fast DDS 2.x reads its default profiles from this file
PROFILES_FILE = "fastdds_profiles.xml"  # heli_msgs_py/config (installed to share/heli_msgs_py/config)


def profiles_file() -> Path:
    """The rig's Fast DDS profile (config/fastdds_profiles.xml: why each setting): the source
    tree's copy beside this package, else the installed share/heli_msgs_py/config one."""
    here = Path(__file__).resolve().parents[1] / "config" / PROFILES_FILE
    if here.exists():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("heli_msgs_py")) / "config" / PROFILES_FILE
    except Exception:  # noqa: BLE001 - no ament index: the source path (Fast DDS warns if it is missing)
        return here


def unicast_port(domain: int, participant: int = 0) -> int:
    """Fast DDS metatraffic unicast port of participant ``participant`` in ``domain``
    (RTPS well-known ports: PB 7400 + DG 250 * domain + d1 10 + PG 2 * participant)."""
    return 7400 + 250 * int(domain) + 10 + 2 * participant


def udp_port_free(port: int) -> bool:
    """True if UDP ``port`` is free on loopback (bound and released at once)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def domain_port_free(domain: int) -> bool:
    """True if the discovery unicast port of participant 0 in ``domain`` is free on loopback."""
    return udp_port_free(unicast_port(domain))


def free_domain_id(rng: random.Random | None = None) -> int:
    """A ROS_DOMAIN_ID in 1..100 whose discovery port nobody on this machine uses."""
    ids = list(DOMAIN_RANGE)
    (rng or random.Random(os.getpid() ^ time.time_ns())).shuffle(ids)
    for d in ids:
        if domain_port_free(d):
            return d
    raise RuntimeError("no free ROS domain id in 1..100")


def domain_id(environ: Mapping[str, str] = os.environ) -> int:
    """ROS_DOMAIN_ID from the environment if set, else a free one."""
    env = environ.get("ROS_DOMAIN_ID", "").strip()
    return int(env) if env else free_domain_id()


def ros_env(domain: int, base: Mapping[str, str] = os.environ, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a ROS child process: loopback discovery, ``domain``, Fast DDS, unbuffered."""
    env = dict(base)
    env.update(
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_DOMAIN_ID=str(domain),
        RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
        PYTHONUNBUFFERED="1",
    )
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    # the publishing thread sends (rmw_fastrtps' default, ASYNCHRONOUS, hands every sample to
    # a sender thread: one more wake-up per message on the loop's path); a user's choice stays
    env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", PUBLICATION_MODE)
    # writer timings (config/fastdds_profiles.xml: a reliable writer's per-sample NACK-suppression
    # timer woke its process once per reader of every message; a 100 ms heartbeat so that a stalled
    # reader is resent what it missed in time); a user's own profile file stays
    env.setdefault(PROFILES_ENV, str(profiles_file()))
    if extra:
        env.update(extra)
    return env


if __name__ == "__main__":  # scripts/env.sh: print a free domain id (--profiles: the profile file)
    import sys

    print(profiles_file() if sys.argv[1:] == ["--profiles"] else free_domain_id())
