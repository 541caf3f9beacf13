<mujoco><worldbody><body name="a" pos="0 0"><geom size="0.01" foo="1"/></body></worldbody>
