# live_view (Foxglove WebSocket bridge) for launch_rig --live. Loopback only by default.
/**:
  ros__parameters:
    host: 127.0.0.1
    port: 8765
