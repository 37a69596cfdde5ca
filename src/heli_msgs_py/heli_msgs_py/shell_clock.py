"""The node-shell kit, clock part (rclpy): the time-jump watch of the role shells (controller_node,
the estimator node). A backward step of the node clock (a plant restart, a bag replayed again) or
a switch of ROS time on/off calls the shell's restart (README.md "Stamps, time jumps, diagnostics");
the pure part (constants, specs, health rules) is heli_msgs_py.shell_kit."""

from __future__ import annotations

from collections.abc import Callable

from rclpy.clock import JumpHandle, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.node import Node

BACKWARD_JUMP = Duration(nanoseconds=-1)  # any backward step of the node clock restarts the shell's state


def watch_time_jumps(node: Node, on_jump: Callable[[TimeJump], None]) -> JumpHandle:
    """Call ``on_jump`` after a backward jump of ``node``'s clock or a clock change; unregister the
    returned handle in destroy_node."""
    threshold = JumpThreshold(min_forward=None, min_backward=BACKWARD_JUMP, on_clock_change=True)
    return node.get_clock().create_jump_callback(threshold, post_callback=on_jump)
