<!--
  Basketball world: floor, free ball, basket (hoop). The arm stands at the
  origin (no "arm_mount" frame); the ball holder sits on its flange
  (basketball_tool.xml). Composed by aicsm_jax.tasks.scene.compose.

  Task parameter tau: the horizontal distance, along +x, from the robot base to
  the hoop centre, 120..240 cm. It is the x of body "hoop" (body_pos), set per
  world by the task, so every distance runs in one compiled call.

  Hoop: a 12-gon of capsules (radius 0.008 m) with vertices 0.125 m from the
  centre, horizontal, centre at height 1.35 m (HOOP_HEIGHT in
  aicsm_jax/tasks/basketball.py), above the highest point the arm can carry
  the ball to (1.26 m), so the ball can only pass down through the hoop plane
  in free flight. Its inner radius (apothem minus capsule radius) is 0.1127 m;
  the task calls a throw a success when the ball centre passes down through
  the hoop plane less than 0.11 m from the centre. A pole and a board (visual
  only, contype=conaffinity=0) are for rendering.

  Ball: sphere of radius 0.035 m, 0.06 kg, on a free joint.

  Contacts: ball (contype 0, conaffinity 1) against geoms with contype 1:
  holder plate and rim (9), hoop capsules (12), floor (1): 22 pairs, all
  sphere-box, sphere-capsule or sphere-plane. Nothing else collides.

  Simulation options (see docs/scenes.md): timestep 2 ms, implicitfast (the
  servo damping is integrated implicitly), Newton solver with 4 iterations and
  8 line-search iterations (at most 4 contacts are active at once; 50
  iterations give the same throw), pyramidal friction cone.
-->
<mujoco model="basketball">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" solver="Newton"
          iterations="4" ls_iterations="8" cone="pyramidal"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <default>
    <default class="hoop">
      <geom type="capsule" size="0.008" contype="1" conaffinity="0" condim="3"
            friction="0.6 0.005 0.0001" rgba="0.9 0.3 0.1 1"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <!-- Side view of the throwing plane (x-z) for aicsm_jax.render: at 16:9
         (aicsm_jax.render.render_task renders 640x360) it sees x from -0.7 to
         2.8 m (the arm's back swing to the pole of the farthest hoop) and z
         from -0.1 to 1.9 m (the ball's highest point is about 1.6 m). -->
    <camera name="side" pos="1.05 -2.45 0.9" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <geom name="floor" type="plane" size="4 4 0.05" contype="1" conaffinity="0"
          condim="3" friction="0.8 0.005 0.0001" rgba="0.8 0.8 0.8 1"/>
    <body name="hoop" pos="1.8 0 1.35">
      <site name="hoop_centre" pos="0 0 0" size="0.01" rgba="0 1 0 1"/>
      <geom name="hoop0" class="hoop"
            fromto="0.1250 0.0000 0 0.1083 0.0625 0"/>
      <geom name="hoop1" class="hoop"
            fromto="0.1083 0.0625 0 0.0625 0.1083 0"/>
      <geom name="hoop2" class="hoop"
            fromto="0.0625 0.1083 0 0.0000 0.1250 0"/>
      <geom name="hoop3" class="hoop"
            fromto="0.0000 0.1250 0 -0.0625 0.1083 0"/>
      <geom name="hoop4" class="hoop"
            fromto="-0.0625 0.1083 0 -0.1083 0.0625 0"/>
      <geom name="hoop5" class="hoop"
            fromto="-0.1083 0.0625 0 -0.1250 0.0000 0"/>
      <geom name="hoop6" class="hoop"
            fromto="-0.1250 0.0000 0 -0.1083 -0.0625 0"/>
      <geom name="hoop7" class="hoop"
            fromto="-0.1083 -0.0625 0 -0.0625 -0.1083 0"/>
      <geom name="hoop8" class="hoop"
            fromto="-0.0625 -0.1083 0 0.0000 -0.1250 0"/>
      <geom name="hoop9" class="hoop"
            fromto="0.0000 -0.1250 0 0.0625 -0.1083 0"/>
      <geom name="hoop10" class="hoop"
            fromto="0.0625 -0.1083 0 0.1083 -0.0625 0"/>
      <geom name="hoop11" class="hoop"
            fromto="0.1083 -0.0625 0 0.1250 0.0000 0"/>
      <geom name="hoop_board" class="visual" type="box" pos="0.16 0 0.15"
            size="0.01 0.25 0.2" rgba="1 1 1 0.6"/>
      <geom name="hoop_pole" class="visual" type="capsule"
            fromto="0.2 0 -1.35 0.2 0 0.05" size="0.02" rgba="0.4 0.4 0.4 1"/>
    </body>
    <body name="ball" pos="0 0 0.5">
      <freejoint name="ball"/>
      <geom name="ball" type="sphere" size="0.035" mass="0.06" contype="0"
            conaffinity="1" condim="3" friction="0.8 0.005 0.0001"
            rgba="0.95 0.55 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
