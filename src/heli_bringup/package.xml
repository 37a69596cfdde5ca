<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_bringup</name>
  <version>0.1.0</version>
  <description>Parameter files, graph launcher, rosbag2 recorder and offline review report.</description>
  <maintainer email="heli-rig@example.com">heli rig developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>heli_msgs_py</exec_depend>
  <exec_depend>heli_interface</exec_depend>
  <exec_depend>heli_estimator</exec_depend>
  <exec_depend>heli_model_sim</exec_depend>
  <exec_depend>heli_controller</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
