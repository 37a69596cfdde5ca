"""DDS environment rules: loopback discovery, a free per-run domain id."""

import random
import socket

from heli_msgs_py import dds


def test_ros_env_forces_loopback_and_domain():
    env = dds.ros_env(42, base={"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "PATH": "/bin"}, extra={"X": "1"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == "42" and env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert env["PATH"] == "/bin" and env["X"] == "1"
    assert env["RMW_FASTRTPS_PUBLICATION_MODE"] == "SYNCHRONOUS"
    mine = dds.ros_env(42, base={"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"})
    assert mine["RMW_FASTRTPS_PUBLICATION_MODE"] == "ASYNCHRONOUS"  # a user's choice is kept
    assert env[dds.PROFILES_ENV] == str(dds.profiles_file())
    assert dds.ros_env(42, base={dds.PROFILES_ENV: "/my/profiles.xml"})[dds.PROFILES_ENV] == "/my/profiles.xml"


def test_the_fastdds_profile_is_a_default_writer_profile():
    """The file every process loads parses, and only tunes what ROS QoS does not set (writer timings; a
    reliability or history element here would be overridden by the node's QoS anyway)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(dds.profiles_file()).getroot()
    ns = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    (w,) = root.findall("p:data_writer", ns)
    assert w.get("is_default_profile") == "true"
    nack = w.find("p:times/p:nackSupressionDuration", ns)
    assert int(nack.find("p:sec", ns).text) == 0 and 0 < int(nack.find("p:nanosec", ns).text) <= 20_000_000
    # a stalled reader learns what to ask again within 100 ms (Fast DDS's default 3 s outlasted a 29x run)
    hb = w.find("p:times/p:heartbeatPeriod", ns)
    assert int(hb.find("p:sec", ns).text) == 0 and 0 < int(hb.find("p:nanosec", ns).text) <= 100_000_000
    assert w.find("p:qos", ns) is None and root.find("p:data_reader", ns) is None


def test_domain_id_from_environment_or_free():
    assert dds.domain_id({"ROS_DOMAIN_ID": "17"}) == 17
    assert dds.domain_id({}) in dds.DOMAIN_RANGE


def test_a_busy_domain_is_skipped():
    rng = random.Random(3)
    first = dds.free_domain_id(random.Random(3))
    port = 7400 + 250 * first + 10
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    try:
        assert not dds.domain_port_free(first)
        assert dds.free_domain_id(rng) != first
    finally:
        s.close()
