<!--
  Ball-in-a-cup world: options, the ball on its string, floor, light, camera.
  Composed with lwr4.xml (arm, at the origin) and ball_in_cup_tool.xml (the cup
  on the flange) by aicsm_jax.tasks.scene.compose; see docs/scenes.md.

  Ball: 2 cm radius, 30 g, two slide joints (x, z): the arm moves the cup only
  in its x-z plane (A1, A3, A5, A7 held at 0), so the ball's motion stays in
  that plane and is modelled there, as in dm_control's ball_in_cup. Its body
  frame is where the ball hangs at rest for tau = 35 cm under the home pose of
  the cup (rim at x = 0.35 m, z = 1.03 m); other string lengths set qpos.

  String: a massless spatial tendon from the cup's inner floor to the ball's
  centre, limited to [0, tau]: one-sided (slack below tau, a stiff limit at
  tau). tau is the per-world model field tendon_range[0, 1], set per rollout.

  Timestep, solver and tolerances: docs/scenes.md explains each choice.
-->
<mujoco model="ball_in_cup">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" solver="Newton"
          iterations="4" ls_iterations="8" tolerance="1e-8" cone="pyramidal"/>
  <size memory="1M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.75 0.85 0.95"
             rgb2="1 1 1" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.9 0.9 0.9"
             rgb2="0.75 0.75 0.75" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.05"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.5 -1.5 2.5" dir="0 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" contype="0"
          conaffinity="0"/>
    <camera name="side" pos="0.35 -1.45 0.9" xyaxes="1 0 0 0 0 1" fovy="50"/>
    <frame name="arm_mount"/>
    <body name="ball" pos="0.35 0 0.59">
      <joint name="ball_x" type="slide" axis="1 0 0"/>
      <joint name="ball_z" type="slide" axis="0 0 1"/>
      <!-- A 2-DoF point mass: fix the rotational inertia so it stays valid. -->
      <inertial pos="0 0 0" mass="0.03" diaginertia="4.8e-6 4.8e-6 4.8e-6"/>
      <geom name="ball" type="sphere" size="0.02" contype="0" conaffinity="1"
            condim="3" friction="0.5 0.005 0.0001" rgba="0.8 0.15 0.15 1"/>
      <site name="ball_centre" size="0.004"/>
    </body>
  </worldbody>
  <tendon>
    <spatial name="string" limited="true" range="0 0.35" width="0.0015"
             solreflimit="0.01 1" rgba="0.1 0.1 0.1 1">
      <site site="string_anchor"/>
      <site site="ball_centre"/>
    </spatial>
  </tendon>
  <!-- Read by the MuJoCo C rollouts (mujoco.rollout returns sensordata); MJX
       reads the same quantities from site_xpos/site_xmat. -->
  <sensor>
    <framepos name="ball_pos" objtype="site" objname="ball_centre"/>
    <framepos name="rim_pos" objtype="site" objname="cup_rim"/>
    <framezaxis name="cup_axis" objtype="site" objname="cup_rim"/>
  </sensor>
</mujoco>
