"""Session-wide ROS settings and the node-test fixtures (see harness.py)."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
import twohost

from harness import Procs, RosProbe, pick_domain_id

# Set before anything imports rclpy: loopback-only discovery and a free domain per session.
DOMAIN_ID = int(os.environ.get("HELI_TEST_DOMAIN_ID") or pick_domain_id())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
os.environ["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"


def pytest_report_header(config: pytest.Config) -> str:
    return f"ROS_DOMAIN_ID={DOMAIN_ID} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Iterator[pytest.TestReport]:
    rep = yield
    setattr(item, f"rep_{rep.when}", rep)
    return rep


@pytest.fixture
def procs(request: pytest.FixtureRequest, tmp_path) -> Iterator[Procs]:
    """Start real processes; all are stopped at teardown, logs shown on failure."""
    group = Procs(domain_id=DOMAIN_ID, log_dir=tmp_path)
    try:
        yield group
    finally:
        group.stop_all()
        rep = getattr(request.node, "rep_call", None)
        if rep is not None and rep.failed:
            print("\n===== process logs =====\n" + group.logs())


@pytest.fixture
def probe() -> Iterator[RosProbe]:
    """An rclpy node in the test process (own context), namespace /heli."""
    p = RosProbe()
    try:
        yield p
    finally:
        p.close()


@pytest.fixture(scope="session")
def _stale_two_host_namespaces() -> list[str]:
    """Once per session, before the first two-host test: delete namespaces of crashed runs."""
    try:
        return twohost.remove_stale()
    except twohost.NetnsError as e:
        pytest.fail(str(e), pytrace=False)


@pytest.fixture
def two_hosts(request: pytest.FixtureRequest, tmp_path, _stale_two_host_namespaces) -> Iterator[twohost.TwoHosts]:
    """A rig and a station namespace joined by a veth (tests/twohost.py); removed at teardown.

    Fails (never skips) when `ip netns` is not permitted: the suite runs as root."""
    th = twohost.TwoHosts(tmp_path, domain_id=pick_domain_id())
    try:
        try:
            th.up()
        except twohost.NetnsError as e:
            pytest.fail(str(e), pytrace=False)
        yield th
    finally:
        th.close()
        rep = getattr(request.node, "rep_call", None)
        if rep is not None and rep.failed:
            print("\n===== process logs (two hosts) =====\n" + th.procs.logs())
