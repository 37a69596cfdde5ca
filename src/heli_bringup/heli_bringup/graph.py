"""The recorded topics of the graph and their types (DESIGN.md 'Topics'), for the recorder
and the review. Names come from heli_msgs_py.topics; no rclpy here.
"""

from __future__ import annotations

from heli_msgs_py import topics as T

NAMESPACE = T.NAMESPACE

# Absolute topic name -> ROS type name, for every topic of the contract.
CONTRACT_TYPES: dict[str, str] = {
    T.absolute(T.IMU_RAW): "sensor_msgs/msg/Imu",
    T.absolute(T.MAG): "sensor_msgs/msg/MagneticField",
    T.absolute(T.ATTITUDE): "geometry_msgs/msg/QuaternionStamped",
    T.absolute(T.IMU_DATA): "sensor_msgs/msg/Imu",
    T.absolute(T.ATTITUDE_RPY): "geometry_msgs/msg/Vector3Stamped",
    T.absolute(T.TRIAD_RPY): "geometry_msgs/msg/Vector3Stamped",
    T.absolute(T.GYRO_RPY): "geometry_msgs/msg/Vector3Stamped",
    T.absolute(T.ATTITUDE_REF): "geometry_msgs/msg/Vector3Stamped",
    T.absolute(T.ACTUATOR_CMD): "sensor_msgs/msg/JointState",
    T.absolute(T.PID_STATE): "sensor_msgs/msg/JointState",
    T.absolute(T.GROUND_TRUTH): "geometry_msgs/msg/QuaternionStamped",
    T.absolute(T.GROUND_TRUTH_RATES): "geometry_msgs/msg/Vector3Stamped",
    T.absolute(T.ROTOR_STATE): "sensor_msgs/msg/JointState",
    T.CLOCK: "rosgraph_msgs/msg/Clock",
    T.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}


# Contract topics with exactly one writer in a graph (the sensor source, the estimator, the
# controller, the plant): the recorder checks their DDS sequence numbers for lost samples and
# treats several writers at once as another graph in the same ROS domain. Not /diagnostics
# (every node) nor attitude_ref (the user or a reference profile).
SINGLE_SOURCE: frozenset[str] = frozenset(t for t in CONTRACT_TYPES if t not in (T.DIAGNOSTICS, T.absolute(T.ATTITUDE_REF)))


def default_selection(name: str) -> bool:
    """The recorder's default: every topic under /heli, plus /clock and /diagnostics."""
    return name.startswith(NAMESPACE.rstrip("/") + "/") or name in (T.CLOCK, T.DIAGNOSTICS)


def resolve(name: str) -> str:
    """A topic name from a parameter (relative = under /heli) -> absolute name."""
    return T.absolute(name.strip())


# Nodes of a running graph (in /heli): another launch_rig finding one of these alive in its
# ROS domain refuses to start (heli_bringup.launcher). The live view only listens: not one.
# The recorders of a split graph's halves (heli_bringup.split) count too.
GRAPH_NODES: tuple[str, ...] = (T.PLANT_NODE, T.HIL_NODE, T.INTERFACE_NODE, T.ESTIMATOR_NODE, T.CONTROLLER_NODE, T.RECORDER_NODE,
                                T.RECORDER_RIG_NODE, T.RECORDER_STATION_NODE)
