<?xml version="1.0"?>
<!-- Test copy of assets/cart_pendulum.urdf with Coulomb friction F = 2 N on the cart joint and the
     pole welded to the cart (a fixed joint: one body of 1.1 kg on the rail), for tests/plant_friction.rs.
     Cart-pendulum of paper 000 (adaptive MPC of a self-balancing cart-pendulum):
     cart 0.7 kg on a prismatic rail along x, pendulum 0.4 kg with its centre of mass 0.4 m from the
     pivot (a near point mass: 1e-5 kg m^2 about its centre), revolute about y (normal to the rail,
     gravity along -z). Pendulum angle 0 = upright; positive angle leans the pendulum towards +x.
     The linear model of paper 000 (eq. 13) is this robot's linearization with the pendulum's
     inertia about its centre neglected. -->
<robot name="cart_pendulum">
  <link name="rail"/>
  <joint name="cart" type="prismatic">
    <parent link="rail"/>
    <child link="cart"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-20" upper="20" effort="50" velocity="20"/>
    <dynamics damping="0" friction="2"/>
  </joint>
  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/>
    </inertial>
    <collision><geometry><box size="0.2 0.1 0.06"/></geometry></collision>
    <visual><geometry><box size="0.2 0.1 0.06"/></geometry></visual>
  </link>
  <joint name="pole" type="fixed">
    <parent link="cart"/>
    <child link="pole"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="pole">
    <inertial>
      <origin xyz="0 0 0.4" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>
    </inertial>
    <collision><origin xyz="0 0 0.4"/><geometry><sphere radius="0.02"/></geometry></collision>
    <visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.005" length="0.4"/></geometry></visual>
  </link>
  <joint name="pole_tip_joint" type="fixed">
    <parent link="pole"/>
    <child link="pole_tip"/>
    <origin xyz="0 0 0.4"/>
  </joint>
  <link name="pole_tip"/>
</robot>
