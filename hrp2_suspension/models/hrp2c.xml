<!--
  HRP-2-class humanoid ("hrp2c") for hrp2_suspension.
  Published HRP-2 size: height ~1.54 m, mass 58 kg, CoM ~0.8 m in half-sitting.
  Mass split: waist 10 kg, chest + head + fixed arms 32 kg, each leg 8 kg.
  Legs in HRP-2 order: hip yaw (z), hip roll (x), hip pitch (y), knee (y), ankle pitch (y),
  ankle roll (x); hip axes intersect, ankle axes intersect. Thigh = shank = 0.30 m, ankle 0.105 m
  above the sole, box soles 0.24 x 0.14 x 0.04 m. Only the soles and (for fall detection) the
  other body geoms touch the floor; the body geoms never collide with each other.
  Actuators are torque motors: the joint servo closes the loop.
-->
<mujoco model="hrp2c">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" solver="Newton" iterations="50"
          tolerance="1e-10" cone="pyramidal" gravity="0 0 -9.81"/>
  <size memory="8M"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6"/>
  </visual>
  <default>
    <joint damping="0.2" armature="0.15"/>
    <geom contype="2" conaffinity="0" condim="3" friction="1.0 0.005 0.0001"
          solref="0.02 1" solimp="0.9 0.95 0.001" rgba="0.75 0.78 0.82 1"/>
    <motor ctrllimited="true"/>
    <site size="0.01" rgba="1 0 0 0.5" group="4"/>
    <default class="sole">
      <geom type="box" size="0.12 0.07 0.02" contype="1" conaffinity="0" rgba="0.2 0.2 0.25 1"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.6 0.65" rgb2="0.45 0.5 0.55"
             width="512" height="512" mark="edge" markrgb="0.3 0.3 0.3"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.05"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" contype="1" conaffinity="3"
          priority="1"/>
    <body name="waist" pos="0 0 0.7487">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="10" diaginertia="0.108 0.085 0.127"/>
      <geom name="waist_geom" type="box" size="0.10 0.14 0.08" pos="0 0 0"/>
      <site name="imu" pos="0 0 0"/>
      <body name="chest">
        <inertial pos="0 0 0.30" mass="32" diaginertia="2.25 1.95 0.78"/>
        <geom name="chest_geom" type="box" size="0.13 0.17 0.20" pos="0 0 0.28"/>
        <geom name="head_geom" type="sphere" size="0.11" pos="0 0 0.68"/>
        <geom name="r_arm_geom" type="capsule" size="0.045" fromto="0 -0.23 0.42 0 -0.25 -0.12"/>
        <geom name="l_arm_geom" type="capsule" size="0.045" fromto="0 0.23 0.42 0 0.25 -0.12"/>
      </body>
      <!-- right leg -->
      <body name="r_hip_yaw_link" pos="0 -0.06 -0.10">
        <joint name="RLEG_HIP_Y" axis="0 0 1" range="-0.8 0.8"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.002 0.002 0.002"/>
        <body name="r_hip_roll_link">
          <joint name="RLEG_HIP_R" axis="1 0 0" range="-0.6 0.6"/>
          <inertial pos="0 0 0" mass="0.5" diaginertia="0.002 0.002 0.002"/>
          <body name="r_thigh">
            <joint name="RLEG_HIP_P" axis="0 1 0" range="-2.2 0.7"/>
            <inertial pos="0 0 -0.15" mass="3.5" diaginertia="0.03 0.03 0.006"/>
            <geom name="r_thigh_geom" type="capsule" size="0.05" fromto="0 0 -0.04 0 0 -0.26"/>
            <body name="r_shank" pos="0 0 -0.30">
              <joint name="RLEG_KNEE" axis="0 1 0" range="-0.05 2.6"/>
              <inertial pos="0 0 -0.15" mass="2.5" diaginertia="0.022 0.022 0.004"/>
              <geom name="r_shank_geom" type="capsule" size="0.045" fromto="0 0 -0.04 0 0 -0.25"/>
              <body name="r_ankle_pitch_link" pos="0 0 -0.30">
                <joint name="RLEG_ANKLE_P" axis="0 1 0" range="-1.3 0.8"/>
                <inertial pos="0 0 0" mass="0.2" diaginertia="0.0005 0.0005 0.0005"/>
                <body name="r_foot">
                  <joint name="RLEG_ANKLE_R" axis="1 0 0" range="-0.6 0.6"/>
                  <inertial pos="0 0 -0.08" mass="0.8" diaginertia="0.002 0.005 0.006"/>
                  <geom name="r_sole" class="sole" pos="0 0 -0.085"/>
                  <site name="r_ft" pos="0 0 0"/>
                  <site name="r_sole_site" pos="0 0 -0.105"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <!-- left leg -->
      <body name="l_hip_yaw_link" pos="0 0.06 -0.10">
        <joint name="LLEG_HIP_Y" axis="0 0 1" range="-0.8 0.8"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.002 0.002 0.002"/>
        <body name="l_hip_roll_link">
          <joint name="LLEG_HIP_R" axis="1 0 0" range="-0.6 0.6"/>
          <inertial pos="0 0 0" mass="0.5" diaginertia="0.002 0.002 0.002"/>
          <body name="l_thigh">
            <joint name="LLEG_HIP_P" axis="0 1 0" range="-2.2 0.7"/>
            <inertial pos="0 0 -0.15" mass="3.5" diaginertia="0.03 0.03 0.006"/>
            <geom name="l_thigh_geom" type="capsule" size="0.05" fromto="0 0 -0.04 0 0 -0.26"/>
            <body name="l_shank" pos="0 0 -0.30">
              <joint name="LLEG_KNEE" axis="0 1 0" range="-0.05 2.6"/>
              <inertial pos="0 0 -0.15" mass="2.5" diaginertia="0.022 0.022 0.004"/>
              <geom name="l_shank_geom" type="capsule" size="0.045" fromto="0 0 -0.04 0 0 -0.25"/>
              <body name="l_ankle_pitch_link" pos="0 0 -0.30">
                <joint name="LLEG_ANKLE_P" axis="0 1 0" range="-1.3 0.8"/>
                <inertial pos="0 0 0" mass="0.2" diaginertia="0.0005 0.0005 0.0005"/>
                <body name="l_foot">
                  <joint name="LLEG_ANKLE_R" axis="1 0 0" range="-0.6 0.6"/>
                  <inertial pos="0 0 -0.08" mass="0.8" diaginertia="0.002 0.005 0.006"/>
                  <geom name="l_sole" class="sole" pos="0 0 -0.085"/>
                  <site name="l_ft" pos="0 0 0"/>
                  <site name="l_sole_site" pos="0 0 -0.105"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="RLEG_HIP_Y" joint="RLEG_HIP_Y" ctrlrange="-200 200"/>
    <motor name="RLEG_HIP_R" joint="RLEG_HIP_R" ctrlrange="-300 300"/>
    <motor name="RLEG_HIP_P" joint="RLEG_HIP_P" ctrlrange="-300 300"/>
    <motor name="RLEG_KNEE" joint="RLEG_KNEE" ctrlrange="-400 400"/>
    <motor name="RLEG_ANKLE_P" joint="RLEG_ANKLE_P" ctrlrange="-300 300"/>
    <motor name="RLEG_ANKLE_R" joint="RLEG_ANKLE_R" ctrlrange="-200 200"/>
    <motor name="LLEG_HIP_Y" joint="LLEG_HIP_Y" ctrlrange="-200 200"/>
    <motor name="LLEG_HIP_R" joint="LLEG_HIP_R" ctrlrange="-300 300"/>
    <motor name="LLEG_HIP_P" joint="LLEG_HIP_P" ctrlrange="-300 300"/>
    <motor name="LLEG_KNEE" joint="LLEG_KNEE" ctrlrange="-400 400"/>
    <motor name="LLEG_ANKLE_P" joint="LLEG_ANKLE_P" ctrlrange="-300 300"/>
    <motor name="LLEG_ANKLE_R" joint="LLEG_ANKLE_R" ctrlrange="-200 200"/>
  </actuator>
  <sensor>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accel" site="imu"/>
    <framequat name="imu_quat_truth" objtype="site" objname="imu"/>
    <force name="r_ft_force" site="r_ft"/>
    <torque name="r_ft_torque" site="r_ft"/>
    <force name="l_ft_force" site="l_ft"/>
    <torque name="l_ft_torque" site="l_ft"/>
  </sensor>
</mujoco>
