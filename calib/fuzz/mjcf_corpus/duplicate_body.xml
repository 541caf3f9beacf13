<mujoco><worldbody><body name="a"><geom size="0.01"/></body>
<body name="a"><geom size="0.01"/></body></worldbody></mujoco>
