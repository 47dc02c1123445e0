cmake_minimum_required(VERSION 3.22)
project(tf2_msgs)

# tf2_msgs/msg/TFMessage only (upstream also has TF2Error, FrameGraph and
# LookupTransform, which the harness does not use).
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

# The wheels' imported targets name include paths of the machine that built
# them; CMake refuses a non-existent one. Drop those, as
# msgs/quadrotor_msgs/CMakeLists.txt explains and does.
get_property(_tf2_msgs_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _tf2_msgs_imported)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _dirs)
    continue()
  endif()
  set(_kept "")
  foreach(_dir IN LISTS _dirs)
    if(_dir MATCHES "\\$<" OR EXISTS "${_dir}")
      list(APPEND _kept "${_dir}")
    endif()
  endforeach()
  set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
