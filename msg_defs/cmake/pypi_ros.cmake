# Build hints for ROS 2 Jazzy installed from PyPI wheels into a venv (shared/design/ros2-from-pypi.md).
# Included by CMakeLists.txt, so plain CMake, scripts/build_msgs.sh and colcon build alike:
#   - BUILD_TESTING defaults to OFF (the package has no tests of its own);
#   - the venv is searched for CMake packages when it is active (VIRTUAL_ENV);
#   - deorbit_pypi_ros_hints(), called after find_package(ament_cmake): when ament_cmake comes from
#     a venv, use that venv's python (Python3_FIND_VIRTUALENV=ONLY), put the venv on
#     AMENT_PREFIX_PATH (else "No 'rosidl_typesupport_c' found") and rewrite the wheels'
#     /opt/python/... include dirs (fix_manylinux_includes.cmake). Any -D given wins.
# With a ROS install that is not a venv (/opt/ros/...) the hints do nothing.

if(NOT DEFINED BUILD_TESTING)
  set(BUILD_TESTING OFF CACHE BOOL "Build the tests (deorbit_msgs has none)")
endif()
if(DEFINED ENV{VIRTUAL_ENV} AND EXISTS "$ENV{VIRTUAL_ENV}/share/ament_cmake")
  list(APPEND CMAKE_PREFIX_PATH "$ENV{VIRTUAL_ENV}")
endif()

set(_DEORBIT_PYPI_ROS_DIR "${CMAKE_CURRENT_LIST_DIR}")

macro(deorbit_pypi_ros_hints)
  get_filename_component(_dpr_prefix "${ament_cmake_DIR}/../../.." ABSOLUTE)
  if(EXISTS "${_dpr_prefix}/pyvenv.cfg")
    if(NOT DEFINED Python3_EXECUTABLE)
      foreach(_dpr_py python3 python)
        if(EXISTS "${_dpr_prefix}/bin/${_dpr_py}")
          set(Python3_EXECUTABLE "${_dpr_prefix}/bin/${_dpr_py}" CACHE FILEPATH "Python of the ROS wheels")
          break()
        endif()
      endforeach()
    endif()
    if(NOT DEFINED Python3_FIND_VIRTUALENV)
      set(Python3_FIND_VIRTUALENV ONLY)
    endif()
    string(REPLACE ":" ";" _dpr_ament "$ENV{AMENT_PREFIX_PATH}")
    list(FIND _dpr_ament "${_dpr_prefix}" _dpr_found)
    if(_dpr_found EQUAL -1)
      list(APPEND _dpr_ament "${_dpr_prefix}")
      list(REMOVE_ITEM _dpr_ament "")
      string(REPLACE ";" ":" _dpr_ament "${_dpr_ament}")
      set(ENV{AMENT_PREFIX_PATH} "${_dpr_ament}")
    endif()
    message(STATUS "pypi_ros: ROS wheels in ${_dpr_prefix}, Python ${Python3_EXECUTABLE}")
    include("${_DEORBIT_PYPI_ROS_DIR}/fix_manylinux_includes.cmake")
  endif()
endmacro()
