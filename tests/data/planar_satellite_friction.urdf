<?xml version="1.0"?>
<!-- Test copy of assets/planar_satellite.urdf with Coulomb friction F = 1 N m on joint1
     (tests/plant_friction.rs). Free-floating planar satellite with a 2-link arm, paper 003 Table I:
     base 12.9 kg, Izz 0.208 kg m^2, base centre to joint 1: 0.327 m;
     link 1: 4.5 kg, Izz 0.32 kg m^2, 0.62 m; link 2: 1.5 kg, Izz 0.049 kg m^2, 0.6 m.
     Centres of mass at mid-length (links) and at the centre (base). Joints about z; at zero joint
     angles the arm lies straight along the base's +x axis. The out-of-plane moments (ixx, iyy) are
     not in the paper: chosen physical (triangle inequality) and irrelevant to planar motion.
     tip = end of link 2. Effort limit 100 N m (the NMPC bound of the paper). -->
<robot name="planar_satellite">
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
    <dynamics damping="0" friction="1"/>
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
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
