<?xml version="1.0"?>
<package format="2">
  <name>rrbot_description</name>
  <version>0.1.0</version>
  <description>A two-link revolute-revolute arm after the Gazebo ROS tutorial's RRBot, written for mpc-testbed from its published dimensions; simple generated meshes.</description>
  <maintainer email="none@example.invalid">mpc-testbed</maintainer>
  <license>MIT OR Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
</package>
