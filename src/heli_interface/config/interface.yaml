# interface_node params file: only what differs from the code's defaults (interface_node._specs and
# each registered backend's specs(): backend.type serial, serial.port /dev/ttyUSB0 at 115200 baud, the
# Belt CPX rig's noise figures, the fail-safe after 5 sample periods, ...). Load with
#   interface_node --ros-args --params-file share/heli_interface/config/interface.yaml
# The servo travel (which input moves which servo, centre, gain, end stops) is heli_msgs_py's
# actuator_limits.yaml, the one source for interface and plant. Every parameter with its default,
# range and meaning: README.md "Parameters", or `scripts/heli-run heli_bringup param describe
# /heli/interface NAME` on a running node.
/**:
  ros__parameters: {}
