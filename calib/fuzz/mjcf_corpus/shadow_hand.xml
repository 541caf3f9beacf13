<!--
  Shadow Dexterous Hand / ADROIT class right hand, 24 joints, for calibration.

  Written from the geometry in docs/formats.md §1 (which follows Shadow's own description); links are
  capsules, spheres and boxes, no meshes. It is a kinematic model first: contacts are disabled and
  the masses are rough (density-derived), good enough to simulate but not for dynamics work.

  Frames (all body frames at the zero pose are parallel to the world frame, except the thumb):
    +z  along the fingers (from the wrist toward the fingertips)
    +x  toward the thumb side (radial)
    +y  = z cross x: out of the back of the hand (dorsal); -y is the palm side.
  The forearm is fixed to the world; its frame is the world frame. The palm frame has its origin on
  the WRJ1 axis; the knuckle, metacarpal and thumb-base positions below are in the palm frame.

  Joint axes and signs (right-hand rule about the axis, positive angle):
    flexion (xFJ3, xFJ2, xFJ1, WRJ1)  axis +x: rotating +z toward -y bends the digit toward the
                                      palm, so positive = flexion.
    knuckle ab/adduction (xFJ4)       FF, MF axis -y; RF, LF axis +y (Shadow's convention): a
                                      positive angle moves FF, RF and LF toward the middle finger and
                                      MF toward the ring finger.
    wrist yaw (WRJ2)                  axis +y: positive moves the fingers toward the thumb (radial).
    LF metacarpal (LFJ5)              axis (sin 35, 0, cos 35): positive lifts the LF knuckle toward
                                      the palm side (cups the palm).
    thumb                             the base frame is the palm frame turned +45 deg about y, so the
                                      thumb's +z' points up and out toward +x. THJ5 axis -z'
                                      (rotation of the whole thumb), THJ4 and THJ3 axis +x' (positive
                                      swings the thumb toward the palm side, -y), THJ2 and THJ1
                                      axis -y' (positive bends toward -x', across the palm).

  Angles in this file are in degrees (compiler angle="degree"); MuJoCo stores radians.
  Sites: <digit>_knuckle (J4/J3 point), <finger>_pip, <finger>_dip, <digit>_tip (the fingertip end
  point, where the kinematic extensions start), lf_metacarpal, th_base, th_hub, th_ip, wrist (WRJ2)
  and palm (WRJ1). See README.md beside this file.
