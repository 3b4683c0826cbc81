# Stabilizer: ZMP feedback (StabilizerConfig) and its attitude Kalman filter. Every parameter at its
# code default (test/test_parameter_docs.py); hrp2_suspension.params checks names, types and ranges.
# The comments are made from hrp2_suspension/params/table.py by `make docs`: change a value here, a
# description there. docs/parameters.md says what each one does and how to set it on a running node.
stabilizer:
  ros__parameters:
    # control period, s (= pattern_generator.dt); (0.0, 0.1]; read-only
    dt: 0.005
    # k1: ZMP feedback on the CoM position error, m/m; <= 0.0; live
    k_cog: -1.272861
    # k2: ZMP feedback on the CoM velocity error, s; <= 0.0; live
    k_cog_vel: -0.3636738
    # k3: ZMP feedback on the ZMP error, m/m; <= 0.0; live
    k_zmp: -0.162
    # cutoff of the low-pass on the actual CoM velocity, Hz; (0.0, 100.0]; live
    com_vel_cutoff: 10.0
    # desired ZMP kept this far inside the sole in single support, m; [0.0, 0.05]; live
    sole_inset: 0.01
    # ankle damping control gain D, Nm s/rad; [1.0, 100000.0]; live
    damping_gain: 50.0
    # ankle damping return-to-zero time constant, s; (0.0, 100.0]; live
    damping_time: 1.5
    # limit of the ankle orientation offsets, rad; [0.0, 0.5]; live
    ankle_limit: 0.2
    # vertical load below which a foot is not under damping control, N; [0.0, 2000.0]; live
    contact_force: 50.0
    # foot-force-difference control gain, N s/m; [1.0, 10000000.0]; live
    force_diff_gain: 8000.0
    # foot-force-difference return-to-zero time constant, s; (0.0, 100.0]; live
    force_diff_time: 1.0
    # limit of the foot height offset, m; [0.0, 0.1]; live
    force_diff_limit: 0.03
    kalman:
      # Kalman: white-noise std of the gyro, rad/s; >= 0.0; read-only
      gyro_noise: 0.01
      # Kalman: gyro-bias random walk, rad/s per sqrt(s); >= 0.0; read-only
      bias_walk: 1.0e-05
      # Kalman: std of the accelerometer tilt (commanded body acceleration removed), rad; > 0.0;
      # read-only
      accel_angle_noise: 0.03
      # Kalman: the accelerometer's tilt as direction or gravity (the angle of the specific force,
      # or its horizontal part over g: unbiased in the mean); read-only
      tilt_measurement: direction
    watchdog:
      # lockstep: wall seconds to wait for a sensor sample of a tick; then the tick runs on the
      # latest; [0.01, 60.0]; read-only
      lockstep_patience: 0.5
