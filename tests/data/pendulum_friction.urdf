<?xml version="1.0"?>
<!-- Test copy of assets/pendulum.urdf with Coulomb joint friction F = 3 N m and no viscous damping
     (tests/plant_friction.rs; tests that need another F substitute the friction attribute).
     Simple pendulum of paper 003's pendulum study: m = 1 kg at l = 1 m (a near point mass:
     1e-5 kg m^2 about its centre), viscous joint damping b = 0.3 N m s/rad, revolute about y.
     Angle 0 = hanging straight down (centre of mass at -z); gravity comes from the world file. -->
<robot name="pendulum">
  <link name="base"/>
  <joint name="pendulum" type="continuous">
    <parent link="base"/>
    <child link="arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="100" velocity="100"/>
    <dynamics damping="0" friction="3"/>
  </joint>
  <link name="arm">
    <inertial>
      <origin xyz="0 0 -1.0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>
    </inertial>
    <collision><origin xyz="0 0 -1"/><geometry><sphere radius="0.05"/></geometry></collision>
    <visual><origin xyz="0 0 -0.5"/><geometry><cylinder radius="0.01" length="1.0"/></geometry></visual>
  </link>
  <joint name="bob_joint" type="fixed">
    <parent link="arm"/>
    <child link="bob"/>
    <origin xyz="0 0 -1"/>
  </joint>
  <link name="bob"/>
</robot>
