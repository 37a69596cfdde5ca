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


# --- test tiers (docs/CONTRIBUTING.md "Test tiers"): `bash scripts/test.sh --fast` runs the unit tier,
# -m "not node and not slow": no processes. A test that starts one (a ROS node, a CLI, a tool) must
# carry the `node` marker; an unmarked one that tries fails here, naming the command. A test that
# uses the `procs` fixture (tests/conftest.py: it exists to start processes) is marked by that.
import subprocess  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _processes_need_the_node_marker(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    if request.node.get_closest_marker("node") is not None:
        return

    def refuse(self, args, *a, **kw):
        raise AssertionError(f"{request.node.nodeid} starts a process ({args!r:.120}) without @pytest.mark.node "
                             "(the unit tier, scripts/test.sh --fast, runs no processes)")

    monkeypatch.setattr(subprocess.Popen, "_execute_child", refuse)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if "procs" in getattr(item, "fixturenames", ()) and item.get_closest_marker("node") is None:
            item.add_marker(pytest.mark.node)
