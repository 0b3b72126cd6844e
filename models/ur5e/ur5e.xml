<!--
  Universal Robots UR5e (6 DoF), mesh-free, built so that MuJoCo's forward kinematics equals
  the product of UR's published standard Denavit-Hartenberg transforms
      T_{i-1,i} = RotZ(theta_i) TransZ(d_i) TransX(a_i) RotX(alpha_i)
  from Universal Robots' "DH parameters for calculations of kinematics and dynamics":

      i   d [m]    a [m]     alpha [rad]
      1   0.1625   0          pi/2
      2   0       -0.425      0
      3   0       -0.3922     0
      4   0.1333   0          pi/2
      5   0.0997   0         -pi/2
      6   0.0996   0          0

  Body i carries joint i: its frame is DH frame i-1 turned by theta_i about z, so the hinge
  is the body's z axis through its origin and body i+1 sits at pos = (a_i, 0, d_i),
  quat = RotX(alpha_i). Site "tool" (UR's tool0 / flange) is DH frame 6.
  Masses and centres of mass: UR's published dynamics table (same article); inertia tensors:
  UniversalRobots/Universal_Robots_ROS2_Description config/ur5e/physical_parameters.yaml
  (BSD-3-Clause), rotated from the DH frame i into body i. See README.md.
  Geoms are visual capsules only (no collisions).
-->
<mujoco model="ur5e">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="ur5e">
      <!-- UR5e spec sheet: every joint +-360 deg -->
      <joint type="hinge" axis="0 0 1" range="-6.283185307179586 6.283185307179586"
        armature="0.1"/>
      <geom type="capsule" contype="0" conaffinity="0" rgba="0.7 0.72 0.75 1" group="2"/>
      <site size="0.005" rgba="1 0.2 0.2 1" group="4"/>
      <position inheritrange="1"/>
      <default class="ur5e_size3">
        <!-- base, shoulder, elbow: size-3 joints, 150 N m -->
        <position kp="2000" kv="400" forcerange="-150 150"/>
      </default>
      <default class="ur5e_size1">
        <!-- wrists 1-3: size-1 joints, 28 N m -->
        <position kp="500" kv="100" forcerange="-28 28"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="ur5e">
      <!-- base mass: Universal_Robots_ROS2_Description (which notes it "might be incorrect");
           the base is welded to the world, so it never enters the dynamics -->
      <geom name="base" type="cylinder" size="0.075 0.045" pos="0 0 0.045" mass="4.0"
        rgba="0.3 0.3 0.32 1"/>
      <body name="shoulder_link">
        <inertial mass="3.761" pos="0 -0.00193 0.13689"
          fullinertia="0.0070021 0.00657286 0.00648091 1.053e-05 7.3e-07 -0.00049994"/>
        <joint name="shoulder_pan_joint"/>
        <geom name="shoulder_link" fromto="0 0 0.09 0 0 0.2" size="0.06"/>
        <body name="upper_arm_link" pos="0 0 0.1625" quat="1 1 0 0">
          <inertial mass="8.058" pos="-0.2125 0 0.11336"
            fullinertia="0.01505885 0.33388086 0.33247207 -5.4e-05 5.63e-06 -1.81e-06"/>
          <joint name="shoulder_lift_joint"/>
          <geom name="shoulder_housing" fromto="0 0 0.06 0 0 0.19" size="0.06"/>
          <geom name="upper_arm_link" fromto="0 0 0.138 -0.425 0 0.138" size="0.054"/>
          <body name="forearm_link" pos="-0.425 0 0" quat="1 0 0 0">
            <inertial mass="2.846" pos="-0.2422 0 0.0265"
              fullinertia="0.00399632 0.07879254 0.0784851 -1.365e-05 0.00137272 -6.6e-06"/>
            <joint name="elbow_joint"/>
            <geom name="elbow_housing" fromto="0 0 0 0 0 0.16" size="0.05"/>
            <geom name="forearm_link" fromto="0 0 0.007 -0.3922 0 0.007" size="0.04"/>
            <body name="wrist_1_link" pos="-0.3922 0 0" quat="1 0 0 0">
              <inertial mass="1.37" pos="0 -0.01634 0.1315"
                fullinertia="0.00165491 0.00126279 0.00135962 4.38e-06 -2.82e-06 -0.00010157"/>
              <joint name="wrist_1_joint"/>
              <geom name="wrist_1_link" fromto="0 0 -0.02 0 0 0.17" size="0.04"/>
              <body name="wrist_2_link" pos="0 0 0.1333" quat="1 1 0 0">
                <inertial mass="1.3" pos="0 0.01634 0.0979"
                  fullinertia="0.00135617 0.00096614 0.00127827 4.44e-06 2.74e-06 5.048e-05"/>
                <joint name="wrist_2_joint"/>
                <geom name="wrist_2_link" fromto="0 0 0.04 0 0 0.13" size="0.04"/>
                <body name="wrist_3_link" pos="0 0 0.0997" quat="1 -1 0 0">
                  <inertial mass="0.365" pos="0 0 0.098441"
                    fullinertia="0.00018694 0.00018908 0.00025756 6e-08 -1.7e-07 -9.2e-07"/>
                  <joint name="wrist_3_joint"/>
                  <geom name="wrist_3_link" type="cylinder" pos="0 0 0.08" size="0.0375 0.0196"/>
                  <!-- tool0: the flange frame, DH frame 6 -->
                  <site name="tool" pos="0 0 0.0996"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position class="ur5e_size3" name="shoulder_pan" joint="shoulder_pan_joint"/>
    <position class="ur5e_size3" name="shoulder_lift" joint="shoulder_lift_joint"/>
    <position class="ur5e_size3" name="elbow" joint="elbow_joint"/>
    <position class="ur5e_size1" name="wrist_1" joint="wrist_1_joint"/>
    <position class="ur5e_size1" name="wrist_2" joint="wrist_2_joint"/>
    <position class="ur5e_size1" name="wrist_3" joint="wrist_3_joint"/>
  </actuator>

  <keyframe>
    <!-- Upper arm vertical, forearm horizontal, tool pointing down: away from the shoulder,
         elbow and wrist singularities (see README.md). -->
    <key name="home"
      qpos="0 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 -1.5707963267948966 0"
      ctrl="0 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 -1.5707963267948966 0"/>
  </keyframe>
</mujoco>
