"""heli_msgs_py.params on a real rclpy node in this process (own context, no DDS peers needed)."""

from __future__ import annotations

import array
import math
from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from heli_msgs_py import params as prm

SPECS = [
    prm.Param("gain", 1.5, "a double with a range", prm.in_range(0.0, 100.0)),
    prm.Param("count", 3, "an int with a range", prm.in_range(1, 10)),
    prm.Param("rpy", [0.0, 0.0, 0.0], "three angles", prm.length(3, prm.in_range(-3.2, 3.2))),
    prm.Param("frame", "imu_link", "a frame id", prm.frame_id),
    prm.Param("sep", "", "a separator", prm.text(4, forbid=",", allow_empty=True)),
    prm.Param("fixed", 2.0, "read only", prm.in_range(0.0, 5.0), read_only=True),
]


@pytest.fixture
def make_node() -> Iterator:
    made: list[tuple[Context, Node]] = []

    def _make(cli: list[str] | None = None, **kw):
        ctx = Context()
        rclpy.init(context=ctx, args=["--ros-args", *(cli or [])])
        node = Node("params_test", context=ctx, start_parameter_services=False)
        made.append((ctx, node))
        changes: list[dict] = []
        values = prm.declare(node, kw.pop("specs", SPECS), on_change=changes.append, **kw)
        return node, values, changes

    yield _make
    for ctx, node in made:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_ranges_are_published_in_descriptors(make_node) -> None:
    node, _, _ = make_node()
    d = node.describe_parameter("gain")
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 100.0)
    d = node.describe_parameter("count")
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, 10)
    d = node.describe_parameter("rpy")
    assert d.floating_point_range[0].to_value == pytest.approx(3.2)
    assert node.describe_parameter("fixed").read_only


def test_integer_for_double_on_the_command_line_and_at_run_time(make_node) -> None:
    node, values, changes = make_node(["-p", "gain:=30", "-p", "rpy:=[0, 1, 2]"])
    assert values["gain"] == 30.0 and isinstance(node.get_parameter("gain").value, float)
    assert node.get_parameter("rpy").value == [0.0, 1.0, 2.0]
    res = node.set_parameters_atomically([Parameter("gain", Parameter.Type.INTEGER, 7)])
    assert res.successful, res.reason
    assert node.get_parameter("gain").value == 7.0
    assert changes[-1] == {"gain": 7.0} and values["gain"] == 7.0


def test_numbers_the_ros2_cli_types_as_strings_are_taken_as_doubles(make_node) -> None:
    # ros2 param load / set type 1e-06 as a string (YAML 1.1 floats need a dot)
    node, values, _ = make_node()
    assert node.set_parameters_atomically([Parameter("gain", Parameter.Type.STRING, "5e-06")]).successful
    assert node.get_parameter("gain").value == 5e-06
    assert node.set_parameters_atomically([Parameter("rpy", Parameter.Type.STRING, "[1e-06, 0.0, -2e-05]")]).successful
    assert node.get_parameter("rpy").value == [1e-06, 0.0, -2e-05]
    bad = node.set_parameters_atomically([Parameter("gain", Parameter.Type.STRING, "inf")])
    assert not bad.successful and "inf" in bad.reason
    assert not node.set_parameters_atomically([Parameter("gain", Parameter.Type.STRING, "fast")]).successful
    assert values["gain"] == 5e-06
    # a real string parameter keeps its string
    assert node.set_parameters_atomically([Parameter("sep", Parameter.Type.STRING, "1")]).successful
    assert node.get_parameter("sep").value == "1"


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 100.5, -1.0, 1e308])
def test_out_of_range_and_non_finite_are_rejected_with_a_reason(make_node, value: float) -> None:
    node, values, changes = make_node()
    res = node.set_parameters_atomically([Parameter("gain", Parameter.Type.DOUBLE, value)])
    assert not res.successful
    assert res.reason and "\n" not in res.reason
    assert node.get_parameter("gain").value == 1.5 and values["gain"] == 1.5 and changes == []


def test_bad_initial_value_or_type_is_one_clear_value_error(make_node) -> None:
    with pytest.raises(ValueError, match=r"parameter gain: must be in \[0, 100\]"):
        make_node(["-p", "gain:=1000.0"])
    with pytest.raises(ValueError, match="parameter gain"):
        make_node(["-p", "gain:=fast"])
    with pytest.raises(ValueError, match="parameter frame: must not be empty"):
        make_node(["-p", "frame:=''"])


def test_cross_check_rejection_changes_nothing_and_post_set_sees_only_accepted(make_node) -> None:
    node, values, changes = make_node(cross_check=lambda v: "gain must differ from count" if v["gain"] == v["count"] else None)
    res = node.set_parameters_atomically([Parameter("gain", Parameter.Type.DOUBLE, 3.0)])
    assert not res.successful and res.reason == "gain must differ from count"
    assert changes == [] and values["gain"] == 1.5
    assert node.set_parameters_atomically([Parameter("gain", Parameter.Type.DOUBLE, 4.0)]).successful
    assert changes == [{"gain": 4.0}]


