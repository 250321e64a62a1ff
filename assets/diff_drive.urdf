<?xml version="1.0"?>
<!-- Differential-drive wheeled robot for paper 004 (Kuehne, Lages, Gomes da Silva: trajectory
     tracking of a unicycle-type mobile robot by MPC). The paper gives only the kinematic model, so
     every number here is ours, sized like a small indoor research robot (a Pioneer-class base,
     scaled down): chassis 4 kg, a 0.30 x 0.16 x 0.08 m box whose centre is 5 cm behind and 3 cm
     above the axle; two driven wheels of radius 0.05 m, 0.02 m wide, 0.2 kg, on continuous joints
     about y at y = +-0.115 m (track 0.23 m), torque limit 1.5 N m each; a passive ball caster of
     radius 0.025 m, 0.2 m behind the axle, free to roll about x and y (two passive continuous
     joints through the ball's centre, an intermediate 0.05 kg fork), so it adds no steering torque.
     The base link frame is at the axle midpoint, at axle height (0.05 m above the ground at rest):
     its x, y and yaw are the unicycle's pose. Inertias are the solid-box, solid-cylinder and
     solid-sphere formulas for these masses and sizes. About 25 % of the weight rests on the caster. -->
<robot name="diff_drive">
  <link name="chassis">
    <inertial>
      <origin xyz="-0.05 0 0.03"/>
      <mass value="4.0"/>
      <inertia ixx="0.01067" ixy="0" ixz="0" iyy="0.03213" iyz="0" izz="0.03853"/>
    </inertial>
    <collision><origin xyz="-0.05 0 0.03"/><geometry><box size="0.30 0.16 0.08"/></geometry></collision>
    <visual><origin xyz="-0.05 0 0.03"/><geometry><box size="0.30 0.16 0.08"/></geometry></visual>
  </link>

  <joint name="left_wheel" type="continuous">
    <parent link="chassis"/>
    <child link="left_wheel"/>
    <origin xyz="0 0.115 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="1.5" velocity="20"/>
  </joint>
  <link name="left_wheel">
    <inertial>
      <mass value="0.2"/>
      <inertia ixx="1.317e-4" ixy="0" ixz="0" iyy="2.5e-4" iyz="0" izz="1.317e-4"/>
    </inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.05" length="0.02"/></geometry></collision>
    <visual><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.05" length="0.02"/></geometry></visual>
  </link>

  <joint name="right_wheel" type="continuous">
    <parent link="chassis"/>
    <child link="right_wheel"/>
    <origin xyz="0 -0.115 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="1.5" velocity="20"/>
  </joint>
  <link name="right_wheel">
    <inertial>
      <mass value="0.2"/>
      <inertia ixx="1.317e-4" ixy="0" ixz="0" iyy="2.5e-4" iyz="0" izz="1.317e-4"/>
    </inertial>
    <collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.05" length="0.02"/></geometry></collision>
    <visual><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.05" length="0.02"/></geometry></visual>
  </link>

  <joint name="caster_roll" type="continuous">
    <parent link="chassis"/>
    <child link="caster_fork"/>
    <origin xyz="-0.2 0 -0.025"/>
    <axis xyz="1 0 0"/>
  </joint>
  <link name="caster_fork">
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/>
    </inertial>
  </link>
  <joint name="caster_pitch" type="continuous">
    <parent link="caster_fork"/>
    <child link="caster_ball"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="caster_ball">
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="1.25e-5" ixy="0" ixz="0" iyy="1.25e-5" iyz="0" izz="1.25e-5"/>
    </inertial>
    <collision><geometry><sphere radius="0.025"/></geometry></collision>
    <visual><geometry><sphere radius="0.025"/></geometry></visual>
  </link>
</robot>
