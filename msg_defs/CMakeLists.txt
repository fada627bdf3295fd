cmake_minimum_required(VERSION 3.16)
project(deorbit_msgs)

# One recipe for plain CMake, scripts/build_msgs.sh and colcon: the hints that the ROS 2 wheels
# from PyPI need (Python from the wheels' prefix, AMENT_PREFIX_PATH, manylinux include dirs).
include("${CMAKE_CURRENT_SOURCE_DIR}/cmake/pypi_ros.cmake")

find_package(ament_cmake REQUIRED)
deorbit_pypi_ros_hints()
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/VehicleState.msg"
  "msg/ThrustCommand.msg"
  "msg/PlannedArc.msg"
  "msg/GuidanceStatus.msg"
  "msg/EntryInterfaceReport.msg"
  "msg/GuidanceTarget.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
