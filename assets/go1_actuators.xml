<!-- The Go1's 12 position actuators, named like the joints they drive, FR FL RR RL. -->
<mujoco>
  <actuator>
    <position class="abduction" name="FR_abduction" joint="FR_abduction"/>
    <position class="hip" name="FR_hip" joint="FR_hip"/>
    <position class="knee" name="FR_knee" joint="FR_knee"/>
    <position class="abduction" name="FL_abduction" joint="FL_abduction"/>
    <position class="hip" name="FL_hip" joint="FL_hip"/>
    <position class="knee" name="FL_knee" joint="FL_knee"/>
    <position class="abduction" name="RR_abduction" joint="RR_abduction"/>
    <position class="hip" name="RR_hip" joint="RR_hip"/>
    <position class="knee" name="RR_knee" joint="RR_knee"/>
    <position class="abduction" name="RL_abduction" joint="RL_abduction"/>
    <position class="hip" name="RL_hip" joint="RL_hip"/>
    <position class="knee" name="RL_knee" joint="RL_knee"/>
  </actuator>
</mujoco>
