<mujoco>
  <asset>
    <mesh name="m" file="meshes/missing.stl"/>
    <texture name="t" type="2d" file="missing.png"/>
    <material name="mat" texture="t"/>
  </asset>
  <worldbody>
    <body name="b">
      <joint name="j" type="hinge"/>
      <geom type="mesh" mesh="m" material="mat"/>
      <geom type="sphere" size="0.01"/>
    </body>
  </worldbody>
</mujoco>
