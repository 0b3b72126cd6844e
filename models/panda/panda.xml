<!--
  Franka Emika Panda arm (7 DoF), mesh-free, built so that MuJoCo's forward kinematics equals
  the product of Franka's published modified (Craig) Denavit-Hartenberg transforms
      T_{i-1,i} = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i),
  row by row of the table in Franka's "Robot and interface specifications" (see README.md):

      i   a [m]     d [m]   alpha [rad]
      1   0         0.333   0
      2   0         0       -pi/2
      3   0         0.316    pi/2
      4   0.0825    0        pi/2
      5  -0.0825    0.384   -pi/2
      6   0         0        pi/2
      7   0.088     0        pi/2
      F   0         0.107    0        (flange, fixed)

  Body link_i is the DH frame i: pos = (a, -d sin(alpha), d cos(alpha)), quat = RotX(alpha),
  and its hinge is the frame's z axis through its origin. Site "flange" is frame F; site
  "tcp" is Franka Hand's default end-effector frame: 0.1034 m further along the flange z
  axis, rotated -45 deg about it (Franka's default F_T_EE for the hand).
  Inertial parameters: franka_ros/franka_description (Franka Robotics GmbH, Apache-2.0).
  Geoms are visual capsules only (no collisions).
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="1"/>
      <geom type="capsule" contype="0" conaffinity="0" rgba="0.95 0.95 0.95 1" group="2"/>
      <site size="0.005" rgba="1 0.2 0.2 1" group="4"/>
      <position inheritrange="1"/>
      <default class="panda_big">
        <!-- joints 1-4: 87 N m torque limit -->
        <position forcerange="-87 87"/>
      </default>
      <default class="panda_small">
        <!-- joints 5-7: 12 N m torque limit -->
        <position forcerange="-12 12"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <inertial mass="0.629769" pos="-0.041018 -0.00014 0.049974"
        fullinertia="0.00315 0.00388 0.004285 8.2904e-7 0.00015 8.2299e-6"/>
      <geom name="link0" type="cylinder" size="0.06 0.05" pos="0 0 0.05" rgba="0.9 0.9 0.9 1"/>
      <body name="link1" pos="0 0 0.333">
        <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762"
          fullinertia="0.70337 0.70661 0.0091170 -0.00013900 0.0067720 0.019169"/>
        <joint name="joint1" range="-2.8973 2.8973"/>
        <geom name="link1" fromto="0 0 -0.233 0 0 -0.06" size="0.06"/>
        <body name="link2" pos="0 0 0" quat="1 -1 0 0">
          <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495"
            fullinertia="0.0079620 2.8110e-2 2.5995e-2 -3.925e-3 1.0254e-2 7.04e-4"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom name="link2" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
          <geom name="link2_arm" fromto="0 0 0 0 -0.19 0" size="0.06"/>
          <body name="link3" pos="0 -0.316 0" quat="1 1 0 0">
            <inertial mass="3.228604" pos="2.7518e-2 3.9252e-2 -6.6502e-2"
              fullinertia="3.7242e-2 3.6155e-2 1.083e-2 -4.761e-3 -1.1396e-2 -1.2805e-2"/>
            <joint name="joint3" range="-2.8973 2.8973"/>
            <geom name="link3" fromto="0 0 -0.12 0 0 0" size="0.055"/>
            <body name="link4" pos="0.0825 0 0" quat="1 1 0 0">
              <inertial mass="3.587895" pos="-5.317e-2 1.04419e-1 2.7454e-2"
                fullinertia="2.5853e-2 1.9552e-2 2.8323e-2 7.796e-3 -1.332e-3 8.641e-3"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom name="link4" fromto="0 0 -0.055 0 0 0.055" size="0.055"/>
              <geom name="link4_arm" fromto="-0.0825 0.1 0 -0.0825 0.25 0" size="0.05"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">
                <inertial mass="1.225946" pos="-1.1953e-2 4.1065e-2 -3.8437e-2"
                  fullinertia="3.5549e-2 2.9474e-2 8.627e-3 -2.117e-3 -4.037e-3 2.29e-4"/>
                <joint name="joint5" range="-2.8973 2.8973"/>
                <geom name="link5" fromto="0 0 -0.26 0 0 -0.05" size="0.05"/>
                <body name="link6" pos="0 0 0" quat="1 1 0 0">
                  <inertial mass="1.666555" pos="6.0149e-2 -1.4117e-2 -1.0517e-2"
                    fullinertia="1.964e-3 4.354e-3 5.433e-3 1.09e-4 -1.158e-3 3.41e-4"/>
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <geom name="link6" fromto="0 0 -0.05 0 0 0.03" size="0.05"/>
                  <geom name="link6_arm" fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <body name="link7" pos="0.088 0 0" quat="1 1 0 0">
                    <inertial mass="0.735522" pos="1.0517e-2 -4.252e-3 6.1597e-2"
                      fullinertia="1.2516e-2 1.0027e-2 4.815e-3 -4.28e-4 -1.196e-3 -7.41e-4"/>
                    <joint name="joint7" range="-2.8973 2.8973"/>
                    <geom name="link7" fromto="0 0 0 0 0 0.09" size="0.045"/>
                    <geom name="flange" type="cylinder" pos="0 0 0.1" size="0.04 0.007"
                      rgba="0.3 0.3 0.3 1"/>
                    <site name="flange" pos="0 0 0.107"/>
                    <!-- Franka Hand TCP: 0.1034 m beyond the flange, RotZ(-pi/4):
                         quat = (cos(pi/8), 0, 0, -sin(pi/8)) -->
                    <site name="tcp" pos="0 0 0.2104" quat="0.9238795325112867 0 0 -0.3826834323650898"/>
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
    <position class="panda_big" name="joint1" joint="joint1" kp="4500" kv="450"/>
    <position class="panda_big" name="joint2" joint="joint2" kp="4500" kv="450"/>
    <position class="panda_big" name="joint3" joint="joint3" kp="3500" kv="350"/>
    <position class="panda_big" name="joint4" joint="joint4" kp="3500" kv="350"/>
    <position class="panda_small" name="joint5" joint="joint5" kp="2000" kv="200"/>
    <position class="panda_small" name="joint6" joint="joint6" kp="2000" kv="200"/>
    <position class="panda_small" name="joint7" joint="joint7" kp="2000" kv="200"/>
  </actuator>

  <keyframe>
    <!-- Franka's "ready" pose (franka_ros / libfranka examples) -->
    <key name="home"
      qpos="0 -0.7853981633974483 0 -2.356194490192345 0 1.5707963267948966 0.7853981633974483"
      ctrl="0 -0.7853981633974483 0 -2.356194490192345 0 1.5707963267948966 0.7853981633974483"/>
  </keyframe>
</mujoco>
