<?xml version="1.0"?>
<!-- Planar double pendulum for the model tests: joints about y, links hanging along -z at zero
     angles. link1: 1.3 kg, CoM 0.35 m, Iyy 0.02, length 0.8 m; link2: 0.7 kg, CoM 0.3 m, Iyy 0.01.
     The pivot is offset and rotated about y to check that the base placement does not matter. -->
<robot name="double_pendulum">
  <link name="world_base"/>
  <joint name="mount" type="fixed">
    <parent link="world_base"/>
    <child link="mount_plate"/>
    <origin xyz="0.1 -0.2 1.5" rpy="0 0 0"/>
  </joint>
  <link name="mount_plate">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="j1" type="continuous">
    <parent link="mount_plate"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.35"/>
      <mass value="1.3"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.015"/>
    </inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -0.8" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.2"/>
      <mass value="0.4"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/>
    </inertial>
  </link>
  <!-- a second body fixed to link 2, merged by the model: 0.3 kg at 0.4333.. m so that link 2
       totals 0.7 kg with its CoM at 0.3 m (0.4 * 0.2 + 0.3 * 0.43333 = 0.21 = 0.7 * 0.3) -->
  <joint name="weight_joint" type="fixed">
    <parent link="link2"/>
    <child link="weight"/>
    <origin xyz="0 0 -0.4333333333333333" rpy="0 0 0"/>
  </joint>
  <link name="weight">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0 0 -0.6"/>
  </joint>
  <link name="tip"/>
</robot>
