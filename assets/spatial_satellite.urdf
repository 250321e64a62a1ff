<?xml version="1.0"?>
<!-- Spatial variant of the planar satellite: a third link (0.5 kg, 0.3 m) on joint3 about y,
     orthogonal to joints 1 and 2 (about z). tip at link 3's end. -->
<robot name="spatial_satellite">
  <link name="base">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="12.9"/>
      <inertia ixx="0.208" ixy="0" ixz="0" iyy="0.208" iyz="0" izz="0.208"/>
    </inertial>
    <collision><geometry><box size="0.5 0.5 0.2"/></geometry></collision>
    <visual><geometry><box size="0.5 0.5 0.2"/></geometry></visual>
  </link>
  <joint name="joint1" type="continuous">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0.327 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="100" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.31 0 0" rpy="0 0 0"/>
      <mass value="4.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.32" iyz="0" izz="0.32"/>
    </inertial>
    <collision><origin xyz="0.31 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.03" length="0.62"/></geometry></collision>
    <visual><origin xyz="0.31 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.03" length="0.62"/></geometry></visual>
  </link>
  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.62 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="100" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.049" iyz="0" izz="0.049"/>
    </inertial>
    <collision><origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.02" length="0.6"/></geometry></collision>
    <visual><origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.02" length="0.6"/></geometry></visual>
  </link>
  <joint name="joint3" type="continuous">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="100" velocity="10"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.00375" iyz="0" izz="0.00375"/>
    </inertial>
    <collision><origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.02" length="0.3"/></geometry></collision>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="link3"/>
    <child link="tip"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
