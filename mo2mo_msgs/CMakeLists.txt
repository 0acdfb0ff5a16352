cmake_minimum_required(VERSION 3.19)
project(mo2mo_msgs)

# The Jazzy PyPI wheels' imported targets name include dirs of the wheels' build machine: drop
# those at the end of configure, so colcon builds this over the wheels too (no-op on a ROS install).
if(NOT COMMAND mo2mo_drop_missing_imported_includes)
  include(cmake/drop_missing_imported_includes.cmake)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(diagnostic_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RobotState.msg"
  "msg/RobotCommand.msg"
  "msg/AxisSummary.msg"
  "msg/LoopStatus.msg"
  "srv/Translate.srv"
  "srv/StartRecording.srv"
  "srv/StopRecording.srv"
  "srv/SetMode.srv"
  "srv/StepSimulation.srv"
  "action/Replay.action"
  "action/WriteCharacter.action"
  DEPENDENCIES std_msgs builtin_interfaces diagnostic_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
