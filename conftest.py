"""The repository's root conftest: pytest loads it first in every session, whoever starts it
(scripts/test.sh, `colcon test` in any package, a bare `python -m pytest`), so the DDS rule of
these machines (DESIGN.md "DDS on these machines") holds before any test module imports rclpy or
creates a node: loopback-only discovery, Fast DDS, and a ROS domain of this session
(HELI_TEST_DOMAIN_ID, which scripts/test.sh sets, else a free one). tests/conftest.py picks its
own for the node tests in the same way.
"""

from __future__ import annotations

import os

from heli_msgs_py import dds

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = str(int(os.environ.get("HELI_TEST_DOMAIN_ID") or dds.free_domain_id()))
os.environ["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
