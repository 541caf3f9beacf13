<mujoco model="two">
  <compiler angle="degree"/>
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 0 1" range="-90 90" limited="true"/>
      <geom type="capsule" fromto="0 0 0 0.05 0 0" size="0.01"/>
      <body name="tip" pos="0.05 0 0">
        <joint name="s1" type="slide" axis="1 0 0" range="0 0.02" limited="true"/>
        <geom type="sphere" size="0.01"/>
        <site name="tip_site" pos="0.01 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
