<!--
  Basketball ball holder, mounted on the LWR4+ flange (site "flange", z out of
  the flange). A shallow bowl: a square plate (box) with a rim of 8 capsules on
  an octagon, so the only contacts are sphere-box and sphere-capsule (no
  meshes, no cylinders). A short stem (visual only) sets the bowl 4 cm off the
  flange.

  Geometry (metres, holder frame = flange frame):
    plate: box, half-sizes 0.05 0.05 0.005, top face at z = 0.05 (site
      "holder_centre" marks its centre)
    rim: 8 capsules of radius 0.008 on an octagon of apothem 0.044, axis at
      z = 0.068 (18 mm above the plate)
  A ball of radius 0.035 on the plate has 4.5 mm of play to the rim. Against the
  rim its contact normal points 23 deg below the horizontal, so the rim holds it
  until the lateral acceleration exceeds about 2.3 times the acceleration
  pressing it onto the plate: it holds the ball through the wind-up and lets it
  roll out over the front rim when the holder decelerates at the end of the
  throw. (A rim 12 mm high and 40 mm out let the ball hop out in the wind-up.)

  Only the plate and rim collide (contype=1, conaffinity=0; the ball has
  conaffinity=1), so MJX evaluates 9 holder-ball pairs and nothing else.
-->
<mujoco model="basketball_tool">
  <compiler angle="radian"/>
  <default>
    <default class="holder">
      <geom contype="1" conaffinity="0" condim="3" friction="0.8 0.005 0.0001"
            rgba="0.2 0.4 0.8 1" group="1"/>
    </default>
  </default>
  <worldbody>
    <body name="ball_holder">
      <inertial pos="0 0 0.04" mass="0.3" diaginertia="0.0004 0.0004 0.0004"/>
      <geom name="holder_stem" type="capsule" fromto="0 0 0 0 0 0.045" size="0.015"
            contype="0" conaffinity="0" rgba="0.5 0.5 0.5 1" group="1"/>
      <site name="holder_centre" pos="0 0 0.05" size="0.005"/>
      <geom name="holder_plate" class="holder" type="box" pos="0 0 0.045"
            size="0.05 0.05 0.005"/>
      <!-- Rim: octagon of apothem 0.044, half edge 0.044 tan(22.5 deg) = 0.0182. -->
      <geom name="rim0" class="holder" type="capsule" size="0.008"
            fromto="0.0440 -0.0182 0.068 0.0440 0.0182 0.068"/>
      <geom name="rim1" class="holder" type="capsule" size="0.008"
            fromto="0.0440 0.0182 0.068 0.0182 0.0440 0.068"/>
      <geom name="rim2" class="holder" type="capsule" size="0.008"
            fromto="0.0182 0.0440 0.068 -0.0182 0.0440 0.068"/>
      <geom name="rim3" class="holder" type="capsule" size="0.008"
            fromto="-0.0182 0.0440 0.068 -0.0440 0.0182 0.068"/>
      <geom name="rim4" class="holder" type="capsule" size="0.008"
            fromto="-0.0440 0.0182 0.068 -0.0440 -0.0182 0.068"/>
      <geom name="rim5" class="holder" type="capsule" size="0.008"
            fromto="-0.0440 -0.0182 0.068 -0.0182 -0.0440 0.068"/>
      <geom name="rim6" class="holder" type="capsule" size="0.008"
            fromto="-0.0182 -0.0440 0.068 0.0182 -0.0440 0.068"/>
      <geom name="rim7" class="holder" type="capsule" size="0.008"
            fromto="0.0182 -0.0440 0.068 0.0440 -0.0182 0.068"/>
    </body>
  </worldbody>
</mujoco>
