<?xml version="1.0"?>
<package format="3">
  <name>leg_description</name>
  <version>0.1.0</version>
  <description>One quadruped leg (hip ab/ad, hip, knee) with Mini-Cheetah-like dimensions, on a fixed test stand, for mpc-testbed; simple generated meshes.</description>
  <maintainer email="none@example.invalid">mpc-testbed</maintainer>
  <license>MIT OR Apache-2.0</license>
</package>
