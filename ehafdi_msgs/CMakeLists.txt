cmake_minimum_required(VERSION 3.8)
project(ehafdi_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SampleBlock.msg"
  "msg/StepFeatures.msg"
  "msg/FaultHealth.msg"
  "msg/Health.msg"
  "msg/ActuatorState.msg"
  "msg/ThresholdTime.msg"
  "msg/FaultPrognosis.msg"
  "msg/Prognosis.msg"
  "msg/FleetHealth.msg"
  "srv/RecordMaintenance.srv"
  "srv/EvidenceBlocks.srv"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