def test_setting_the_current_value_is_no_change(make_node) -> None:
    node, values, changes = make_node()
    same = [Parameter("gain", Parameter.Type.DOUBLE, 1.5), Parameter("rpy", Parameter.Type.DOUBLE_ARRAY, [0.0, 0.0, 0.0]),
            Parameter("frame", Parameter.Type.STRING, "imu_link")]
    assert node.set_parameters_atomically(same).successful
    assert changes == []  # a dump loaded back: no side effect (profile restart, re-alignment)
    assert node.set_parameters_atomically([*same, Parameter("count", Parameter.Type.INTEGER, 4)]).successful
    assert changes == [{"count": 4}] and values["count"] == 4
    assert node.set_parameters_atomically([Parameter("rpy", Parameter.Type.DOUBLE_ARRAY, [0.0, 0.5, 0.0])]).successful
    assert list(changes[-1]["rpy"]) == [0.0, 0.5, 0.0]
    assert prm.same_value([1.0, 2.0], array.array("d", [1.0, 2.0])) and not prm.same_value(1, 1.0)


def test_read_only_cannot_be_set(make_node) -> None:
    node, _, _ = make_node()
    assert not node.set_parameters_atomically([Parameter("fixed", Parameter.Type.DOUBLE, 1.0)]).successful


@pytest.mark.parametrize("sim_time", [False, True])
def test_use_sim_time_is_start_up_only(make_node, sim_time: bool) -> None:
    """The run-time policy: rclpy's use_sim_time takes its value at start-up (rclpy sets it at
    construction), a change at run time is refused with a reason, the same value passes."""
    node, _, changes = make_node(["-p", f"use_sim_time:={str(sim_time).lower()}"])
    assert node.get_parameter("use_sim_time").value is sim_time
    assert node.get_clock().ros_time_is_active is sim_time
    res = node.set_parameters_atomically([Parameter("use_sim_time", Parameter.Type.BOOL, not sim_time)])
    assert not res.successful and res.reason.startswith("use_sim_time: set at start-up only"), res.reason
    assert node.get_parameter("use_sim_time").value is sim_time and node.get_clock().ros_time_is_active is sim_time
    # a refused entry refuses the whole atomic set: nothing else changed either
    assert not node.set_parameters_atomically([Parameter("gain", Parameter.Type.DOUBLE, 3.0),
                                               Parameter("use_sim_time", Parameter.Type.BOOL, not sim_time)]).successful
    assert node.get_parameter("gain").value == 1.5 and changes == []
    assert node.set_parameters_atomically([Parameter("use_sim_time", Parameter.Type.BOOL, sim_time)]).successful  # no change


def test_start_up_set_is_the_read_only_specs_and_use_sim_time() -> None:
    assert prm.startup_names(SPECS) == ["fixed", "use_sim_time"]
    assert prm.runtime_refusal("use_sim_time", True, True) is None
    assert "start-up only" in (prm.runtime_refusal("start_type_description_service", True, False) or "")


@pytest.mark.parametrize(
    ("check", "value", "ok"),
    [
        (prm.frame_id, "imu_link", True),
        (prm.frame_id, "base/imu_link", True),
        (prm.frame_id, "", False),
        (prm.frame_id, "/imu", False),
        (prm.frame_id, "imu link", False),
        (prm.frame_id, "x" * 100_000, False),
        (prm.text(4, allow_empty=True), "", True),
        (prm.text(4, allow_empty=True), ",;", True),
        (prm.text(4, allow_empty=True), "\n", False),
        (prm.text(4, allow_empty=True), "\r", False),
        (prm.text(4, allow_empty=True), "xxxxx", False),
        (prm.text(4, forbid=",", allow_empty=True), ",", False),
    ],
)
def test_string_checks(check, value: str, ok: bool) -> None:
    assert (check(value) is None) is ok


def test_missing_ranges_finds_numeric_specs_without_a_finite_range() -> None:
    specs = [
        prm.Param("a", 1.0, check=prm.positive),
        prm.Param("b", 1.0, check=prm.in_range(0.0, 2.0)),
        prm.Param("c", [1.0, 2.0], check=prm.length(2)),
        prm.Param("d", [1.0, 2.0], check=prm.length(2, prm.in_range(0.0, 3.0))),
        prm.Param("e", True),
        prm.Param("f", "text"),
        prm.Param("g", 5),
    ]
    assert prm.missing_ranges(specs) == ["a", "c", "g"]
    with pytest.raises(ValueError):
        prm.in_range(0.0, math.inf)


def test_array_values_checked_element_wise():
    """rclpy hands a live-set double array as array('d'): ranges and finiteness apply per element."""
    import array
    import math as _m

    from heli_msgs_py.params import finite, in_range

    r = in_range(0.0, 10.0)
    assert r(array.array("d", [1.0, 2.0])) is None
    assert "must be in" in r(array.array("d", [1.0, 20.0]))
    assert "finite" in finite(array.array("d", [1.0, _m.nan]))
