<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!-- The message types of rtmaster's MCAP logs and live view that are not standard ROS 2 types.
     Build it in a colcon workspace (copy or link this folder as src/rtmaster_msgs) so that
     `ros2 bag play` and other ROS 2 tools can publish /rtmaster/controller_state and
     /rtmaster/cycle_timing. The .msg files are the ones the logger embeds in every file.
     0.2.0: float32 arrays and durations, ControllerState without q_meas_rad (log format 2,
     docs/logging.md); logs of 0.1.0 carry their own definitions and still decode by them. -->
<package format="3">
  <name>rtmaster_msgs</name>
  <version>0.2.0</version>
  <description>rtmaster's logged message types: ControllerState (one control cycle, every joint) and CycleTiming (timing and bus health of one cycle).</description>
  <maintainer email="rtmaster@example.com">rtmaster maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>std_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
