cmake_minimum_required(VERSION 3.16)
project(riskaware_nav C CXX)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# PyPI-wheel workaround (harmless on an apt-installed Jazzy): the ROS wheels export CMake
# targets whose include directories name paths of the machine that built them. Drop the
# paths that do not exist here, otherwise CMake refuses to generate.
get_property(_imported_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _imported_targets)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs)
    set(_existing "")
    foreach(_dir IN LISTS _dirs)
      if(EXISTS "${_dir}" OR _dir MATCHES "^\\$<")
        list(APPEND _existing "${_dir}")
      endif()
    endforeach()
    if(NOT "${_existing}" STREQUAL "${_dirs}")
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_existing}")
    endif()
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RiskCostMap.msg"
  "msg/CompactRiskCostMap.msg"
  "msg/MethodResult.msg"
  "msg/SkippedFrame.msg"
  "msg/EvaluationSummary.msg"
  "action/ComputePathToPose.action"
  DEPENDENCIES builtin_interfaces std_msgs nav_msgs geometry_msgs action_msgs
)

# Second part of the workaround: with the venv inside this checkout, the numpy include path
# of the generated Python typesupport lies in the source tree, which CMake refuses to export.
# Mark such paths build-only.
set(_py_target ${PROJECT_NAME}__rosidl_generator_py)
if(TARGET ${_py_target})
  get_target_property(_dirs ${_py_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs)
    set(_fixed "")
    foreach(_dir IN LISTS _dirs)
      string(FIND "${_dir}" "${CMAKE_SOURCE_DIR}/" _pos)
      if(_pos EQUAL 0)
        list(APPEND _fixed "$<BUILD_INTERFACE:${_dir}>")
      else()
        list(APPEND _fixed "${_dir}")
      endif()
    endforeach()
    set_target_properties(${_py_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endif()
endif()

# The hand-written Python package shares the directory of the generated riskaware_nav.msg.
_ament_cmake_python_get_python_install_dir()
install(DIRECTORY riskaware_nav/
  DESTINATION ${PYTHON_INSTALL_DIR}/riskaware_nav
  PATTERN "__pycache__" EXCLUDE
  PATTERN "*.c" EXCLUDE
  PATTERN "*.so" EXCLUDE
)

# The planner's compiled core: plain C, loaded with ctypes by riskaware_nav/planning/planner.py.
add_library(riskaware_nav_astar MODULE riskaware_nav/planning/_astar.c)
set_target_properties(riskaware_nav_astar PROPERTIES OUTPUT_NAME _astar PREFIX "" C_STANDARD 99)
if(NOT CMAKE_BUILD_TYPE AND NOT MSVC)
  target_compile_options(riskaware_nav_astar PRIVATE -O2)  # colcon builds without a build type
endif()
install(TARGETS riskaware_nav_astar LIBRARY DESTINATION ${PYTHON_INSTALL_DIR}/riskaware_nav/planning)

# The fusion's compiled core, loaded by riskaware_nav/maps/fusion.py.
add_library(riskaware_nav_fusion MODULE riskaware_nav/maps/_fusion.c)
set_target_properties(riskaware_nav_fusion PROPERTIES OUTPUT_NAME _fusion PREFIX "" C_STANDARD 99)
if(NOT CMAKE_BUILD_TYPE AND NOT MSVC)
  target_compile_options(riskaware_nav_fusion PRIVATE -O2)
endif()
if(NOT MSVC)
  target_link_libraries(riskaware_nav_fusion m)
endif()
install(TARGETS riskaware_nav_fusion LIBRARY DESTINATION ${PYTHON_INSTALL_DIR}/riskaware_nav/maps)

install(PROGRAMS
  scripts/segmentation_node
  scripts/planner_node
  scripts/evaluator_node
  scripts/mapping_node
  DESTINATION lib/${PROJECT_NAME}
)
install(PROGRAMS scripts/riskaware-nav DESTINATION bin)
install(DIRECTORY config launch bags DESTINATION share/${PROJECT_NAME})

# `colcon test`: every test file of the suite is a CTest test (pytest, results in
# `colcon test-result`), run from the source folder against this package's install.
# Select some with `colcon test --ctest-args -R 'test_costmap|test_grid'`.
if(BUILD_TESTING)
  find_package(ament_cmake_pytest REQUIRED)
  file(GLOB _test_files CONFIGURE_DEPENDS
    "${CMAKE_CURRENT_SOURCE_DIR}/test/test_*.py"
    "${CMAKE_CURRENT_SOURCE_DIR}/test/nodes/test_*.py")
  foreach(_test_file IN LISTS _test_files)
    get_filename_component(_test_name "${_test_file}" NAME_WE)
    ament_add_pytest_test(${_test_name} "${_test_file}"
      TIMEOUT 1200
      WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
      APPEND_ENV
        "AMENT_PREFIX_PATH=${CMAKE_INSTALL_PREFIX}"
        "PYTHONPATH=${CMAKE_INSTALL_PREFIX}/${PYTHON_INSTALL_DIR}"
        "PATH=${CMAKE_INSTALL_PREFIX}/bin"
    )
  endforeach()
endif()

ament_package()
