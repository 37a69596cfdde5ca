# controller_node (executable alias pid_node) params file: only what differs from the code's defaults.
# The defaults are the thesis' (table 4.6 gains, the fig. 4.12 driver, the model's hover collective)
# and every registered controller's (pid, lqr, plug-ins of the entry-point group heli_rig.controllers).
# Every parameter with its default, range and meaning: `python -m heli_controller.node_params`
# (or `ros2 param describe /heli/pid NAME` on a running node). pid_tuned.yaml: the tuned gains.
/**:
  ros__parameters: {}
