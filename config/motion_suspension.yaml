# Motion Suspension System. Placeholder: the Judge of Suspension parameters come later.
# Every parameter at its code default; hrp2_suspension.params checks names, types and ranges.
motion_suspension:
  ros__parameters:
    # control period, s (= pattern_generator.dt); (0.0, 0.1]; read-only
    dt: 0.005
    kalman:
      # Kalman: white-noise std of the gyro, rad/s; >= 0.0
      gyro_noise: 0.01
      # Kalman: gyro-bias random walk, rad/s per sqrt(s); >= 0.0
      bias_walk: 1.0e-05
      # Kalman: std of the accelerometer tilt (commanded body acceleration removed), rad; > 0.0
      accel_angle_noise: 0.03
