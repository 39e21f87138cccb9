<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>torsion_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 wiring shared by every node of the torsion bench: parameter schema, the standard node main and its hot loop, QoS profiles, topic names, message helpers.</description>
  <maintainer email="bench@torsion-bench.org">torsion bench developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>torsion_msgs</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
