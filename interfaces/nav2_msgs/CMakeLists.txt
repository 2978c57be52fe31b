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

# The wheels' exported CMake targets list include folders of the machine the wheels were
# built on (its Python and numpy headers), which do not exist here, and CMake stops at
# "includes non-existent path". Keep the folders that exist and add this machine's Python
# and numpy headers instead. Only the imported targets in this build change; nothing
# outside the build is written.
foreach(pkg geometry_msgs std_msgs builtin_interfaces service_msgs action_msgs
    unique_identifier_msgs)
  foreach(suffix rosidl_generator_py rosidl_typesupport_c rosidl_generator_c)
    set(target "${pkg}::${pkg}__${suffix}")
    if(TARGET ${target})
      get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
      set(kept "")
      if(dirs)
        foreach(dir ${dirs})
          if(EXISTS "${dir}")
            list(APPEND kept "${dir}")
          endif()
        endforeach()
      endif()
      list(APPEND kept ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
      set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
    endif()
  endforeach()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/NavigateToPose.action"
  DEPENDENCIES geometry_msgs builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
