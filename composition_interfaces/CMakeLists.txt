cmake_minimum_required(VERSION 3.8)
project(composition_interfaces)

# The ROS 2 composition services (load_node, unload_node, list_nodes), as ROS 2 Jazzy defines them:
# not among the PyPI wheels, so built here; a full ROS 2 install has the same package.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(rcl_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/LoadNode.srv"
  "srv/ListNodes.srv"
  "srv/UnloadNode.srv"
  DEPENDENCIES rcl_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
