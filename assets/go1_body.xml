<!--
  What the Go1's trunk body holds, apart from its joints: cameras, inertia, the trunk
  geoms and the four legs. Included inside <body name="trunk"> by go1.xml (free joint)
  and go1_planar.xml (planar joints), so both robots are the same machine.
-->
<mujoco>
  <camera name="track" mode="trackcom" pos="0 -1.5 0.6" xyaxes="1 0 0 0 0.371 0.928"/>
  <camera name="front" pos="0.3 0 0.05" xyaxes="0 -1 0 0 0 1" fovy="90"/>
  <inertial pos="0.0116 0 0" mass="5.204" diaginertia="0.0168 0.063 0.0717"/>
  <site name="imu" pos="0 0 0" size="0.01"/>
  <geom name="trunk" class="collision" type="box" size="0.125 0.04 0.057"/>
  <geom name="trunk_visual_left" class="visual" type="cylinder" size="0.058 0.125" pos="0 0.02 0" quat="0.707107 0 0.707107 0"/>
  <geom name="trunk_visual_right" class="visual" type="cylinder" size="0.058 0.125" pos="0 -0.02 0" quat="0.707107 0 0.707107 0"/>
  <body name="FR_hip" pos="0.1881 -0.04675 0">
    <inertial pos="0 -0.002 0" mass="0.68" diaginertia="0.00048 0.00088 0.00059"/>
    <joint name="FR_abduction" class="abduction"/>
    <geom name="FR_hip_visual" class="visual" type="cylinder" size="0.046 0.02" quat="0.707107 0.707107 0 0"/>
    <body name="FR_thigh" pos="0 -0.08 0">
      <inertial pos="-0.003 0.002 -0.03" mass="1.009" diaginertia="0.0041 0.0040 0.0007"/>
      <joint name="FR_hip" class="hip"/>
      <geom name="FR_thigh_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.213" size="0.021"/>
      <body name="FR_calf" pos="0 0 -0.213">
        <inertial pos="0.003 0 -0.11" mass="0.196" diaginertia="0.0011 0.0011 0.00003"/>
        <joint name="FR_knee" class="knee"/>
        <geom name="FR_calf_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.013"/>
        <geom name="FR_calf" class="collision" type="capsule" fromto="0 0 -0.02 0 0 -0.19" size="0.015"/>
        <geom name="FR_foot" class="foot" pos="0 0 -0.213"/>
        <site name="FR_foot" pos="0 0 -0.213" size="0.01"/>
      </body>
    </body>
  </body>
  <body name="FL_hip" pos="0.1881 0.04675 0">
    <inertial pos="0 0.002 0" mass="0.68" diaginertia="0.00048 0.00088 0.00059"/>
    <joint name="FL_abduction" class="abduction"/>
    <geom name="FL_hip_visual" class="visual" type="cylinder" size="0.046 0.02" quat="0.707107 0.707107 0 0"/>
    <body name="FL_thigh" pos="0 0.08 0">
      <inertial pos="-0.003 -0.002 -0.03" mass="1.009" diaginertia="0.0041 0.0040 0.0007"/>
      <joint name="FL_hip" class="hip"/>
      <geom name="FL_thigh_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.213" size="0.021"/>
      <body name="FL_calf" pos="0 0 -0.213">
        <inertial pos="0.003 0 -0.11" mass="0.196" diaginertia="0.0011 0.0011 0.00003"/>
        <joint name="FL_knee" class="knee"/>
        <geom name="FL_calf_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.013"/>
        <geom name="FL_calf" class="collision" type="capsule" fromto="0 0 -0.02 0 0 -0.19" size="0.015"/>
        <geom name="FL_foot" class="foot" pos="0 0 -0.213"/>
        <site name="FL_foot" pos="0 0 -0.213" size="0.01"/>
      </body>
    </body>
  </body>
  <body name="RR_hip" pos="-0.1881 -0.04675 0">
    <inertial pos="0 -0.002 0" mass="0.68" diaginertia="0.00048 0.00088 0.00059"/>
    <joint name="RR_abduction" class="abduction"/>
    <geom name="RR_hip_visual" class="visual" type="cylinder" size="0.046 0.02" quat="0.707107 0.707107 0 0"/>
    <body name="RR_thigh" pos="0 -0.08 0">
      <inertial pos="-0.003 0.002 -0.03" mass="1.009" diaginertia="0.0041 0.0040 0.0007"/>
      <joint name="RR_hip" class="hip"/>
      <geom name="RR_thigh_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.213" size="0.021"/>
      <body name="RR_calf" pos="0 0 -0.213">
        <inertial pos="0.003 0 -0.11" mass="0.196" diaginertia="0.0011 0.0011 0.00003"/>
        <joint name="RR_knee" class="knee"/>
        <geom name="RR_calf_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.013"/>
        <geom name="RR_calf" class="collision" type="capsule" fromto="0 0 -0.02 0 0 -0.19" size="0.015"/>
        <geom name="RR_foot" class="foot" pos="0 0 -0.213"/>
        <site name="RR_foot" pos="0 0 -0.213" size="0.01"/>
      </body>
    </body>
  </body>
  <body name="RL_hip" pos="-0.1881 0.04675 0">
    <inertial pos="0 0.002 0" mass="0.68" diaginertia="0.00048 0.00088 0.00059"/>
    <joint name="RL_abduction" class="abduction"/>
    <geom name="RL_hip_visual" class="visual" type="cylinder" size="0.046 0.02" quat="0.707107 0.707107 0 0"/>
    <body name="RL_thigh" pos="0 0.08 0">
      <inertial pos="-0.003 -0.002 -0.03" mass="1.009" diaginertia="0.0041 0.0040 0.0007"/>
      <joint name="RL_hip" class="hip"/>
      <geom name="RL_thigh_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.213" size="0.021"/>
      <body name="RL_calf" pos="0 0 -0.213">
        <inertial pos="0.003 0 -0.11" mass="0.196" diaginertia="0.0011 0.0011 0.00003"/>
        <joint name="RL_knee" class="knee"/>
        <geom name="RL_calf_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.013"/>
        <geom name="RL_calf" class="collision" type="capsule" fromto="0 0 -0.02 0 0 -0.19" size="0.015"/>
        <geom name="RL_foot" class="foot" pos="0 0 -0.213"/>
        <site name="RL_foot" pos="0 0 -0.213" size="0.01"/>
      </body>
    </body>
  </body>
</mujoco>
