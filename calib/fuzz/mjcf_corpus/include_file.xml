<mujoco>
  <include file="other.xml"/>
  <worldbody><body name="b"><geom size="0.01"/></body></worldbody>
</mujoco>
