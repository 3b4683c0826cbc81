# Motion Suspension System: Judge of Suspension (eqs 1-9) and Suspension Motion Generator (eqs
# 10-13). Every parameter at its code default (test/test_parameter_docs.py); hrp2_suspension.params
# checks names, types and ranges. The comments are made from hrp2_suspension/params/table.py by
# `make docs`: change a value here, a description there. docs/parameters.md says what each one does
# and how to set it on a running node.
motion_suspension:
  ros__parameters:
    # control period, s (= pattern_generator.dt); (0.0, 0.1]; read-only
    dt: 0.005
    kalman:
      # Kalman: white-noise std of the gyro, rad/s; >= 0.0; read-only
      gyro_noise: 0.01
      # Kalman: gyro-bias random walk, rad/s per sqrt(s); >= 0.0; read-only
      bias_walk: 1.0e-05
      # Kalman: std of the accelerometer tilt (commanded body acceleration removed), rad; > 0.0;
      # read-only
      accel_angle_noise: 0.3
      # Kalman: the accelerometer's tilt as direction or gravity (the angle of the specific force,
      # or its horizontal part over g: unbiased in the mean); read-only
      tilt_measurement: gravity
    judge:
      # phi_threshold of eq 2: body-posture error that sets Eflag_phi, rad; > 0.0; live
      posture_threshold: 0.035
      # count_phi_max of eq 3: 5 ms ticks of posture error to latch Jflag; [1, 100000]; live
      posture_count_max: 4
      # vertical force on either foot that counts as an impact, N; > 0.0; live
      impact_threshold: 800.0
      # count_max of the impact source, ticks; [1, 100000]; live
      impact_count_max: 1
      # slip observer: relative speed of the two loaded soles, m/s; > 0.0; live
      slip_threshold: 0.1
      # count_max of the slip source, ticks; [1, 100000]; live
      slip_count_max: 4
      # slip observer: both feet must carry at least this, N; > 0.0; live
      slip_min_force: 100.0
      # servo tracking error of any joint that counts as an error, rad; > 0.0; live
      servo_error_threshold: 0.15
      # count_max of the servo source (saturation or tracking error), ticks; [1, 100000]; live
      servo_count_max: 4
      # no new or bit-identical IMU/F-T/encoder sample for this many ticks = stale; [1, 100000];
      # live
      stale_ticks: 4
      # count_max of the invalid/stale sensor source, ticks; [1, 100000]; live
      sensor_count_max: 2
      # count_max of the reference source: ticks without a new pattern reference (dead or late
      # pattern generator); [1, 100000]; live
      reference_count_max: 2
      # epsilon of eq 8: margin on |distance to right foot - to left foot|, m; > 0.0; live
      aflag_margin: 0.01
      # equal foot heights of eq 8 within this, m; > 0.0; live
      foot_height_tolerance: 0.0001
      # judge by the capture point too (beyond the paper; off keeps the paper's sources); live
      capture_point_source: false
      # distance of the measured capture point (estimated CoM + its velocity / omega) from the
      # reference's that counts as an error (a push, a trip), m; > 0.0; live
      capture_point_threshold: 0.08
      # count_max of the capture-point source, ticks; [1, 100000]; live
      capture_point_count_max: 4
    suspension:
      # T_e of eqs 10-11: time to bring the body to rest, s (0: the one with eq 13's largest margin,
      # sqrt(2 z_c / g); else >= 0.05); [0.0, 2.0]; live
      t_e: 0.3
      # alpha of eq 13: about half the foot length, m; [0.0, 0.5]; live
      alpha: 0.12
      # stop strategy: linear_deceleration or capture_point (the paper's eqs 10-12, or the capture
      # point held in the support polygon, from any phase); live
      strategy: linear_deceleration
      # when the stop begins after a Jflag: aflag or immediate (eq 9's middle of double support, or
      # at once in any phase, a lifted foot landing first); live
      gate: aflag
    watchdog:
      # lockstep: wall seconds to wait for a sensor sample or the pattern's reference of a tick;
      # then the tick runs on the latest (a missing reference raises the judge's reference source);
      # [0.01, 60.0]; read-only
      lockstep_patience: 0.5
      # realtime: sim seconds a pattern reference may lag the sensors before the tick runs without
      # it (at once when a later one has come, or when the pattern generator in this process has
      # made it); keep it under the control period (pattern_generator.dt, 5 ms), so that the tick's
      # command still comes within its tick; [0.001, 10.0]; read-only
      reference_timeout: 0.004
      # realtime: sim seconds without the servo's error (servo/error, one a tick) after which the
      # servo counts as failed (the servo source sees an unknown error, saturated), as lockstep does
      # once watchdog.lockstep_patience has passed; at least two control periods (an error a tick
      # late is not silence); [0.01, 10.0]; read-only
      servo_error_timeout: 0.02
