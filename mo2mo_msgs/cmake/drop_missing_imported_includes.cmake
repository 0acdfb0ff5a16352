# Injected with -DCMAKE_PROJECT_INCLUDE=... by the pip-wheel environment build only
# (scripts/setup_env.sh); a regular ROS 2 install never needs it.
#
# The Jazzy PyPI wheels export *__rosidl_generator_py targets whose
# INTERFACE_INCLUDE_DIRECTORIES still name the wheel build machine's Python
# (/opt/python/cp311-cp311/include/python3.11). CMake's generate step rejects
# non-existent include paths on imported targets, so drop exactly those entries
# once every find_package() of the project has run.

function(mo2mo_drop_missing_imported_includes)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_dropped "")
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
        list(APPEND _kept "${_dir}")
      else()
        list(APPEND _dropped "${_dir}")
      endif()
    endforeach()
    if(_dropped)
      message(STATUS "mo2mo: ${_target}: dropping missing include dirs ${_dropped}")
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY ${CMAKE_SOURCE_DIR} CALL mo2mo_drop_missing_imported_includes)
