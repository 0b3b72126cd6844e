<!--
  planar_2link: a two-link planar arm moving in the horizontal x-y plane (hinges about z).
  Link lengths l1 = 0.5 m, l2 = 0.4 m; joint ranges +-170 deg. Design values, see README.md.
  Gravity acts along -z, perpendicular to the plane of motion, so it exerts no joint torque.
-->
<mujoco model="planar_2link">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="planar_2link">
      <!-- +-170 deg = +-2.9670597283903604 rad -->
      <joint type="hinge" axis="0 0 1" range="-2.9670597283903604 2.9670597283903604"
        armature="0.01" damping="0.1"/>
      <geom type="capsule" contype="0" conaffinity="0" rgba="0.75 0.75 0.8 1"/>
      <site size="0.01" rgba="1 0.2 0.2 1" group="4"/>
      <position kp="50" kv="5" forcerange="-20 20" inheritrange="1"/>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="planar_2link">
      <geom name="base" type="cylinder" size="0.06 0.03" mass="2.0" rgba="0.3 0.3 0.35 1"/>
      <body name="link1">
        <joint name="joint1"/>
        <!-- uniform aluminium-like link: 1.0 kg over 0.5 m -->
        <geom name="link1" fromto="0 0 0 0.5 0 0" size="0.025" mass="1.0"/>
        <body name="link2" pos="0.5 0 0">
          <joint name="joint2"/>
          <geom name="link2" fromto="0 0 0 0.4 0 0" size="0.02" mass="0.8"/>
          <site name="ee" pos="0.4 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position class="planar_2link" name="joint1" joint="joint1"/>
    <position class="planar_2link" name="joint2" joint="joint2"/>
  </actuator>

  <keyframe>
    <!-- elbow bent 90 deg: well away from the stretched (q2 = 0) singularity -->
    <key name="home" qpos="0.3 1.5707963267948966" ctrl="0.3 1.5707963267948966"/>
    <!-- fully stretched arm: a kinematic singularity, kept for tests of singular behaviour -->
    <key name="stretched" qpos="0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
