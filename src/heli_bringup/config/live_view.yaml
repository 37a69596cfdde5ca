# live_view (Foxglove WebSocket bridge) for launch_rig --live: only what differs from the code's
# defaults (SPECS in live_view_node.py: host 127.0.0.1, loopback only, port 8765).
/**:
  ros__parameters: {}
