<!--
  humanoid: a mesh-free, floating-base humanoid with the kinematics and mass distribution of
  the Unitree G1 (29-DoF, rev 1.0): 6 joints per leg, 3 waist joints, 7 per arm.
  Link offsets, joint axes, joint ranges, masses, centres of mass and inertia tensors are
  those of Unitree's g1_29dof_rev_1_0.urdf (unitreerobotics/unitree_ros, BSD-3-Clause), the
  same numbers MuJoCo Menagerie's unitree_g1 (BSD-3-Clause) uses; rotor armatures are
  Menagerie's. URDF rpy angles are written as euler with eulerseq="XYZ" (fixed axes, the URDF
  convention). Geometry is ours: capsules/spheres for show, one box per foot for contact.
  Contact filtering: foot boxes (contype 1) touch the floor and each other; every other geom
  (contype 2, conaffinity 0) touches only a floor whose conaffinity has bit 2 set (scene.xml),
  so the robot never collides with itself.
  Sites: left_foot/right_foot at the sole centres, left_hand/right_hand at the palms, head,
  torso (Unitree's imu_in_torso frame), pelvis (imu_in_pelvis). See README.md and robot.toml.
-->
<mujoco model="humanoid">
  <compiler angle="radian" autolimits="true" eulerseq="XYZ"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="humanoid">
      <geom type="capsule" contype="2" conaffinity="0" condim="3" rgba="0.8 0.8 0.85 1" group="2"/>
      <site size="0.01" rgba="1 0.2 0.2 1" group="4"/>
      <position inheritrange="1"/>
      <default class="foot">
        <!-- sole: x in [-0.055, 0.125], y in [-0.035, 0.035], bottom 0.035 m below the ankle
             roll axis (the extent of the four contact spheres of Unitree's URDF) -->
        <geom type="box" pos="0.035 0 -0.0275" size="0.09 0.035 0.0075" contype="1" conaffinity="1"
          rgba="0.25 0.25 0.3 1"/>
      </default>
      <!-- Per joint type: rotor armature [kg m^2] (Menagerie), then position-actuator gains
           kp [N m/rad], kv [N m s/rad] (ours, tuned to stand) and torque limit [N m] (URDF effort). -->
      <default class="hip_pitch">
        <joint armature="0.01017752004"/>
        <position kp="300" kv="8" forcerange="-88 88"/>
      </default>
      <default class="hip_roll">
        <joint armature="0.025101925"/>
        <position kp="300" kv="8" forcerange="-139 139"/>
      </default>
      <default class="hip_yaw">
        <joint armature="0.01017752004"/>
        <position kp="200" kv="5" forcerange="-88 88"/>
      </default>
      <default class="knee">
        <joint armature="0.025101925"/>
        <position kp="350" kv="10" forcerange="-139 139"/>
      </default>
      <default class="ankle_pitch">
        <joint armature="0.00721945"/>
        <position kp="300" kv="6" forcerange="-35 35"/>
      </default>
      <default class="ankle_roll">
        <joint armature="0.00721945"/>
        <position kp="200" kv="4" forcerange="-35 35"/>
      </default>
      <default class="waist_yaw">
        <joint armature="0.01017752004"/>
        <position kp="150" kv="4" forcerange="-88 88"/>
      </default>
      <default class="waist_roll">
        <joint armature="0.00721945"/>
        <position kp="150" kv="4" forcerange="-35 35"/>
      </default>
      <default class="waist_pitch">
        <joint armature="0.00721945"/>
        <position kp="150" kv="4" forcerange="-35 35"/>
      </default>
      <default class="shoulder_pitch">
        <joint armature="0.003609725"/>
        <position kp="40" kv="1.5" forcerange="-25 25"/>
      </default>
      <default class="shoulder_roll">
        <joint armature="0.003609725"/>
        <position kp="40" kv="1.5" forcerange="-25 25"/>
      </default>
      <default class="shoulder_yaw">
        <joint armature="0.003609725"/>
        <position kp="40" kv="1.5" forcerange="-25 25"/>
      </default>
      <default class="elbow">
        <joint armature="0.003609725"/>
        <position kp="40" kv="1.5" forcerange="-25 25"/>
      </default>
      <default class="wrist_roll">
        <joint armature="0.003609725"/>
        <position kp="20" kv="0.5" forcerange="-25 25"/>
      </default>
      <default class="wrist_pitch">
        <joint armature="0.00425"/>
        <position kp="20" kv="0.5" forcerange="-5 5"/>
      </default>
      <default class="wrist_yaw">
        <joint armature="0.00425"/>
        <position kp="20" kv="0.5" forcerange="-5 5"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="pelvis" pos="0 0 0.8" childclass="humanoid">
      <freejoint name="floating_base"/>
      <inertial pos="0 0 -0.07605" mass="3.813" fullinertia="0.010549 0.0093089 0.0079184 0 2.1e-06 0"/>
      <geom name="pelvis" type="sphere" pos="0 0 -0.08" size="0.07"/>
      <site name="pelvis" pos="0.04525 0 -0.08339"/>
      <body name="left_hip_pitch_link" pos="0 0.064452 -0.1027">
        <inertial pos="0.002741 0.047791 -0.02606" mass="1.35" fullinertia="0.001811 0.0014193 0.0012812 3.68e-05 -3.44e-05 0.000171"/>
        <joint name="left_hip_pitch_joint" class="hip_pitch" axis="0 1 0" range="-2.5307 2.8798"/>
        <body name="left_hip_roll_link" pos="0 0.052 -0.030465" euler="0 -0.1749 0">
          <inertial pos="0.029812 -0.001045 -0.087934" mass="1.52" fullinertia="0.0023773 0.0024123 0.0016595 -3.8e-06 -0.0003908 1.84e-05"/>
          <joint name="left_hip_roll_joint" class="hip_roll" axis="1 0 0" range="-0.5236 2.9671"/>
          <geom name="left_hip" fromto="0.02 0 0 0.02 0 -0.08" size="0.05"/>
          <body name="left_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 -0.010981 -0.15078" mass="1.702" fullinertia="0.0057774 0.0076124 0.003149 -0.0005411 -0.0023948 -0.0007072"/>
            <joint name="left_hip_yaw_joint" class="hip_yaw" axis="0 0 1" range="-2.7576 2.7576"/>
            <geom name="left_thigh" fromto="0 0 -0.03 -0.06 0 -0.17" size="0.05"/>
            <body name="left_knee_link" pos="-0.078273 0.0021489 -0.17734" euler="0 0.1749 0">
              <inertial pos="0.005457 0.003964 -0.12074" mass="1.932" fullinertia="0.011329 0.011277 0.0015168 4.82e-05 -4.49e-05 -0.0007146"/>
              <joint name="left_knee_joint" class="knee" axis="0 1 0" range="-0.087267 2.8798"/>
              <geom name="left_shin" fromto="0.01 0 0 0.01 0 -0.27" size="0.04"/>
              <body name="left_ankle_pitch_link" pos="0 -9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" mass="0.074" fullinertia="8.4e-06 1.89e-05 1.26e-05 0 -2.9e-06 0"/>
                <joint name="left_ankle_pitch_joint" class="ankle_pitch" axis="0 1 0" range="-0.87267 0.5236"/>
                <body name="left_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" mass="0.608" fullinertia="0.0002231 0.0016161 0.0016667 2e-07 8.91e-05 -1e-07"/>
                  <joint name="left_ankle_roll_joint" class="ankle_roll" axis="1 0 0" range="-0.2618 0.2618"/>
                  <geom name="left_foot" class="foot"/>
                  <site name="left_foot" pos="0.035 0 -0.035"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip_pitch_link" pos="0 -0.064452 -0.1027">
        <inertial pos="0.002741 -0.047791 -0.02606" mass="1.35" fullinertia="0.001811 0.0014193 0.0012812 -3.68e-05 -3.44e-05 -0.000171"/>
        <joint name="right_hip_pitch_joint" class="hip_pitch" axis="0 1 0" range="-2.5307 2.8798"/>
        <body name="right_hip_roll_link" pos="0 -0.052 -0.030465" euler="0 -0.1749 0">
          <inertial pos="0.029812 0.001045 -0.087934" mass="1.52" fullinertia="0.0023773 0.0024123 0.0016595 3.8e-06 -0.0003908 -1.84e-05"/>
          <joint name="right_hip_roll_joint" class="hip_roll" axis="1 0 0" range="-2.9671 0.5236"/>
          <geom name="right_hip" fromto="0.02 0 0 0.02 0 -0.08" size="0.05"/>
          <body name="right_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 0.010981 -0.15078" mass="1.702" fullinertia="0.0057774 0.0076124 0.003149 0.0005411 -0.0023948 0.0007072"/>
            <joint name="right_hip_yaw_joint" class="hip_yaw" axis="0 0 1" range="-2.7576 2.7576"/>
            <geom name="right_thigh" fromto="0 0 -0.03 -0.06 0 -0.17" size="0.05"/>
            <body name="right_knee_link" pos="-0.078273 -0.0021489 -0.17734" euler="0 0.1749 0">
              <inertial pos="0.005457 -0.003964 -0.12074" mass="1.932" fullinertia="0.011329 0.011277 0.0015168 -4.82e-05 4.49e-05 0.0007146"/>
              <joint name="right_knee_joint" class="knee" axis="0 1 0" range="-0.087267 2.8798"/>
              <geom name="right_shin" fromto="0.01 0 0 0.01 0 -0.27" size="0.04"/>
              <body name="right_ankle_pitch_link" pos="0 9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" mass="0.074" fullinertia="8.4e-06 1.89e-05 1.26e-05 0 -2.9e-06 0"/>
                <joint name="right_ankle_pitch_joint" class="ankle_pitch" axis="0 1 0" range="-0.87267 0.5236"/>
                <body name="right_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" mass="0.608" fullinertia="0.0002231 0.0016161 0.0016667 -2e-07 8.91e-05 1e-07"/>
                  <joint name="right_ankle_roll_joint" class="ankle_roll" axis="1 0 0" range="-0.2618 0.2618"/>
                  <geom name="right_foot" class="foot"/>
                  <site name="right_foot" pos="0.035 0 -0.035"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="waist_yaw_link">
        <inertial pos="0.003494 0.000233 0.018034" mass="0.214"
          fullinertia="0.00010673 0.00010422 0.0001625 2.703e-06 -7.631e-06 -2.01e-07"/>
        <joint name="waist_yaw_joint" class="waist_yaw" axis="0 0 1" range="-2.618 2.618"/>
        <body name="waist_roll_link" pos="-0.0039635 0 0.044">
          <inertial pos="0 2.3e-05 0" mass="0.086" fullinertia="7.079e-06 6.339e-06 8.245e-06 0 0 0"/>
          <joint name="waist_roll_joint" class="waist_roll" axis="1 0 0" range="-0.52 0.52"/>
          <body name="torso_link">
            <inertial pos="0.000931 0.000346 0.15082" mass="6.78"
              fullinertia="0.05905 0.047014 0.025652 3.3302e-05 -0.0017715 -2.2399e-05"/>
            <joint name="waist_pitch_joint" class="waist_pitch" axis="0 1 0" range="-0.52 0.52"/>
            <geom name="torso" fromto="0.01 0 0.08 0.01 0 0.2" size="0.09"/>
            <site name="torso" pos="-0.03959 -0.00224 0.14792"/>
            <!-- head_link is welded to the torso in the URDF -->
            <body name="head_link" pos="0.0039635 0 -0.044">
              <inertial pos="0.005267 0.000299 0.449869" mass="1.036"
                fullinertia="0.004085051 0.004185212 0.001807911 -2.543e-06 -6.9455e-05 -3.726e-06"/>
              <geom name="head" type="sphere" pos="-0.0039635 0 0.474" size="0.06"/>
              <site name="head" pos="-0.0039635 0 0.474"/>
            </body>
            <body name="left_shoulder_pitch_link" pos="0.0039563 0.10022 0.24778" euler="0.27931 5.4949e-05 -0.00019159">
              <inertial pos="0 0.035892 -0.011628" mass="0.718" fullinertia="0.0004291 0.000453 0.000423 -9.2e-06 6.4e-06 2.26e-05"/>
              <joint name="left_shoulder_pitch_joint" class="shoulder_pitch" axis="0 1 0" range="-3.0892 2.6704"/>
              <geom name="left_shoulder" type="sphere" pos="0 0.04 -0.01" size="0.035"/>
              <body name="left_shoulder_roll_link" pos="0 0.038 -0.013831" euler="-0.27925 0 0">
                <inertial pos="-0.000227 0.00727 -0.063243" mass="0.643" fullinertia="0.0006177 0.0006912 0.0003894 -1e-06 8.7e-06 -5.3e-06"/>
                <joint name="left_shoulder_roll_joint" class="shoulder_roll" axis="1 0 0" range="-1.5882 2.2515"/>
                <body name="left_shoulder_yaw_link" pos="0 0.00624 -0.1032">
                  <inertial pos="0.010773 -0.002949 -0.072009" mass="0.734" fullinertia="0.0009988 0.0010605 0.0004354 7.9e-06 0.0001412 -2.86e-05"/>
                  <joint name="left_shoulder_yaw_joint" class="shoulder_yaw" axis="0 0 1" range="-2.618 2.618"/>
                  <geom name="left_upper_arm" fromto="0 0 -0.08 0 0 0.05" size="0.035"/>
                  <body name="left_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 0.004454 -0.010062" mass="0.6" fullinertia="0.0002891 0.0004152 0.0004197 6.53e-05 1.72e-05 -5.6e-06"/>
                    <joint name="left_elbow_joint" class="elbow" axis="0 1 0" range="-1.0472 2.0944"/>
                    <geom name="left_forearm" fromto="-0.01 0 -0.01 0.08 0 -0.01" size="0.032"/>
                    <body name="left_wrist_roll_link" pos="0.1 0.00188791 -0.01">
                      <inertial pos="0.01713944778 0.00053759094 4.8864e-07" mass="0.08544498" fullinertia="4.821544023e-05 3.722899093e-05 5.482106541e-05 -4.24511021e-06 5.10599e-09 -1.23525e-09"/>
                      <joint name="left_wrist_roll_joint" class="wrist_roll" axis="1 0 0" range="-1.972222054 1.972222054"/>
                      <body name="left_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.02299989837 -0.00111685314 -0.00111658096" mass="0.48404956" fullinertia="0.00016579646273 0.0004295405741 0.00042953697654 -1.231206746e-05 1.231699194e-05 8.1417712e-07"/>
                        <joint name="left_wrist_pitch_joint" class="wrist_pitch" axis="0 1 0" range="-1.614429558 1.614429558"/>
                        <geom name="left_wrist" fromto="-0.01 0 0 0.04 0 0" size="0.03"/>
                        <body name="left_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.02200381568 0.00049485096 0.00053861123" mass="0.08457647" fullinertia="4.929128828e-05 5.973338134e-05 3.928083826e-05 -4.5735494e-07 4.45867591e-06 4.3217198e-07"/>
                          <joint name="left_wrist_yaw_joint" class="wrist_yaw" axis="0 0 1" range="-1.614429558 1.614429558"/>
                          <body name="left_rubber_hand" pos="0.0415 0.003 0">
                            <inertial pos="0.05361310808 -0.0029590524 0.00215413091" mass="0.17" fullinertia="0.000100994852347 0.000281358715716 0.000218947704135 3.61859079052e-05 -7.4301518642e-07 3.30189743286e-06"/>
                            <geom name="left_hand" fromto="0.01 0 0 0.09 -0.02 0" size="0.03"/>
                          </body>
                          <site name="left_hand" pos="0.08 0 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="right_shoulder_pitch_link" pos="0.0039563 -0.10021 0.24778" euler="-0.27931 5.4949e-05 0.00019159">
              <inertial pos="0 -0.035892 -0.011628" mass="0.718" fullinertia="0.0004291 0.000453 0.000423 9.2e-06 6.4e-06 -2.26e-05"/>
              <joint name="right_shoulder_pitch_joint" class="shoulder_pitch" axis="0 1 0" range="-3.0892 2.6704"/>
              <geom name="right_shoulder" type="sphere" pos="0 -0.04 -0.01" size="0.035"/>
              <body name="right_shoulder_roll_link" pos="0 -0.038 -0.013831" euler="0.27925 0 0">
                <inertial pos="-0.000227 -0.00727 -0.063243" mass="0.643" fullinertia="0.0006177 0.0006912 0.0003894 1e-06 8.7e-06 5.3e-06"/>
                <joint name="right_shoulder_roll_joint" class="shoulder_roll" axis="1 0 0" range="-2.2515 1.5882"/>
                <body name="right_shoulder_yaw_link" pos="0 -0.00624 -0.1032">
                  <inertial pos="0.010773 0.002949 -0.072009" mass="0.734" fullinertia="0.0009988 0.0010605 0.0004354 -7.9e-06 0.0001412 2.86e-05"/>
                  <joint name="right_shoulder_yaw_joint" class="shoulder_yaw" axis="0 0 1" range="-2.618 2.618"/>
                  <geom name="right_upper_arm" fromto="0 0 -0.08 0 0 0.05" size="0.035"/>
                  <body name="right_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 -0.004454 -0.010062" mass="0.6" fullinertia="0.0002891 0.0004152 0.0004197 -6.53e-05 1.72e-05 5.6e-06"/>
                    <joint name="right_elbow_joint" class="elbow" axis="0 1 0" range="-1.0472 2.0944"/>
                    <geom name="right_forearm" fromto="-0.01 0 -0.01 0.08 0 -0.01" size="0.032"/>
                    <body name="right_wrist_roll_link" pos="0.1 -0.00188791 -0.01">
                      <inertial pos="0.01713944778 -0.00053759094 4.8864e-07" mass="0.08544498" fullinertia="4.821544023e-05 3.722899093e-05 5.482106541e-05 4.24511021e-06 5.10599e-09 1.23525e-09"/>
                      <joint name="right_wrist_roll_joint" class="wrist_roll" axis="1 0 0" range="-1.972222054 1.972222054"/>
                      <body name="right_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.02299989837 0.00111685314 -0.00111658096" mass="0.48404956" fullinertia="0.00016579646273 0.0004295405741 0.00042953697654 1.231206746e-05 1.231699194e-05 -8.1417712e-07"/>
                        <joint name="right_wrist_pitch_joint" class="wrist_pitch" axis="0 1 0" range="-1.614429558 1.614429558"/>
                        <geom name="right_wrist" fromto="-0.01 0 0 0.04 0 0" size="0.03"/>
                        <body name="right_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.02200381568 -0.00049485096 0.00053861123" mass="0.08457647" fullinertia="4.929128828e-05 5.973338134e-05 3.928083826e-05 4.5735494e-07 4.45867591e-06 -4.3217198e-07"/>
                          <joint name="right_wrist_yaw_joint" class="wrist_yaw" axis="0 0 1" range="-1.614429558 1.614429558"/>
                          <body name="right_rubber_hand" pos="0.0415 -0.003 0">
                            <inertial pos="0.05361310808 0.0029590524 0.00215413091" mass="0.17" fullinertia="0.000100994852347 0.000281358715716 0.000218947704135 -3.61859079052e-05 -7.4301518642e-07 -3.30189743286e-06"/>
                            <geom name="right_hand" fromto="0.01 0 0 0.09 0.02 0" size="0.03"/>
                          </body>
                          <site name="right_hand" pos="0.08 0 0"/>
                        </body>
                      </body>
                    </body>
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
    <position class="hip_pitch" name="left_hip_pitch" joint="left_hip_pitch_joint"/>
    <position class="hip_roll" name="left_hip_roll" joint="left_hip_roll_joint"/>
    <position class="hip_yaw" name="left_hip_yaw" joint="left_hip_yaw_joint"/>
    <position class="knee" name="left_knee" joint="left_knee_joint"/>
    <position class="ankle_pitch" name="left_ankle_pitch" joint="left_ankle_pitch_joint"/>
    <position class="ankle_roll" name="left_ankle_roll" joint="left_ankle_roll_joint"/>
    <position class="hip_pitch" name="right_hip_pitch" joint="right_hip_pitch_joint"/>
    <position class="hip_roll" name="right_hip_roll" joint="right_hip_roll_joint"/>
    <position class="hip_yaw" name="right_hip_yaw" joint="right_hip_yaw_joint"/>
    <position class="knee" name="right_knee" joint="right_knee_joint"/>
    <position class="ankle_pitch" name="right_ankle_pitch" joint="right_ankle_pitch_joint"/>
    <position class="ankle_roll" name="right_ankle_roll" joint="right_ankle_roll_joint"/>
    <position class="waist_yaw" name="waist_yaw" joint="waist_yaw_joint"/>
    <position class="waist_roll" name="waist_roll" joint="waist_roll_joint"/>
    <position class="waist_pitch" name="waist_pitch" joint="waist_pitch_joint"/>
    <position class="shoulder_pitch" name="left_shoulder_pitch" joint="left_shoulder_pitch_joint"/>
    <position class="shoulder_roll" name="left_shoulder_roll" joint="left_shoulder_roll_joint"/>
    <position class="shoulder_yaw" name="left_shoulder_yaw" joint="left_shoulder_yaw_joint"/>
    <position class="elbow" name="left_elbow" joint="left_elbow_joint"/>
    <position class="wrist_roll" name="left_wrist_roll" joint="left_wrist_roll_joint"/>
    <position class="wrist_pitch" name="left_wrist_pitch" joint="left_wrist_pitch_joint"/>
    <position class="wrist_yaw" name="left_wrist_yaw" joint="left_wrist_yaw_joint"/>
    <position class="shoulder_pitch" name="right_shoulder_pitch" joint="right_shoulder_pitch_joint"/>
    <position class="shoulder_roll" name="right_shoulder_roll" joint="right_shoulder_roll_joint"/>
    <position class="shoulder_yaw" name="right_shoulder_yaw" joint="right_shoulder_yaw_joint"/>
    <position class="elbow" name="right_elbow" joint="right_elbow_joint"/>
    <position class="wrist_roll" name="right_wrist_roll" joint="right_wrist_roll_joint"/>
    <position class="wrist_pitch" name="right_wrist_pitch" joint="right_wrist_pitch_joint"/>
    <position class="wrist_yaw" name="right_wrist_yaw" joint="right_wrist_yaw_joint"/>
  </actuator>

  <keyframe>
    <!-- knees slightly bent (hip pitch -0.1, knee 0.3, ankle pitch -0.2 rad: soles level),
         arms as in Menagerie's G1 "home"; pelvis height puts both soles on z = 0 -->
    <key name="stand"
      qpos="0 0 0.7842021819
        1 0 0 0
        -0.1 0 0 0.3 -0.2 0
        -0.1 0 0 0.3 -0.2 0
        0 0 0
        0.2 0.2 0 1.28 0 0 0
        0.2 -0.2 0 1.28 0 0 0"
      ctrl="-0.1 0 0 0.3 -0.2 0
        -0.1 0 0 0.3 -0.2 0
        0 0 0
        0.2 0.2 0 1.28 0 0 0
        0.2 -0.2 0 1.28 0 0 0"/>
  </keyframe>
</mujoco>
