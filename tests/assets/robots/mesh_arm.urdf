<?xml version="1.0"?>
<!-- A four-joint arm whose links collide as STL triangle meshes (issue 16),
     its meshes written by mesh_arm.py, converted by make_assets.py with NVIDIA's
     urdf-usd-converter. -->
<robot name="mesh_arm">
  <link name="base_link">
    <collision><origin xyz="0 0 0.1"/><geometry><mesh filename="meshes/base.stl"/></geometry></collision>
    <visual><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.11" length="0.2"/></geometry></visual>
  </link>
  <link name="turret_link">
    <collision><origin xyz="0 0 0.075"/><geometry><mesh filename="meshes/turret.stl"/></geometry></collision>
    <visual><origin xyz="0 0 0.075"/><geometry><mesh filename="meshes/turret.stl"/></geometry></visual>
  </link>
  <link name="upper_link">
    <collision><origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/><geometry><mesh filename="meshes/upper.stl"/></geometry></collision>
    <visual><origin xyz="0.25 0 0"/><geometry><box size="0.6 0.12 0.12"/></geometry></visual>
  </link>
  <link name="fore_link">
    <collision><origin xyz="0 0 0"/><geometry><mesh filename="meshes/fore.stl"/></geometry></collision>
  </link>
  <link name="tool_link">
    <collision><origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/><geometry><mesh filename="meshes/tool_mm.stl" scale="0.001 0.001 0.001"/></geometry></collision>
  </link>
  <joint name="pan" type="revolute">
    <parent link="base_link"/><child link="turret_link"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/>
  </joint>
  <joint name="lift" type="revolute">
    <parent link="turret_link"/><child link="upper_link"/>
    <origin xyz="0 0 0.15"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="1"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_link"/><child link="fore_link"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="1"/>
  </joint>
  <joint name="wrist" type="revolute">
    <parent link="fore_link"/><child link="tool_link"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="1"/>
  </joint>
</robot>
