<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_system_tests</name>
  <version>0.1.0</version>
  <description>Node, graph and workspace tests of the heli rig (tests/): real processes over Fast DDS on loopback. Installs nothing but its manifest.</description>
  <maintainer email="heli-rig@example.com">heli rig developers</maintainer>
  <license>Apache-2.0</license>

  <!-- every package of the workspace: their executables run as processes, test_workspace checks
       each install; colcon then runs these tests last, alone -->
  <test_depend>heli_msgs_py</test_depend>
  <test_depend>heli_interface</test_depend>
  <test_depend>heli_estimator</test_depend>
  <test_depend>heli_model_sim</test_depend>
  <test_depend>heli_controller</test_depend>
  <test_depend>heli_bringup</test_depend>
  <test_depend>heli_sysid</test_depend>

  <test_depend>rclpy</test_depend>
  <test_depend>rmw_fastrtps_cpp</test_depend>
  <test_depend>ament_index_python</test_depend>
  <test_depend>rcl_interfaces</test_depend>
  <test_depend>rosgraph_msgs</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>geometry_msgs</test_depend>
  <test_depend>std_msgs</test_depend>
  <test_depend>std_srvs</test_depend>
  <test_depend>diagnostic_msgs</test_depend>
  <test_depend>python3-numpy</test_depend>
  <test_depend>python3-scipy</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>python3-serial</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>mcap-ros2-support</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
