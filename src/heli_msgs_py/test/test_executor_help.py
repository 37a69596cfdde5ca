"""A node's -h/--help prints its usage and starts nothing (no rclpy context, no device, no bag)."""

from __future__ import annotations

import pytest

from heli_msgs_py import executor


class _Node:
    """Fake plant: integrates the model.

    Second paragraph, not printed."""

    def __init__(self) -> None:
        raise AssertionError("--help must not build the node")


@pytest.mark.parametrize("argv", [["plant_node", "--help"], ["plant_node", "-h", "--ros-args", "-r", "__ns:=/heli"]])
def test_help_prints_usage_and_starts_nothing(argv, capsys) -> None:
    assert executor.run(_Node, "plant_node", argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: plant_node [--ros-args") and "prints its usage and starts nothing" in out  # the module's summary
    assert "Second paragraph" not in out and "param describe" in out


def test_help_after_ros_args_is_not_ours() -> None:
    assert not executor.help_requested(["plant_node", "--ros-args", "-p", "x:=1", "--help"])
    assert not executor.help_requested(["plant_node"])
    assert executor.help_requested(["plant_node", "-h"])
