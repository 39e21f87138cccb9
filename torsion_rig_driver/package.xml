<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>torsion_rig_driver</name>
  <version>0.1.0</version>
  <description>Serial driver for the physical torsion rig (two US Digital AD4-B encoder readers, MicroMo MVP 2001 drive) and an emulator of that rig on pseudo-terminals.</description>
  <maintainer email="bench@torsion-bench.org">torsion bench developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>torsion_ros</exec_depend>
  <exec_depend>torsion_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
