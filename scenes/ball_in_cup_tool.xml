<!--
  The cup of the ball-in-a-cup task, mounted on the LWR4+ flange (the body's z
  axis is the flange's, pointing out of it; upright cup = flange z up).

  Primitive geoms only (MJX: no meshes, no cylinder-sphere contacts). The wall
  is an octagon of eight boxes around the cup axis; the floor is a box. Inner
  radius 4.5 cm (the octagon's apothem), inner depth 9 cm, walls 8 mm thick.

  Collisions: the ball only moves in the arm's x-z plane (two slide joints, see
  ball_in_cup_world.xml), where it can touch only the floor and the two wall
  boxes whose faces cross that plane (at +-x of the cup). Only those three have
  contype=1; the other six walls and the stem are visual (contype=conaffinity=0),
  which keeps MJX at three ball contact pairs.

  Sites: "string_anchor" at the centre of the inner floor (the string starts
  here; tau is measured from it to the ball's centre), "cup_rim" at the centre
  of the rim opening (the "centre of the cup" of the reward, eqs. 41/44).
-->
<mujoco model="ball_in_cup_tool">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="cup_visual">
      <geom type="box" contype="0" conaffinity="0" group="1" rgba="0.85 0.75 0.2 1"
            mass="0"/>
    </default>
    <default class="cup_collide">
      <geom type="box" contype="1" conaffinity="0" group="1" rgba="0.85 0.75 0.2 1"
            condim="3" friction="0.5 0.005 0.0001" mass="0"/>
    </default>
  </default>
  <worldbody>
    <body name="cup" gravcomp="1">
      <inertial pos="0 0 0.08" mass="0.15" diaginertia="3e-4 3e-4 1.5e-4"/>
      <geom name="cup_stem" class="cup_visual" type="capsule"
            fromto="0 0 0 0 0 0.04" size="0.015" rgba="0.5 0.5 0.5 1"/>
      <geom name="cup_floor" class="cup_collide" pos="0 0 0.044"
            size="0.053 0.053 0.004"/>
      <!-- Walls: centre at the apothem 0.049 m, half sizes (thickness, half side
           + 1 mm overlap, half height); z from 0.04 m to the rim at 0.138 m. -->
      <geom name="cup_wall_px" class="cup_collide" pos="0.049 0 0.089"
            size="0.004 0.0213 0.049"/>
      <geom name="cup_wall_nx" class="cup_collide" pos="-0.049 0 0.089"
            size="0.004 0.0213 0.049"/>
      <geom name="cup_wall_1" class="cup_visual" pos="0.03465 0.03465 0.089"
            euler="0 0 0.785398" size="0.004 0.0213 0.049"/>
      <geom name="cup_wall_2" class="cup_visual" pos="0 0.049 0.089"
            euler="0 0 1.570796" size="0.004 0.0213 0.049"/>
      <geom name="cup_wall_3" class="cup_visual" pos="-0.03465 0.03465 0.089"
            euler="0 0 2.356194" size="0.004 0.0213 0.049"/>
      <geom name="cup_wall_5" class="cup_visual" pos="-0.03465 -0.03465 0.089"
            euler="0 0 3.926991" size="0.004 0.0213 0.049"/>
      <geom name="cup_wall_6" class="cup_visual" pos="0 -0.049 0.089"
            euler="0 0 4.712389" size="0.004 0.0213 0.049"/>
      <geom name="cup_wall_7" class="cup_visual" pos="0.03465 -0.03465 0.089"
            euler="0 0 5.497787" size="0.004 0.0213 0.049"/>
      <site name="string_anchor" pos="0 0 0.048" size="0.004" rgba="0.2 0.2 0.2 1"/>
      <site name="cup_rim" pos="0 0 0.138" size="0.004" rgba="1 0 0 0.5" group="4"/>
    </body>
  </worldbody>
</mujoco>
