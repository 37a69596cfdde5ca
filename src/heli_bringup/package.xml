<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_bringup</name>
  <version>0.1.0</version>
  <description>Parameter files, graph launcher, rosbag2 recorder and offline review report.</description>
  <maintainer email="heli-rig@example.com">heli rig developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>heli_msgs_py</exec_depend>
  <!-- launch_rig starts interface_node, plant_node, cekf_node, pid_node (heli_estimator: review's batch estimate);
       closed_loop.py (offline closed loop) imports heli_model_sim and heli_controller -->
  <exec_depend>heli_interface</exec_depend>
  <exec_depend>heli_estimator</exec_depend>
  <exec_depend>heli_model_sim</exec_depend>
  <exec_depend>heli_controller</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <!-- launch/rig.launch.py (ros2 launch) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- live_view: Foxglove WebSocket server (PyPI foxglove-sdk), Trigger services bridged -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- bagio reads MCAP with mcap (rosdistro has no key for mcap alone; mcap-ros2-support pulls it) -->
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
