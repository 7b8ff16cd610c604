<!--
  Running-jump scene: the flat floor plus one obstacle across the run-up.

  The obstacle is a mocap body, so its pose is per-env data (mjx.Data.mocap_pos) that
  the task sets from mu at each reset, inside jit, without rebuilding the model. It is a
  tall, thin box, a hurdle (1 m high, 4 m wide, 5 cm deep), that the task lowers so that
  its top sits at the obstacle height: below the floor at mu = 0, no obstacle at all. Too
  wide to go around in an episode. Its front face is 1.575 m ahead of the robot's start.
  Thin, so that a foot cannot land on its top and stride over: see OBSTACLE_HALF_SIZE in
  tasks/running_jump.py.

  Contacts, all explicit pairs: feet and trunk with the floor (as in scene_flat.xml), and
  trunk, feet and calves with the obstacle (the thighs run between the trunk and the
  knees, so they clear the top whenever both of those do).
-->
<mujoco model="go1_obstacle">
  <include file="go1.xml"/>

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
    <material name="obstacle" rgba="0.85 0.55 0.2 1"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="groundplane" contype="0" conaffinity="0"/>
    <body name="obstacle" mocap="true" pos="1.6 0 -0.55">
      <geom name="obstacle" type="box" size="0.025 2.0 0.5" material="obstacle" contype="0" conaffinity="0"/>
    </body>
  </worldbody>

  <contact>
    <pair name="FR_foot_floor" geom1="floor" geom2="FR_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FL_foot_floor" geom1="floor" geom2="FL_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RR_foot_floor" geom1="floor" geom2="RR_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RL_foot_floor" geom1="floor" geom2="RL_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="trunk_floor" geom1="floor" geom2="trunk" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="trunk_obstacle" geom1="obstacle" geom2="trunk" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FR_foot_obstacle" geom1="obstacle" geom2="FR_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FL_foot_obstacle" geom1="obstacle" geom2="FL_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RR_foot_obstacle" geom1="obstacle" geom2="RR_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RL_foot_obstacle" geom1="obstacle" geom2="RL_foot" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FR_calf_obstacle" geom1="obstacle" geom2="FR_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="FL_calf_obstacle" geom1="obstacle" geom2="FL_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RR_calf_obstacle" geom1="obstacle" geom2="RR_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair name="RL_calf_obstacle" geom1="obstacle" geom2="RL_calf" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
  </contact>
</mujoco>
