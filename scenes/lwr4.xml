<!--
  KUKA LWR4+ arm, primitive geoms only.

  Kinematics follow the public data sheet (DH d offsets): 0.3105 m from the base
  to the A2 axis, 0.4 m A2 to A4, 0.39 m A4 to A6, 0.078 m A6 to the flange.
  In the zero configuration the arm points straight up (+z); A2, A4 and A6 turn
  about the y axis, so together they move the flange in the x-z plane.
  Joint ranges: A1, A3, A5, A7 +-170 deg; A2, A4, A6 +-120 deg.
  Link masses sum to 16.4 kg (base 2.0 kg, links 1-7 14.4 kg).

  Control: one position servo per joint (kp and kv below, N m/rad and
  N m s/rad), gravity compensated (gravcomp=1) as the real arm's controller is.
  Arm geoms do not collide (contype=conaffinity=0): MJX evaluates every
  candidate pair every step, so only the task's ball collides.

  Tools attach to the site "flange" (z axis out of the flange).
-->
<mujoco model="lwr4">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="lwr">
      <joint type="hinge" armature="0.1" damping="0.5" limited="true"/>
      <geom type="capsule" contype="0" conaffinity="0" rgba="1.0 0.45 0.05 1"
            group="1"/>
      <position kp="2000" kv="100" ctrllimited="true"/>
    </default>
  </default>
  <worldbody>
    <body name="lwr_base" childclass="lwr">
      <inertial pos="0 0 0.05" mass="2.0" diaginertia="0.01 0.01 0.01"/>
      <geom name="base_geom" type="cylinder" size="0.07 0.055" pos="0 0 0.055"
            rgba="0.3 0.3 0.3 1"/>
      <body name="link1" pos="0 0 0.11" gravcomp="1">
        <joint name="A1" axis="0 0 1" range="-2.967 2.967"/>
        <inertial pos="0 0 0.1" mass="2.7" diaginertia="0.02 0.02 0.005"/>
        <geom fromto="0 0 0 0 0 0.2005" size="0.06"/>
        <body name="link2" pos="0 0 0.2005" gravcomp="1">
          <joint name="A2" axis="0 1 0" range="-2.094 2.094"/>
          <inertial pos="0 0 0.1" mass="2.7" diaginertia="0.02 0.02 0.005"/>
          <geom fromto="0 0 0 0 0 0.2" size="0.06"/>
          <body name="link3" pos="0 0 0.2" gravcomp="1">
            <joint name="A3" axis="0 0 1" range="-2.967 2.967"/>
            <inertial pos="0 0 0.1" mass="2.7" diaginertia="0.02 0.02 0.005"/>
            <geom fromto="0 0 0 0 0 0.2" size="0.06"/>
            <body name="link4" pos="0 0 0.2" gravcomp="1">
              <joint name="A4" axis="0 1 0" range="-2.094 2.094"/>
              <inertial pos="0 0 0.1" mass="2.7" diaginertia="0.02 0.02 0.005"/>
              <geom fromto="0 0 0 0 0 0.195" size="0.055"/>
              <body name="link5" pos="0 0 0.195" gravcomp="1">
                <joint name="A5" axis="0 0 1" range="-2.967 2.967"/>
                <inertial pos="0 0 0.1" mass="1.7" diaginertia="0.01 0.01 0.003"/>
                <geom fromto="0 0 0 0 0 0.195" size="0.05"/>
                <body name="link6" pos="0 0 0.195" gravcomp="1">
                  <joint name="A6" axis="0 1 0" range="-2.094 2.094"/>
                  <inertial pos="0 0 0.03" mass="1.6" diaginertia="0.005 0.005 0.003"/>
                  <geom fromto="0 0 0 0 0 0.06" size="0.05"/>
                  <body name="link7" pos="0 0 0.06" gravcomp="1">
                    <joint name="A7" axis="0 0 1" range="-2.967 2.967"/>
                    <inertial pos="0 0 0.009" mass="0.3" diaginertia="0.0005 0.0005 0.0005"/>
                    <geom type="cylinder" size="0.04 0.009" pos="0 0 0.009"
                          rgba="0.5 0.5 0.5 1"/>
                    <site name="flange" pos="0 0 0.018" size="0.01"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="A1" joint="A1" class="lwr" ctrlrange="-2.967 2.967"/>
    <position name="A2" joint="A2" class="lwr" ctrlrange="-2.094 2.094"/>
    <position name="A3" joint="A3" class="lwr" ctrlrange="-2.967 2.967"/>
    <position name="A4" joint="A4" class="lwr" ctrlrange="-2.094 2.094"/>
    <position name="A5" joint="A5" class="lwr" ctrlrange="-2.967 2.967"/>
    <position name="A6" joint="A6" class="lwr" ctrlrange="-2.094 2.094"/>
    <position name="A7" joint="A7" class="lwr" ctrlrange="-2.967 2.967"/>
  </actuator>
</mujoco>
