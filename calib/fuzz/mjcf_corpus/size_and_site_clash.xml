<mujoco><size nstack="1000"/><option timestep="0.002"/><worldbody><body name="b"><site name="marker:fuzz_m0"/><joint name="j" type="hinge"/><geom size="0.01"/></body></worldbody></mujoco>
