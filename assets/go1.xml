<!--
  Go1-class quadruped for mjx-skills, written from published Unitree Go1
  dimensions (link lengths, masses, joint limits, motor torque limits).
  Meant to be pulled into a scene with <include file="go1.xml"/>.

  Every geom has contype="0" conaffinity="0": the scene declares the contacts it
  needs as explicit <contact><pair> elements, which keeps MJX collision cheap.
  Collision geoms: the trunk box, the foot spheres, and calf capsules (which only
  scenes with obstacles pair with anything: a leg swept through an obstacle must count).
  Legs are ordered FR, FL, RR, RL everywhere (joints, actuators, keyframe).
-->
<mujoco model="go1">
  <include file="go1_defaults.xml"/>

  <worldbody>
    <body name="trunk" pos="0 0 0.445" childclass="go1">
      <freejoint name="root"/>
      <include file="go1_body.xml"/>
    </body>
  </worldbody>

  <include file="go1_actuators.xml"/>

  <keyframe>
    <key name="home"
         qpos="0 0 0.278 1 0 0 0  -0.1 0.9 -1.8  0.1 0.9 -1.8  -0.1 0.9 -1.8  0.1 0.9 -1.8"
         ctrl="-0.1 0.9 -1.8  0.1 0.9 -1.8  -0.1 0.9 -1.8  0.1 0.9 -1.8"/>
  </keyframe>
</mujoco>
