<!--
  Double-jump scene for the 2-D Go1 (go1_planar.xml): the floor, a first step and a
  higher platform right behind it, as two mocap bodies whose heights the task sets from
  mu at each reset (tall boxes lowered so their tops sit at the heights, see
  scene_obstacle.xml). The step's front face is 1.2 m ahead of the start and it is 0.8 m
  deep; the platform starts where the step ends and runs on for 10 m.

  Contacts, all explicit pairs: feet and trunk with the floor, and trunk, feet and calves
  with the step and with the platform.
-->
<mujoco model="go1_platforms">
  <include file="go1_planar.xml"/>

  <option timestep="0.0025" integrator="Euler" solver="Newton" iterations="1" ls_iterations="5">
    <flag eulerdamp="disable"/>
  </option>

  <statistic center="0 0 0.1" extent="0.8"/>

  <visual>
    <global offwidth="640" offheight="480" azimuth="-130" elevation="-20"/>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture name="groundplane" type="2d" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="step" rgba="0.85 0.55 0.2 1"/>
    <material name="platform" rgba="0.55 0.7 0.35 1"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="groundplane" contype="0" conaffinity="0"/>
    <body name="step" mocap="true" pos="1.6 0 -0.25">
      <geom name="step" type="box" size="0.4 1.0 0.5" material="step" contype="0" conaffinity="0"/>
    </body>
    <body name="platform" mocap="true" pos="7.0 0 0.0">
      <geom name="platform" type="box" size="5.0 1.0 0.5" material="platform" contype="0" conaffinity="0"/>
    </body>
  </worldbody>

  <contact>
    <pair name="FR_foot_floor" geom1="floor" geom2="FR_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FL_foot_floor" geom1="floor" geom2="FL_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RR_foot_floor" geom1="floor" geom2="RR_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RL_foot_floor" geom1="floor" geom2="RL_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="trunk_floor" geom1="floor" geom2="trunk" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="trunk_step" geom1="step" geom2="trunk" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FR_foot_step" geom1="step" geom2="FR_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FL_foot_step" geom1="step" geom2="FL_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RR_foot_step" geom1="step" geom2="RR_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RL_foot_step" geom1="step" geom2="RL_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FR_calf_step" geom1="step" geom2="FR_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FL_calf_step" geom1="step" geom2="FL_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RR_calf_step" geom1="step" geom2="RR_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RL_calf_step" geom1="step" geom2="RL_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="trunk_platform" geom1="platform" geom2="trunk" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FR_foot_platform" geom1="platform" geom2="FR_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FL_foot_platform" geom1="platform" geom2="FL_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RR_foot_platform" geom1="platform" geom2="RR_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RL_foot_platform" geom1="platform" geom2="RL_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FR_calf_platform" geom1="platform" geom2="FR_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FL_calf_platform" geom1="platform" geom2="FL_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RR_calf_platform" geom1="platform" geom2="RR_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RL_calf_platform" geom1="platform" geom2="RL_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
  </contact>
</mujoco>
