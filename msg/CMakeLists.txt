# rtmaster_msgs: the ROS 2 interface package of rtmaster's logged message types (see package.xml).
cmake_minimum_required(VERSION 3.8)
project(rtmaster_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ControllerState.msg"
  "msg/CycleTiming.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
