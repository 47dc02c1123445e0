cmake_minimum_required(VERSION 3.22)
project(quadrotor_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RotorCommand.msg"
  "msg/TrajectoryReference.msg"
  "msg/ControllerStatus.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

# Building against ROS 2 from the PyPI wheels (tests/harness/setup_env.sh):
# the wheels' exported `<pkg>::<pkg>__rosidl_generator_py` targets carry the
# include paths of the machine that built the wheels (the Python and numpy
# headers under /opt/python/...). CMake refuses, at generate time, an imported
# target whose INTERFACE_INCLUDE_DIRECTORIES names a path that does not exist.
# Drop such paths from every imported target of this directory (the Python and
# numpy headers of *this* machine reach our own targets through
# rosidl_generator_py's find_package(Python3 ... NumPy)).
#
# Guarded: on a normal ROS install every path exists, so nothing is removed and
# this block is a no-op; entries with generator expressions are never touched.
# Set -DQUADROTOR_MSGS_FILTER_IMPORTED_INCLUDES=OFF to skip it altogether.
option(QUADROTOR_MSGS_FILTER_IMPORTED_INCLUDES
  "Drop non-existent include paths from imported targets (PyPI wheel builds)" ON)
if(QUADROTOR_MSGS_FILTER_IMPORTED_INCLUDES)
  get_property(_quadrotor_msgs_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _quadrotor_msgs_imported)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_dropped "")
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "\\$<" OR EXISTS "${_dir}")
        list(APPEND _kept "${_dir}")
      else()
        list(APPEND _dropped "${_dir}")
      endif()
    endforeach()
    if(_dropped)
      message(STATUS "quadrotor_msgs: ${_target}: dropping non-existent include paths ${_dropped}")
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
