<!--
  vinespray: Kinova Gen3 7-DoF arm on a tracked base, holding a spray stick. Written for this
  project from Kinova's published joint frames, link masses and limits (primitive shapes only).

  Frames: world z up, the row runs along world x, the canopy is on the +y side. The vehicle slides
  along x (joint base_x); the arm base ("arm_base") is fixed on it with no rotation, so
  p_world = p_arm + (base_x, 0, 0) + mount offset. Joint i turns about the z axis of its child body.
  Units: m, kg, rad, s.

  The sprayer (stick offset and angle, spray distance) and the mount offset given here are the
  defaults; vinespray.robot.model patches them from RobotConfig / SprayerConfig at load.

  Continuous joints (1, 3, 5, 7) are given a software range of +-2 pi (one turn each way) so that a
  simulation never winds up without bound; the controller respects the same range.

  The Gen3's own controller compensates gravity: every arm body has gravcomp="1", routed through
  the joint actuators (actuatorgravcomp) so that servo plus compensation stays within the torque
  limits (actuatorfrcrange). Joint velocity servos: kv [N m s/rad], forcerange = torque limits.
-->
<mujoco model="gen3_sprayer">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81" integrator="implicitfast"/>

  <visual>
    <global offwidth="1600" offheight="1000"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.42 0.36 0.28" rgb2="0.38 0.32 0.25"
             width="256" height="256"/>
    <material name="ground" texture="grid" texrepeat="8 8" reflectance="0"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.62 0.76 0.92" rgb2="0.95 0.96 0.98"
             width="256" height="256"/>
    <material name="arm" rgba="0.72 0.74 0.77 1"/>
    <material name="actuator" rgba="0.20 0.21 0.23 1"/>
    <material name="hull" rgba="0.33 0.40 0.30 1"/>
    <material name="track" rgba="0.10 0.10 0.10 1"/>
    <material name="tank" rgba="0.85 0.87 0.90 1"/>
    <material name="sprayer" rgba="0.95 0.45 0.10 1"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="link">
      <!-- arm links touch the ground and the vehicle, never each other -->
      <geom contype="1" conaffinity="0" material="arm"/>
      <default class="housing">
        <geom type="cylinder" material="actuator"/>
      </default>
    </default>
    <default class="vehicle">
      <geom contype="0" conaffinity="1" material="hull"/>
    </default>
    <default class="large">
      <joint damping="0.1" armature="0.1" actuatorfrcrange="-39 39" actuatorgravcomp="true"/>
      <velocity kv="50" forcerange="-39 39" ctrlrange="-1.3963 1.3963"/>
    </default>
    <default class="small">
      <joint damping="0.05" armature="0.05" actuatorfrcrange="-9 9" actuatorgravcomp="true"/>
      <velocity kv="10" forcerange="-9 9" ctrlrange="-1.2218 1.2218"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 -2 6" dir="0.2 0.4 -1" directional="true" castshadow="true"
           diffuse="0.8 0.8 0.8"/>
    <geom name="ground" type="plane" size="0 0 0.05" material="ground" conaffinity="1"/>

    <!-- tracked vehicle: slides along the row (world x) -->
    <body name="vehicle" pos="0 0 0">
      <joint name="base_x" type="slide" axis="1 0 0" damping="10"/>
      <inertial pos="0 0 0.25" mass="150" diaginertia="6 16 19"/>
      <geom name="hull" class="vehicle" type="box" pos="0 0 0.30" size="0.55 0.24 0.10"/>
      <geom name="track_left" class="vehicle" type="box" pos="0 0.32 0.14" size="0.50 0.085 0.14"
            material="track"/>
      <geom name="track_left_front" class="vehicle" type="cylinder" fromto="0.5 0.235 0.14 0.5 0.405 0.14"
            size="0.14" material="track"/>
      <geom name="track_left_rear" class="vehicle" type="cylinder" fromto="-0.5 0.235 0.14 -0.5 0.405 0.14"
            size="0.14" material="track"/>
      <geom name="track_right" class="vehicle" type="box" pos="0 -0.32 0.14" size="0.50 0.085 0.14"
            material="track"/>
      <geom name="track_right_front" class="vehicle" type="cylinder" fromto="0.5 -0.235 0.14 0.5 -0.405 0.14"
            size="0.14" material="track"/>
      <geom name="track_right_rear" class="vehicle" type="cylinder" fromto="-0.5 -0.235 0.14 -0.5 -0.405 0.14"
            size="0.14" material="track"/>
      <geom name="tank" class="vehicle" type="box" pos="-0.36 0 0.53" size="0.17 0.17 0.13" material="tank"/>
      <geom name="mount" class="vehicle" type="cylinder" fromto="0 0 0.40 0 0 0.45" size="0.07"
            material="actuator"/>

      <!-- Kinova Gen3 7-DoF; body frames as in Kinova's description -->
      <body name="arm_base" pos="0 0 0.45">
        <geom name="base_link" class="link" type="cylinder" fromto="0 0 0 0 0 0.14" size="0.05" mass="1.697"/>
        <site name="arm_base" size="0.01"/>
        <body name="shoulder" pos="0 0 0.15643" quat="0 1 0 0" gravcomp="1">
          <joint name="joint_1" class="large" range="-6.283185307179586 6.283185307179586"/>
          <geom name="shoulder_housing" class="housing" fromto="0 0 0.02 0 0 -0.03" size="0.05" mass="0.68865"/>
          <geom name="shoulder_tube" class="link" type="capsule" fromto="0 0 0 0 0.005375 -0.12838" size="0.046"
                mass="0.68865"/>
          <body name="half_arm_1" pos="0 0.005375 -0.12838" quat="0.7071067811865476 0.7071067811865476 0 0"
                gravcomp="1">
            <joint name="joint_2" class="large" range="-2.24 2.24"/>
            <geom name="half_arm_1_housing" class="housing" fromto="0 0 -0.05 0 0 0.05" size="0.05" mass="0.5818"/>
            <geom name="half_arm_1_tube" class="link" type="capsule" fromto="0 0 0 0 -0.21038 -0.006375" size="0.045"
                  mass="0.5818"/>
            <body name="half_arm_2" pos="0 -0.21038 -0.006375" quat="0.7071067811865476 -0.7071067811865476 0 0"
                  gravcomp="1">
              <joint name="joint_3" class="large" range="-6.283185307179586 6.283185307179586"/>
              <geom name="half_arm_2_housing" class="housing" fromto="0 0 -0.05 0 0 0.05" size="0.05" mass="0.5818"/>
              <geom name="half_arm_2_tube" class="link" type="capsule" fromto="0 0 0 0 0.006375 -0.21038" size="0.045"
                    mass="0.5818"/>
              <body name="forearm" pos="0 0.006375 -0.21038" quat="0.7071067811865476 0.7071067811865476 0 0"
                    gravcomp="1">
                <joint name="joint_4" class="large" range="-2.57 2.57"/>
                <geom name="forearm_housing" class="housing" fromto="0 0 -0.05 0 0 0.05" size="0.05" mass="0.4651"/>
                <geom name="forearm_tube" class="link" type="capsule" fromto="0 0 0 0 -0.20843 -0.006375" size="0.04"
                      mass="0.4651"/>
                <body name="wrist_1" pos="0 -0.20843 -0.006375" quat="0.7071067811865476 -0.7071067811865476 0 0"
                      gravcomp="1">
                  <joint name="joint_5" class="small" range="-6.283185307179586 6.283185307179586"/>
                  <geom name="wrist_1_housing" class="housing" fromto="0 0 -0.04 0 0 0.04" size="0.04" mass="0.33905"/>
                  <geom name="wrist_1_tube" class="link" type="capsule" fromto="0 0 0 0 0.00017505 -0.10593" size="0.035"
                        mass="0.33905"/>
                  <body name="wrist_2" pos="0 0.00017505 -0.10593" quat="0.7071067811865476 0.7071067811865476 0 0"
                        gravcomp="1">
                    <joint name="joint_6" class="small" range="-2.09 2.09"/>
                    <geom name="wrist_2_housing" class="housing" fromto="0 0 -0.04 0 0 0.04" size="0.04" mass="0.33905"/>
                    <geom name="wrist_2_tube" class="link" type="capsule" fromto="0 0 0 0 -0.10593 -0.00017505"
                          size="0.035" mass="0.33905"/>
                    <body name="bracelet" pos="0 -0.10593 -0.00017505" quat="0.7071067811865476 -0.7071067811865476 0 0"
                          gravcomp="1">
                      <joint name="joint_7" class="small" range="-6.283185307179586 6.283185307179586"/>
                      <geom name="bracelet_housing" class="housing" fromto="0 0 -0.04 0 0 0.02" size="0.04" mass="0.25"/>
                      <geom name="bracelet_tube" class="link" type="capsule" fromto="0 0 0 0 0 -0.061525" size="0.04"
                            mass="0.25"/>
                      <!-- tool flange; the sprayer is rigidly attached to it -->
                      <body name="sprayer" pos="0 0 -0.061525" quat="0 1 0 0" gravcomp="1">
                        <site name="flange" size="0.01"/>
                        <!-- stick: assumed 0.2 kg (not published) -->
                        <geom name="stick" class="link" type="capsule" fromto="0 0 0 0 0.076 0.48" size="0.012"
                              mass="0.2" material="sprayer"/>
                        <body name="nozzle" pos="0 0.076 0.48" quat="0.9659258262890683 -0.25881904510252074 0 0"
                              gravcomp="1">
                          <!-- nozzle: assumed 0.1 kg; its z axis is the spray direction -->
                          <geom name="nozzle" class="link" type="cylinder" fromto="0 0 -0.03 0 0 0.02" size="0.02"
                                mass="0.1" material="sprayer"/>
                          <site name="nozzle" size="0.008"/>
                          <site name="spray" pos="0 0 0.35" size="0.015" rgba="0.1 0.5 1 0.6"/>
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
    <velocity name="base_x_vel" joint="base_x" kv="3000" forcerange="-2000 2000" ctrlrange="-1.5 1.5"/>
    <velocity name="joint_1_vel" joint="joint_1" class="large"/>
    <velocity name="joint_2_vel" joint="joint_2" class="large"/>
    <velocity name="joint_3_vel" joint="joint_3" class="large"/>
    <velocity name="joint_4_vel" joint="joint_4" class="large"/>
    <velocity name="joint_5_vel" joint="joint_5" class="small"/>
    <velocity name="joint_6_vel" joint="joint_6" class="small"/>
    <velocity name="joint_7_vel" joint="joint_7" class="small"/>
  </actuator>

  <keyframe>
    <!-- base_x, then the preferred spraying pose q_d -->
    <key name="spray" qpos="0 -1.5707963267948966 -1.2288 3.141592653589793 -2.28 0 -0.7211 1.5707963267948966"/>
    <key name="zero" qpos="0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
