"""live_view_channels: channel table, subscription interest, parameter names and values."""

from __future__ import annotations

import math

import pytest

from heli_bringup import bagio
from heli_bringup import live_view_channels as C


def test_every_contract_topic_but_clock_is_a_channel_with_its_full_definition():
    chans = {c.topic: c for c in C.contract_channels()}
    assert "/clock" not in chans and "/diagnostics" in chans and "/heli/attitude" in chans
    att = chans["/heli/attitude"]
    assert att.msgtype == "geometry_msgs/msg/QuaternionStamped"
    # the definition the recorder stores: the type's fields, then each nested type after a separator
    assert att.schema.startswith("std_msgs/Header header\ngeometry_msgs/Quaternion quaternion\n")
    assert "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec" in att.schema
    assert att.schema == bagio.typestore().generate_msgdef(att.msgtype, ros_version=2)[0]


def test_bridged_selection():
    assert C.bridged("/heli/foo/bar") and C.bridged("/diagnostics")
    assert not C.bridged("/clock") and not C.bridged("/rosout") and not C.bridged("/helicopter")
    assert C.spec("/heli/x", "no_pkg/msg/Nothing") is None
    assert C.spec("/other", "std_msgs/msg/String") is None


def test_interest_counts_clients_and_the_scene_needs_its_inputs():
    i = C.Interest()
    assert i.wanted() == set()
    i.add("/heli/imu/data_raw")
    i.add("/heli/imu/data_raw")
    i.add(C.TF_TOPIC)
    assert i.wanted() == {"/heli/imu/data_raw", *C.SCENE_INPUTS}
    i.add(C.TF_TOPIC, -1)
    i.add("/heli/imu/data_raw", -1)
    assert i.wanted() == {"/heli/imu/data_raw"}
    i.add("/heli/imu/data_raw", -1)
    i.add("/heli/imu/data_raw", -1)  # an extra unsubscribe never goes negative
    i.add("/heli/imu/data_raw")
    assert i.wanted() == {"/heli/imu/data_raw"}


def test_parameter_names():
    assert C.param_name("/heli/pid", "roll.p") == "/heli/pid.roll.p"
    assert C.split_param_name("/heli/pid.roll.p") == ("/heli/pid", "roll.p")
    assert C.split_param_name("/heli/pid.driver.lateral.gain") == ("/heli/pid", "driver.lateral.gain")
    for bad in ("roll.p", "/heli/pid", "/heli/pid.", "/heli/.x"):
        with pytest.raises(ValueError):
            C.split_param_name(bad)
    by, bad = C.names_by_node(["/heli/pid.roll.p", "/heli/cekf.x", "nonsense", "/heli/pid.yaw.d"])
    assert by == {"/heli/pid": ["roll.p", "yaw.d"], "/heli/cekf": ["x"]} and bad == ["nonsense"]


def test_parameter_values_both_ways():
    assert C.to_foxglove(C.DOUBLE, 30) == (30.0, "float64")
    assert C.to_foxglove(C.DOUBLE_ARRAY, [1, 2]) == ([1.0, 2.0], "float64_array")
    assert C.to_foxglove(C.INTEGER, 3) == (3, None)
    assert C.to_ros(C.DOUBLE, 30) == (C.DOUBLE, 30.0)  # a JSON integer for a double gain
    assert C.to_ros(C.INTEGER, 4.0) == (C.INTEGER, 4)
    assert C.to_ros(C.DOUBLE_ARRAY, [0, 0.5, 1]) == (C.DOUBLE_ARRAY, [0.0, 0.5, 1.0])
    assert C.to_ros(C.STRING, "fig_4_13") == (C.STRING, "fig_4_13")
    t, v = C.to_ros(C.DOUBLE, math.inf)  # passed on: the node rejects it with its own reason
    assert t == C.DOUBLE and math.isinf(v)
    for cur, bad in ((C.DOUBLE, "30"), (C.DOUBLE, True), (C.INTEGER, 2.5), (C.BOOL, 1), (C.STRING, 3),
                     (C.DOUBLE_ARRAY, 1.0), (C.NOT_SET, 1)):
        with pytest.raises(ValueError):
            C.to_ros(cur, bad)


def test_sdk_log_lines_become_events():
    assert C.classify_sdk_log("ERROR", "Invalid message from 127.0.0.1:5: key must be a string") == "client_malformed_message"
    assert C.classify_sdk_log("ERROR", "Client 127.0.0.1:5 attempted to subscribe to unknown channel: 9") == "client_unknown_channel"
    assert C.classify_sdk_log("INFO", "Registered client 127.0.0.1:5") is None
    assert C.connection_delta("Registered client 127.0.0.1:5") == 1
    assert C.connection_delta("Unregistered client 127.0.0.1:5") == -1
    assert C.connection_delta("Started server") == 0


def test_rate_limit():
    r = C.RateLimit(rate=10.0, burst=3)
    assert [r.allow(0.0) for _ in range(4)] == [True, True, True, False]
    assert not r.allow(0.05) and r.allow(0.1)
    assert sum(r.allow(1.0 + k * 0.01) for k in range(100)) <= 3 + 10  # 1 s of flood: burst + rate


def test_rate_limit_counts_entries():
    """Issue 21 finding 2: one request of many entries takes as many tokens (a205a20 took one)."""
    r = C.RateLimit(rate=1000.0, burst=1000)
    assert not r.allow(0.0, 200_000)  # the red team's one message: never (more than a burst)
    assert r.has(0.0, 1000) and r.allow(0.0, 1000) and not r.allow(0.0, 1)  # refused calls took nothing
    assert not r.allow(0.5, 501) and r.allow(0.5, 500)  # half a second refills half the burst


def test_too_many_entries():
    assert C.too_many_entries("setParameters", 1000, 1000) is None
    why = C.too_many_entries("setParameters", 200_000, 1000)
    assert why and "200000 entries" in why and "max_request_entries (1000)" in why and "\n" not in why


def test_flat_msgdef_of_trigger_fields():
    assert C.flat_msgdef({"success": "boolean", "message": "string"}) == "bool success\nstring message\n"
    assert C.flat_msgdef({}) == ""
    with pytest.raises(ValueError):
        C.flat_msgdef({"h": "std_msgs/Header"})


def test_header_stamp_of_cdr_bytes():
    from heli_msgs_py import cdr

    data = cdr.quaternion_stamped_template("rig").message(1_234_567_890_123, quaternion=(0.0, 0.0, 0.0, 1.0))
    assert C.header_stamp_ns(data) == 1_234_567_890_123
    assert C.header_stamp_ns(cdr.clock_template().message(7)) == 7
    assert C.header_stamp_ns(b"\x00\x01\x00") == 0
