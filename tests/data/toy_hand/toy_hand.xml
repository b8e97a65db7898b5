<!-- A made-up three-finger hand for the tests of hand description files: each finger a base link on a
     hinge and a distal link on a second hinge, palm facing +z. -->
<mujoco model="toy_hand">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <joint axis="1 0 0" range="-1.2 1.2" damping="0.05" armature="0.001"/>
    <geom type="capsule" size="0.008" density="800"/>
  </default>
  <worldbody>
    <body name="palm" pos="0 0 0">
      <geom name="palm" type="box" size="0.04 0.04 0.005"/>
      <body name="a_base" pos="0 -0.03 0.005">
        <joint name="a_j1"/>
        <geom fromto="0 0 0 0 0 0.04"/>
        <body name="a_tip" pos="0 0 0.04">
          <joint name="a_j2"/>
          <geom name="a_pad" fromto="0 0 0 0 0.02 0.02"/>
          <site name="a_site" pos="0 0.02 0.02"/>
        </body>
      </body>
      <body name="b_base" pos="-0.026 0.015 0.005" euler="0 0 2.094">
        <joint name="b_j1"/>
        <geom fromto="0 0 0 0 0 0.04"/>
        <body name="b_tip" pos="0 0 0.04">
          <joint name="b_j2"/>
          <geom name="b_pad" fromto="0 0 0 0 0.02 0.02"/>
          <site name="b_site" pos="0 0.02 0.02"/>
        </body>
      </body>
      <body name="c_base" pos="0.026 0.015 0.005" euler="0 0 -2.094">
        <joint name="c_j1"/>
        <geom fromto="0 0 0 0 0 0.04"/>
        <body name="c_tip" pos="0 0 0.04">
          <joint name="c_j2"/>
          <geom name="c_pad" fromto="0 0 0 0 0.02 0.02"/>
          <site name="c_site" pos="0 0.02 0.02"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="a_j1_pos" joint="a_j1" kp="1"/>
  </actuator>
</mujoco>
