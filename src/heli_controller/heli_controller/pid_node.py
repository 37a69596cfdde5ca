"""pid_node: the executable name the launcher, rig.launch.py and the tests use for the controller
node; the node itself (any controller.type) is controller_node.ControllerNode."""

from __future__ import annotations

from heli_controller.controller_node import ControllerNode, excitation_of, excitation_specs, main, param_specs

PidNode = ControllerNode  # the name before controller.type existed

__all__ = ["ControllerNode", "PidNode", "excitation_of", "excitation_specs", "main", "param_specs"]

if __name__ == "__main__":
    main()
