#md" file="mg"/>
    <robot nmea="j2 0 0"/>
ÿÿÿÿÿÿÿÿÿÿÿÿ >
  </worldbody>
</mujoco>
