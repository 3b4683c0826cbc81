# The HRP-2-class humanoid this package ships (hrp2_suspension/models/hrp2c.xml): 12 leg joints
# in HRP-2's order, box soles. docs/new-robot.md says what each field holds.
name: hrp2c
model:
  mjcf: hrp2c.xml
base: waist
legs:  # hip to ankle
  right: [RLEG_HIP_Y, RLEG_HIP_R, RLEG_HIP_P, RLEG_KNEE, RLEG_ANKLE_P, RLEG_ANKLE_R]
  left: [LLEG_HIP_Y, LLEG_HIP_R, LLEG_HIP_P, LLEG_KNEE, LLEG_ANKLE_P, LLEG_ANKLE_R]
soles:
  right: {frame: r_sole_site}
  left: {frame: l_sole_site}
  size: [0.24, 0.14]  # length, width, m
force_torque: {right: r_ft, left: l_ft}
imu: imu
locked: {}
servo:  # per leg joint, hip to ankle
  kp: [5000.0, 5000.0, 5000.0, 6000.0, 3000.0, 3000.0]  # Nm/rad
  kd: [30.0, 30.0, 30.0, 50.0, 20.0, 20.0]  # Nm s/rad
  torque_limit: [200.0, 300.0, 300.0, 400.0, 300.0, 200.0]  # Nm
