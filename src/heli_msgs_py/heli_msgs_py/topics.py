"""Topic and service names of the heli rig graph (DESIGN.md, 'Topics').

Relative names resolve under the node namespace, which is ``/heli`` by default
(``NAMESPACE``); absolute names (``/clock``, ``/diagnostics``) do not.
"""

from __future__ import annotations

NAMESPACE = "/heli"

IMU_RAW = "imu/data_raw"  # sensor_msgs/Imu, interface or plant -> estimator
# std_msgs/Int32MultiArray, 9 signed SEN-10724 counts (sen10724.RAW_FIELDS order), interface -> recorder / calibrate
IMU_RAW_COUNTS = "imu/raw_counts"
MAG = "imu/mag"  # sensor_msgs/MagneticField, tesla, same stamp as its Imu sample
ATTITUDE = "attitude"  # geometry_msgs/QuaternionStamped, body in reference frame
IMU_DATA = "imu/data"  # sensor_msgs/Imu with estimated orientation (imu_tools style)
ATTITUDE_RPY = "attitude_rpy"  # geometry_msgs/Vector3Stamped, x=roll y=pitch z=yaw, rad
TRIAD_RPY = "imu/rpy/raw"  # geometry_msgs/Vector3Stamped, TRIAD-only debug (imu_tools' name)
GYRO_RPY = "imu/rpy/gyro"  # geometry_msgs/Vector3Stamped, gyro-only debug
ATTITUDE_REF = "attitude_ref"  # geometry_msgs/Vector3Stamped, reference roll/pitch/yaw
ACTUATOR_CMD = "actuator_cmd"  # sensor_msgs/JointState, see channels.ACTUATOR_CHANNELS
PID_STATE = "pid_state"  # sensor_msgs/JointState per-axis PID state, see channels.PID_STATE_FIELDS
GROUND_TRUTH = "ground_truth"  # geometry_msgs/QuaternionStamped, plant only
GROUND_TRUTH_RATES = "ground_truth/rates"  # geometry_msgs/Vector3Stamped, body rates rad/s FLU
ROTOR_STATE = "rotor_state"  # sensor_msgs/JointState, see channels.ROTOR_STATE_NAMES
# sensor_msgs/JointState, gimbal joint angles (rad) of the joints that have a sensor (heli_msgs_py.joints), stamp of
# the Imu sample read with them; interface or plant -> estimator, recorder, review; publisher QoS: qos.PUBLISHER_QOS
JOINT_STATES = "joint_states"
CLOCK = "/clock"  # rosgraph_msgs/Clock, plant only
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray

# Services (relative to the node: ``~/reset`` -> /heli/plant/reset)
RESET = "~/reset"  # std_srvs/Trigger on plant_node
CLEAR_FAILSAFE = "~/clear_failsafe"  # std_srvs/Trigger on interface_node

# Default node names (the launcher and the tests use these)
PLANT_NODE = "plant"
HIL_NODE = "hil"  # heli_model_sim hil_node: the plant + the rig's firmware in simavr (firmware in the loop)
INTERFACE_NODE = "interface"
ESTIMATOR_NODE = "cekf"
CONTROLLER_NODE = "pid"
RECORDER_NODE = "recorder"
LIVE_VIEW_NODE = "live_view"  # heli_bringup live_view (Foxglove WebSocket bridge)
# a graph split over two machines (launch_rig --part rig|station; docs/INTERFACES.md "Two machines"):
# each half's recorder has a name of its own (the single-host graph keeps RECORDER_NODE)
RECORDER_RIG_NODE = "recorder_rig"
RECORDER_STATION_NODE = "recorder_station"
LAUNCHER_NODE = "launch_rig"  # launch_rig's graph watcher; a half's: launch_rig_rig / launch_rig_station


def absolute(name: str, namespace: str = NAMESPACE) -> str:
    """Fully qualified topic name for a relative ``name`` (absolute names pass through)."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"
