cmake_minimum_required(VERSION 3.16)
project(demo_planner_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# Every interface file in msg/, srv/ and action/ (a new file is picked up on the next configure).
file(GLOB _interface_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg" "${CMAKE_CURRENT_SOURCE_DIR}/srv/*.srv"
  "${CMAKE_CURRENT_SOURCE_DIR}/action/*.action")
list(SORT _interface_files)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_interface_files}
  DEPENDENCIES std_msgs geometry_msgs trajectory_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

# The ROS 2 pip wheels export CMake targets whose INTERFACE_INCLUDE_DIRECTORIES name paths of the
# machine that built them (e.g. /opt/python/cp311-cp311/include/python3.11). CMake refuses to
# generate when a linked imported target lists a missing include directory, so drop the missing
# entries here. On a regular ROS install every path exists and nothing changes.
function(_demo_planner_msgs_prune_missing_includes dir)
  get_property(_targets DIRECTORY "${dir}" PROPERTY IMPORTED_TARGETS)
  foreach(_t IN LISTS _targets)
    if(NOT TARGET ${_t})
      continue()  # imported in a subdirectory scope, not visible here
    endif()
    get_target_property(_incs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _incs)
      continue()
    endif()
    set(_kept "")
    set(_changed FALSE)
    foreach(_inc IN LISTS _incs)
      # Generator expressions cannot be checked at configure time: keep them.
      if(_inc MATCHES "\\$<" OR EXISTS "${_inc}")
        list(APPEND _kept "${_inc}")
      else()
        set(_changed TRUE)
      endif()
    endforeach()
    if(_changed)
      message(STATUS "demo_planner_msgs: dropping missing include dirs of ${_t}")
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
  get_property(_subdirs DIRECTORY "${dir}" PROPERTY SUBDIRECTORIES)
  foreach(_sub IN LISTS _subdirs)
    _demo_planner_msgs_prune_missing_includes("${_sub}")
  endforeach()
endfunction()
_demo_planner_msgs_prune_missing_includes("${CMAKE_CURRENT_SOURCE_DIR}")
