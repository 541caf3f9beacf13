<mujoco model="classes">
  <compiler angle="radian" inertiafromgeom="true"/>
  <default>
    <joint damping="0.1" limited="true"/>
    <default class="finger">
      <joint type="hinge" range="0 1.57"/>
      <geom type="capsule" size="0.008 0.02"/>
    </default>
  </default>
  <worldbody>
    <body name="palm" childclass="finger" quat="1 0 0 0">
      <geom type="box" size="0.04 0.01 0.05"/>
      <body name="prox" pos="0 0 0.05" euler="0 0.1 0">
        <joint name="J2"/>
        <geom/>
        <body name="dist" pos="0 0 0.04" axisangle="1 0 0 0.2">
          <joint name="J1"/>
          <geom/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
