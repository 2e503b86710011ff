<?xml version="1.0"?>
<!-- The same kind of arm as a URDF (cylinder, box and sphere collision
     geometry, visual geometry apart, an empty flange link between the fore
     link and the tool as URDFs have), converted by make_assets.py with
     NVIDIA's urdf-usd-converter. -->
<robot name="urdf_arm">
  <link name="base_link">
    <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.08" length="0.1"/></geometry></collision>
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.09" length="0.1"/></geometry></visual>
  </link>
  <link name="upper_link">
    <collision><origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.04" length="0.4"/></geometry></collision>
    <visual><origin xyz="0.2 0 0"/><geometry><box size="0.42 0.1 0.1"/></geometry></visual>
  </link>
  <link name="fore_link">
    <collision><origin xyz="0.15 0 0"/><geometry><box size="0.3 0.06 0.06"/></geometry></collision>
  </link>
  <link name="flange"/>
  <link name="tool_link">
    <collision><origin xyz="0.03 0 0"/><geometry><sphere radius="0.03"/></geometry></collision>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base_link"/><child link="upper_link"/>
    <origin xyz="0 0 0.15"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="1"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_link"/><child link="fore_link"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="1"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="fore_link"/><child link="flange"/>
    <origin xyz="0.25 0 0"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="flange"/><child link="tool_link"/>
    <origin xyz="0.05 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.1" effort="10" velocity="1"/>
  </joint>
</robot>