-->
<mujoco model="shadow_hand">
  <compiler angle="degree" inertiafromgeom="true" boundmass="0.001" boundinertia="1e-7"/>
  <option timestep="0.002"/>

  <default>
    <joint type="hinge" limited="true" damping="0.05" armature="0.0002"/>
    <!-- Kinematics only: no collisions between the (overlapping) link shapes. -->
    <geom contype="0" conaffinity="0" density="1100" rgba="0.75 0.75 0.78 1"/>
    <site type="sphere" size="0.002" rgba="1 0.3 0.3 1" group="3"/>
    <default class="flexion">
      <joint axis="1 0 0"/>
    </default>
    <default class="knuckle">
      <joint range="-20 20"/>
    </default>
    <default class="proximal">
      <joint axis="1 0 0" range="-15 90"/>
    </default>
    <default class="middle_distal">
      <joint axis="1 0 0" range="0 90"/>
    </default>
    <default class="distal_link">
      <!-- Ends in a hemisphere of radius 0.01 whose far end is the fingertip (z = 0.026). -->
      <geom type="capsule" fromto="0 0 0 0 0 0.016" size="0.01" rgba="0.2 0.2 0.22 1"/>
    </default>
  </default>

  <worldbody>
    <!-- Forearm: fixed to the world, the root of the tree. WRJ2 sits 0.21 m up its axis. -->
    <body name="forearm">
      <geom type="capsule" fromto="0 0 0.03 0 0 0.17" size="0.03"/>
      <body name="wrist" pos="0 0 0.21">
        <joint name="WRJ2" axis="0 1 0" range="-28 10"/>
        <site name="wrist"/>
        <geom type="capsule" fromto="-0.02 0 0.017 0.02 0 0.017" size="0.013"/>

        <!-- Palm frame: origin on the WRJ1 axis, 0.034 above WRJ2. -->
        <body name="palm" pos="0 0 0.034">
          <joint name="WRJ1" class="flexion" range="-40 28"/>
          <site name="palm"/>
          <geom type="box" pos="0.006 0 0.048" size="0.039 0.011 0.048"/>

          <!-- First finger. J4 (knuckle) and J3 (MCP) share one point; then proximal 0.045,
               middle 0.025, distal origin to tip 0.026. -->
          <body name="ffknuckle" pos="0.033 0 0.095">
            <joint name="FFJ4" class="knuckle" axis="0 -1 0"/>
            <site name="ff_knuckle"/>
            <geom type="sphere" size="0.008"/>
            <body name="ffproximal">
              <joint name="FFJ3" class="proximal"/>
              <geom type="capsule" fromto="0 0 0.005 0 0 0.04" size="0.009"/>
              <body name="ffmiddle" pos="0 0 0.045">
                <joint name="FFJ2" class="middle_distal"/>
                <site name="ff_pip"/>
                <geom type="capsule" fromto="0 0 0.004 0 0 0.021" size="0.0085"/>
                <body name="ffdistal" pos="0 0 0.025">
                  <joint name="FFJ1" class="middle_distal"/>
                  <site name="ff_dip"/>
                  <geom class="distal_link"/>
                  <site name="ff_tip" pos="0 0 0.026"/>
                </body>
              </body>
            </body>
          </body>

          <!-- Middle finger: same links as FF. -->
          <body name="mfknuckle" pos="0.011 0 0.099">
            <joint name="MFJ4" class="knuckle" axis="0 -1 0"/>
            <site name="mf_knuckle"/>
            <geom type="sphere" size="0.008"/>
            <body name="mfproximal">
              <joint name="MFJ3" class="proximal"/>
              <geom type="capsule" fromto="0 0 0.005 0 0 0.04" size="0.009"/>
              <body name="mfmiddle" pos="0 0 0.045">
                <joint name="MFJ2" class="middle_distal"/>
                <site name="mf_pip"/>
                <geom type="capsule" fromto="0 0 0.004 0 0 0.021" size="0.0085"/>
                <body name="mfdistal" pos="0 0 0.025">
                  <joint name="MFJ1" class="middle_distal"/>
                  <site name="mf_dip"/>
                  <geom class="distal_link"/>
                  <site name="mf_tip" pos="0 0 0.026"/>
                </body>
              </body>
            </body>
          </body>

          <!-- Ring finger: same links; the knuckle axis is mirrored (+y). -->
          <body name="rfknuckle" pos="-0.011 0 0.095">
            <joint name="RFJ4" class="knuckle" axis="0 1 0"/>
            <site name="rf_knuckle"/>
            <geom type="sphere" size="0.008"/>
            <body name="rfproximal">
              <joint name="RFJ3" class="proximal"/>
              <geom type="capsule" fromto="0 0 0.005 0 0 0.04" size="0.009"/>
              <body name="rfmiddle" pos="0 0 0.045">
                <joint name="RFJ2" class="middle_distal"/>
                <site name="rf_pip"/>
                <geom type="capsule" fromto="0 0 0.004 0 0 0.021" size="0.0085"/>
                <body name="rfdistal" pos="0 0 0.025">
                  <joint name="RFJ1" class="middle_distal"/>
                  <site name="rf_dip"/>
                  <geom class="distal_link"/>
                  <site name="rf_tip" pos="0 0 0.026"/>
                </body>
              </body>
            </body>
          </body>

          <!-- Little finger: a metacarpal joint (LFJ5) on a tilted axis in the palm, the knuckle
               0.0658 further along z, then the same links as the other fingers. -->
          <body name="lfmetacarpal" pos="-0.033 0 0.0207">
            <joint name="LFJ5" axis="0.5736 0 0.8192" range="0 45"/>
            <site name="lf_metacarpal"/>
            <geom type="capsule" fromto="0 0 0.006 0 0 0.056" size="0.011"/>
            <body name="lfknuckle" pos="0 0 0.0658">
              <joint name="LFJ4" class="knuckle" axis="0 1 0"/>
              <site name="lf_knuckle"/>
              <geom type="sphere" size="0.008"/>
              <body name="lfproximal">
                <joint name="LFJ3" class="proximal"/>
                <geom type="capsule" fromto="0 0 0.005 0 0 0.04" size="0.009"/>
                <body name="lfmiddle" pos="0 0 0.045">
                  <joint name="LFJ2" class="middle_distal"/>
                  <site name="lf_pip"/>
                  <geom type="capsule" fromto="0 0 0.004 0 0 0.021" size="0.0085"/>
                  <body name="lfdistal" pos="0 0 0.025">
                    <joint name="LFJ1" class="middle_distal"/>
                    <site name="lf_dip"/>
                    <geom class="distal_link"/>
                    <site name="lf_tip" pos="0 0 0.026"/>
                  </body>
                </body>
              </body>
            </body>
          </body>

          <!-- Thumb: base frame turned +45 deg about y. THJ5 and THJ4 share the base point, THJ3
               and THJ2 the hub point 0.038 along z'; distal joint 0.032 further; tip +0.0275. -->
          <body name="thbase" pos="0.034 -0.0086 0.029" axisangle="0 1 0 45">
            <joint name="THJ5" axis="0 0 -1" range="-60 60"/>
            <site name="th_base"/>
            <geom type="sphere" size="0.012"/>
            <body name="thproximal">
              <joint name="THJ4" class="flexion" range="0 70"/>
              <geom type="capsule" fromto="0 0 0.004 0 0 0.034" size="0.0105"/>
              <body name="thhub" pos="0 0 0.038">
                <joint name="THJ3" class="flexion" range="-12 12"/>
                <site name="th_hub"/>
                <geom type="sphere" size="0.01"/>
                <body name="thmiddle">
                  <joint name="THJ2" axis="0 -1 0" range="-40 40"/>
                  <geom type="capsule" fromto="0 0 0.004 0 0 0.028" size="0.009"/>
                  <body name="thdistal" pos="0 0 0.032">
                    <joint name="THJ1" axis="0 -1 0" range="-15 90"/>
                    <site name="th_ip"/>
                    <geom type="capsule" fromto="0 0 0 0 0 0.0175" size="0.01"
                          rgba="0.2 0.2 0.22 1"/>
                    <site name="th_tip" pos="0 0 0.0275"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
