<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_msgs_py</name>
  <version>0.1.0</version>
  <description>The heli rig contract in code: topic names, QoS, channel order, frames, units, message-numpy helpers, quaternion/Euler helpers.</description>
  <maintainer email="heli-rig@example.com">heli rig developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <!-- heli_msgs_py.dds runs every process on Fast DDS (RMW_IMPLEMENTATION) -->
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- heli_msgs_py.lint runs ruff for every package's lint test (as ament_flake8 runs flake8) -->
  <exec_depend>python3-ruff-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- test_cdr checks the Clock template against rclpy's serializer -->
  <test_depend>rosgraph_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
