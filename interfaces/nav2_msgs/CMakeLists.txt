cmake_minimum_required(VERSION 3.16)
project(nav2_msgs)

# nav2_msgs/action/NavigateToPose only, Jazzy's definition (navigation2's jazzy branch),
# built from the PyPI wheels of ROS 2 Jazzy (scripts/bootstrap.sh builds it there when no
# nav2_msgs is installed; a full ROS install has Nav2's own).
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)
find_package(unique_identifier_msgs REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)

# The wheels' targets name include folders of another machine (../wheel_includes.cmake)
include("${CMAKE_CURRENT_SOURCE_DIR}/../wheel_includes.cmake")
keep_existing_includes(geometry_msgs std_msgs builtin_interfaces service_msgs action_msgs
  unique_identifier_msgs)

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/NavigateToPose.action"
  DEPENDENCIES geometry_msgs builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
