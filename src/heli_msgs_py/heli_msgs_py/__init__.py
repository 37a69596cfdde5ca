"""heli rig contract in code: topics, QoS, channels, frames, units, converters.

Pure modules (no rclpy): topics, channels, frames, units, quaternion, sen10724.
Message helpers (message types, no rclpy): convert, timeutil, diagnostics.
rclpy helpers: qos, params.
"""
