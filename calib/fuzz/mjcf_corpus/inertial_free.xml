<mujoco>
  <worldbody>
    <body name="floating">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>
      <body name="child" pos="0 0 0.1">
        <joint name="ball" type="ball"/>
        <joint name="h" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
      </body>
    </body>
  </worldbody>
</mujoco>
