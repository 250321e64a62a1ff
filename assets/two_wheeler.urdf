<?xml version="1.0"?>
<!-- A heavy two-wheeled self-balancing robot after Okulski & Lawrynczuk (2018, seed paper 001):
     more than 30 kg (two lead batteries), tall body, two driven wheels. The paper prints no
     dimensions; these are ours: a 0.30 x 0.40 x 0.90 m body of 30 kg whose centre of mass is
     0.40 m above the axle, two 0.15 m wheels of 2.5 kg 0.25 m either side of the centre (35 kg in
     all). The root link `body` has its frame on the axle; the world gives it a floating root so
     the robot stands on the ground and balances through wheel-ground friction only. Wheel axes
     are +y: a positive wheel speed rolls the robot towards +x; a positive pitch leans the top
     towards +x. The effort limits are the drive command's (the motor model of the world turns a
     command in [-1, 1] into torque). -->
<robot name="two_wheeler">
  <link name="body">
    <inertial>
      <origin xyz="0 0 0.40"/>
      <mass value="30.0"/>
      <!-- solid box 0.30 x 0.40 x 0.90 m: m (b^2 + c^2) / 12 about each axis -->
      <inertia ixx="2.425" ixy="0" ixz="0" iyy="2.25" iyz="0" izz="0.625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.60"/>
      <geometry><box size="0.30 0.40 0.90"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.60"/>
      <geometry><box size="0.30 0.40 0.90"/></geometry>
    </collision>
  </link>
  <link name="wheel_left">
    <inertial>
      <mass value="2.5"/>
      <!-- solid cylinder r = 0.15 m, h = 0.06 m, axis along the joint's y: m r^2 / 2 about it,
           m (3 r^2 + h^2) / 12 about the others -->
      <inertia ixx="0.01481" ixy="0" ixz="0" iyy="0.028125" iyz="0" izz="0.01481"/>
    </inertial>
    <visual>
      <origin rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
    </visual>
    <collision>
      <origin rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
    </collision>
  </link>
  <link name="wheel_right">
    <inertial>
      <mass value="2.5"/>
      <inertia ixx="0.01481" ixy="0" ixz="0" iyy="0.028125" iyz="0" izz="0.01481"/>
    </inertial>
    <visual>
      <origin rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
    </visual>
    <collision>
      <origin rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="wheel_left" type="continuous">
    <parent link="body"/>
    <child link="wheel_left"/>
    <origin xyz="0 0.25 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="1.0" velocity="30"/>
  </joint>
  <joint name="wheel_right" type="continuous">
    <parent link="body"/>
    <child link="wheel_right"/>
    <origin xyz="0 -0.25 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="1.0" velocity="30"/>
  </joint>
</robot>
