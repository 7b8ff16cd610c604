<!--
  The 2-D Go1 (double jump): the same body, legs and actuators as go1.xml, but the trunk
  keeps only 3 DoF, forward x, height z and pitch, through two slide joints and a hinge in
  place of the free joint. The env mirrors the left legs onto the right ones (RobotSpec
  GO1_PLANAR), so the robot moves in the sagittal plane with symmetric legs.
-->
<mujoco model="go1_planar">
  <include file="go1_defaults.xml"/>

  <worldbody>
    <body name="trunk" pos="0 0 0" childclass="go1">
      <joint name="root_x" type="slide" axis="1 0 0" damping="0" armature="0" frictionloss="0"/>
      <joint name="root_z" type="slide" axis="0 0 1" damping="0" armature="0" frictionloss="0"/>
      <joint name="root_pitch" type="hinge" axis="0 1 0" damping="0" armature="0" frictionloss="0"/>
      <include file="go1_body.xml"/>
    </body>
  </worldbody>

  <include file="go1_actuators.xml"/>

  <keyframe>
    <key name="home"
         qpos="0 0.278 0  -0.1 0.9 -1.8  0.1 0.9 -1.8  -0.1 0.9 -1.8  0.1 0.9 -1.8"
         ctrl="-0.1 0.9 -1.8  0.1 0.9 -1.8  -0.1 0.9 -1.8  0.1 0.9 -1.8"/>
  </keyframe>
</mujoco>
