<?xml version="1.0"?>
<!-- A 2 kg block whose collision shape is a mesh (tests/data/meshes/cube.obj scaled to
     0.4 x 0.2 x 0.1 m), resolved through package://, for ground-contact tests. -->
<robot name="mesh_box">
  <link name="block">
    <inertial>
      <mass value="2.0"/>
      <inertia ixx="0.00833" ixy="0" ixz="0" iyy="0.02833" iyz="0" izz="0.03333"/>
    </inertial>
    <collision>
      <geometry><mesh filename="package://data/meshes/cube.obj" scale="0.4 0.2 0.1"/></geometry>
    </collision>
  </link>
</robot>
