cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

# tf2_msgs/TFMessage only, built from the PyPI wheels of ROS 2 Jazzy (scripts/bootstrap.sh
# builds it there when no tf2_msgs is installed; a full ROS install has its own).
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)

# The wheels' targets name include folders of another machine (../wheel_includes.cmake)
include("${CMAKE_CURRENT_SOURCE_DIR}/../wheel_includes.cmake")
keep_existing_includes(geometry_msgs std_msgs builtin_interfaces service_msgs)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
