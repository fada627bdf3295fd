# Included by pypi_ros.cmake (deorbit_pypi_ros_hints) from the top-level CMakeLists.txt.
#
# The ROS 2 Jazzy wheels on PyPI were built in a manylinux container, so their
# exported CMake targets `<pkg>__rosidl_generator_py` carry
# INTERFACE_INCLUDE_DIRECTORIES under /opt/python/cp3XX-cp3XX/... (Python
# headers, NumPy headers) that do not exist on this machine; CMake's generate
# step then stops with
#   Imported target "..." includes non-existent path "/opt/python/...".
# This file defers a fix-up to the end of the top-level directory (after all
# find_package() calls): every imported target's include dirs that point into
# a missing /opt/python tree are replaced with this interpreter's Python and
# NumPy include dirs.  Nothing in the venv is modified.

if(NOT DEFINED Python3_EXECUTABLE)
  message(FATAL_ERROR "fix_manylinux_includes: pass -DPython3_EXECUTABLE=<venv python>")
endif()

execute_process(
  COMMAND "${Python3_EXECUTABLE}" -c
    "import sysconfig, numpy; print(sysconfig.get_paths()['include'] + ';' + numpy.get_include(), end='')"
  OUTPUT_VARIABLE _dfix_dirs
  RESULT_VARIABLE _dfix_rc)
if(NOT _dfix_rc EQUAL 0)
  message(FATAL_ERROR "fix_manylinux_includes: cannot query include dirs from ${Python3_EXECUTABLE}")
endif()
list(GET _dfix_dirs 0 DEORBIT_FIX_PY_INCLUDE)
list(GET _dfix_dirs 1 DEORBIT_FIX_NUMPY_INCLUDE)
if(NOT EXISTS "${DEORBIT_FIX_PY_INCLUDE}/Python.h")
  message(FATAL_ERROR "fix_manylinux_includes: no Python.h in ${DEORBIT_FIX_PY_INCLUDE} (install python3-dev)")
endif()

function(deorbit_fix_manylinux_includes)
  get_property(_targets DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  set(_fixed 0)
  foreach(_t IN LISTS _targets)
    get_target_property(_dirs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_new "")
    set(_changed FALSE)
    foreach(_d IN LISTS _dirs)
      if(_d MATCHES "^/opt/python/" AND NOT EXISTS "${_d}")
        set(_changed TRUE)
        if(_d MATCHES "numpy")
          list(APPEND _new "${DEORBIT_FIX_NUMPY_INCLUDE}")
        else()
          list(APPEND _new "${DEORBIT_FIX_PY_INCLUDE}")
        endif()
      else()
        list(APPEND _new "${_d}")
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _new)
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_new}")
      math(EXPR _fixed "${_fixed} + 1")
    endif()
  endforeach()
  message(STATUS "fix_manylinux_includes: rewrote /opt/python include dirs of ${_fixed} imported targets")
endfunction()

if(CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR)
  cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL deorbit_fix_manylinux_includes)
endif()
