<!-- A small arm for cadlink's converter tests: capsule, cylinder, box and
     sphere collision geoms, three hinges and a slide, all limited, and a
     body with no geometry (the flange) between the fore arm and the finger.
     Converted to USD by make_assets.py with NVIDIA's mujoco-usd-converter. -->
<mujoco model="arm">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base" pos="0 0 0">
      <geom name="base_geom" type="cylinder" size="0.08 0.05" pos="0 0 0.05"/>
      <body name="shoulder" pos="0 0 0.1">
        <joint name="pan" type="hinge" axis="0 0 1" range="-3 3"/>
        <geom name="shoulder_geom" type="capsule" fromto="0 0 0 0 0 0.3" size="0.05"/>
        <body name="upper" pos="0 0 0.3">
          <joint name="lift" type="hinge" axis="0 1 0" range="-2 2"/>
          <geom name="upper_geom" type="capsule" fromto="0 0 0 0.4 0 0" size="0.04"/>
          <body name="fore" pos="0.4 0 0">
            <joint name="elbow" type="hinge" axis="0 1 0" range="-2.5 2.5"/>
            <geom name="fore_geom" type="capsule" fromto="0 0 0 0.3 0 0" size="0.035"/>
            <geom name="wrist_geom" type="box" size="0.03 0.04 0.04" pos="0.3 0 0"/>
            <body name="flange" pos="0.25 0 0">
              <body name="finger" pos="0.05 0 0">
                <joint name="reach" type="slide" axis="1 0 0" range="0 0.15"/>
                <geom name="finger_geom" type="sphere" size="0.025" pos="0.08 0 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
