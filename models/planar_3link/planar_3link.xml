<!--
  planar_3link: a three-link planar arm moving in the horizontal x-y plane (hinges about z).
  Link lengths 0.4 / 0.35 / 0.25 m; joint ranges +-170 deg. Design values, see README.md.
  Redundant for a position-only (x, y) end-effector task.
-->
<mujoco model="planar_3link">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="planar_3link">
      <!-- +-170 deg = +-2.9670597283903604 rad -->
      <joint type="hinge" axis="0 0 1" range="-2.9670597283903604 2.9670597283903604"
        armature="0.01" damping="0.1"/>
      <geom type="capsule" contype="0" conaffinity="0" rgba="0.75 0.8 0.75 1"/>
      <site size="0.01" rgba="1 0.2 0.2 1" group="4"/>
      <position kp="50" kv="5" forcerange="-20 20" inheritrange="1"/>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="planar_3link">
      <geom name="base" type="cylinder" size="0.06 0.03" mass="2.0" rgba="0.3 0.35 0.3 1"/>
      <body name="link1">
        <joint name="joint1"/>
        <geom name="link1" fromto="0 0 0 0.4 0 0" size="0.025" mass="0.8"/>
        <body name="link2" pos="0.4 0 0">
          <joint name="joint2"/>
          <geom name="link2" fromto="0 0 0 0.35 0 0" size="0.02" mass="0.6"/>
          <body name="link3" pos="0.35 0 0">
            <joint name="joint3"/>
            <geom name="link3" fromto="0 0 0 0.25 0 0" size="0.015" mass="0.3"/>
            <site name="ee" pos="0.25 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position class="planar_3link" name="joint1" joint="joint1"/>
    <position class="planar_3link" name="joint2" joint="joint2"/>
    <position class="planar_3link" name="joint3" joint="joint3"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0.3 1.0 0.8" ctrl="0.3 1.0 0.8"/>
    <key name="stretched" qpos="0 0 0" ctrl="0 0 0"/>
  </keyframe>
</mujoco>
