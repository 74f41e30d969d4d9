<!--
  ghost_jax G1 on flat ground: the model MJX simulates (ghost_jax.robots.load_robot("g1")).
  Adds the floor, a light, and every robot-floor contact pair (the robot's self-collision pairs
  are in g1.xml). Nothing collides by contype/conaffinity: contacts come only from these pairs.
-->
<mujoco model="ghost_jax_g1_29dof_flat">
  <include file="g1.xml"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="135" elevation="-15"/>
  </visual>

  <asset>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.25 0.3 0.35" rgb2="0.15 0.2 0.25"
      mark="edge" markrgb="0.7 0.7 0.7" width="256" height="256"/>
    <material name="floor" texture="checker" texuniform="true" texrepeat="4 4" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" contype="0" conaffinity="0"/>
  </worldbody>

  <contact>
    <!-- Feet: 4 sole spheres per foot, condim 3 (pyramidal: 4 rows each), friction 1. -->
    <pair geom1="left_foot_heel_in" geom2="floor" condim="3" friction="1 1" solref="0.01 1"/>
    <pair geom1="left_foot_heel_out" geom2="floor" condim="3" friction="1 1" solref="0.01 1"/>
    <pair geom1="left_foot_toe_in" geom2="floor" condim="3" friction="1 1" solref="0.01 1"/>
    <pair geom1="left_foot_toe_out" geom2="floor" condim="3" friction="1 1" solref="0.01 1"/>
    <pair geom1="right_foot_heel_in" geom2="floor" condim="3" friction="1 1" solref="0.01 1"/>
    <pair geom1="right_foot_heel_out" geom2="floor" condim="3" friction="1 1" solref="0.01 1"/>
    <pair geom1="right_foot_toe_in" geom2="floor" condim="3" friction="1 1" solref="0.01 1"/>
    <pair geom1="right_foot_toe_out" geom2="floor" condim="3" friction="1 1" solref="0.01 1"/>
    <!-- Falls and hand support: the parts that reach the floor first. Any of these touching the
         floor is an "undesired contact" (robot.toml foot_geom_prefixes). -->
    <pair geom1="pelvis_collision" geom2="floor" condim="3" friction="1 1"/>
    <pair geom1="torso_collision" geom2="floor" condim="3" friction="1 1"/>
    <pair geom1="left_hand_collision" geom2="floor" condim="3" friction="1 1"/>
    <pair geom1="right_hand_collision" geom2="floor" condim="3" friction="1 1"/>
  </contact>
</mujoco>
