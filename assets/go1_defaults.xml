<!-- Compiler settings and defaults of the mjx-skills Go1 (included by go1.xml and
     go1_planar.xml). -->
<mujoco>
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="go1">
      <geom contype="0" conaffinity="0"/>
      <joint type="hinge" damping="0.5" armature="0.005" frictionloss="0.3"/>
      <position kp="35" inheritrange="1" forcelimited="true" forcerange="-23.7 23.7"/>
      <site group="5" rgba="1 0 0 1"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.863 0.863"/>
      </default>
      <default class="hip">
        <joint axis="0 1 0" range="-0.686 4.501"/>
      </default>
      <default class="knee">
        <joint axis="0 1 0" range="-2.818 -0.888" frictionloss="1.0"/>
        <position forcerange="-35.55 35.55"/>
      </default>
      <default class="visual">
        <geom group="2" density="0" rgba="0.15 0.15 0.17 1"/>
      </default>
      <default class="collision">
        <geom group="3" rgba="0.8 0.3 0.3 0.5"/>
        <default class="foot">
          <geom type="sphere" size="0.023" rgba="0.3 0.3 0.3 1" group="1"/>
        </default>
      </default>
    </default>
  </default>
</mujoco>
