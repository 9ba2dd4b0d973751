cmake_minimum_required(VERSION 3.16)
project(ros2_residual_ik_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(shape_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Obstacle.msg"
  "srv/ApplyObstacles.srv"
  "srv/SolveIK.srv"
  DEPENDENCIES geometry_msgs sensor_msgs shape_msgs trajectory_msgs
)

# ROS 2 from PyPI wheels: the message packages' exported CMake targets name the include
# directory of the Python they were built with (e.g. /opt/python/cp311-cp311/include/...),
# which does not exist on the machine that installs the wheels, and CMake's generate step
# then fails. Drop only such non-existent entries from imported targets. On a normal ROS
# install every path exists and this changes nothing.
get_directory_property(_rik_imported_targets IMPORTED_TARGETS)
foreach(_rik_target IN LISTS _rik_imported_targets)
  get_target_property(_rik_dirs ${_rik_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _rik_dirs)
    continue()
  endif()
  set(_rik_kept "")
  set(_rik_dropped FALSE)
  foreach(_rik_dir IN LISTS _rik_dirs)
    if(_rik_dir MATCHES "^\\$<" OR EXISTS "${_rik_dir}")
      list(APPEND _rik_kept "${_rik_dir}")
    else()
      set(_rik_dropped TRUE)
    endif()
  endforeach()
  if(_rik_dropped)
    message(STATUS "${_rik_target}: dropping non-existent include directories")
    set_target_properties(${_rik_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_rik_kept}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
