<mujoco>
  <worldbody>
    <body name="a">
      <joint name="j" type="hinge" axis="0 0 0"/>
      <geom size="0.01"/>
    </body>
  </worldbody>
</mujoco>
