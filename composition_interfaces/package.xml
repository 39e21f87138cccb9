<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>composition_interfaces</name>
  <version>2.0.0</version>
  <description>The ROS 2 composition services (LoadNode, UnloadNode, ListNodes) as ROS 2 Jazzy defines them, built in the torsion bench workspace because the PyPI wheels lack them; the bench's component container serves them, so ros2 component list/load/unload work with it.</description>
  <maintainer email="bench@torsion-bench.org">torsion bench developers</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>rcl_interfaces</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
