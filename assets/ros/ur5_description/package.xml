<?xml version="1.0"?>
<package format="2">
  <name>ur5_description</name>
  <version>0.1.0</version>
  <description>A UR5-like 6-DoF arm for mpc-testbed, written from the UR5's published DH table and link masses; simple generated meshes.</description>
  <maintainer email="none@example.invalid">mpc-testbed</maintainer>
  <license>MIT OR Apache-2.0</license>
  <buildtool_depend>catkin</buildtool_depend>
</package>
