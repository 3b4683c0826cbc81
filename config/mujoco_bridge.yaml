# MuJoCo bridge: physics, sensors (noise) and motors; publishes /clock. Every parameter at its code
# default (test/test_parameter_docs.py); hrp2_suspension.params checks names, types and ranges. The
# comments are made from hrp2_suspension/params/table.py by `make docs`: change a value here, a
# description there. docs/parameters.md says what each one does and how to set it on a running node.
mujoco_bridge:
  ros__parameters:
    # physics timestep, s (fixed by the MJCF model's <option timestep>); (0.0, 0.01]; read-only
    timestep: 0.001
    # sim seconds between two /clock messages, a whole number of timesteps (every 5 ms tick: what
    # the pattern generator keeps time by; each message costs the bridge and every reader 50-100
    # us); [0.001, 1.0]; read-only
    clock_period: 0.005
    # seed of the sensor-noise generator; [0, 2147483647]; read-only
    seed: 0
    # kept for older parameter files: mode (on every node) chooses lockstep or realtime; true with
    # mode lockstep is a start-up error naming both; read-only
    realtime: false
    # wall seconds to wait at start-up for every node in another process (discovered, its readers
    # and writers, the servo's law heard; a line a second names what is missing); then an error
    # naming them and a non-zero exit, no step taken; (0.0, 86400.0]; read-only
    startup_timeout: 60.0
    # sim seconds of 5 ms ticks the bridge keeps for the result record's per-tick fields and the
    # pictures (a longer run keeps its last ones, in bounded memory; the whole-run figures are
    # counted as it goes); [1.0, 86400.0]; read-only
    log_window: 120.0
    # height of the floor plane, m; [-1.0, 1.0]; read-only
    floor_height: 0.0
    # sliding friction coefficient of the floor; [0.0, 5.0]; read-only
    floor_friction: 1.0
    noise:
      # gyro white-noise std, rad/s (0 disables); [0.0, 1.0]; read-only
      gyro: 0.01
      # accelerometer white-noise std, m/s^2 (0 disables); [0.0, 10.0]; read-only
      accel: 0.05
      # foot F/T force white-noise std, N (0 disables); [0.0, 100.0]; read-only
      force: 2.0
      # foot F/T torque white-noise std, Nm (0 disables); [0.0, 10.0]; read-only
      torque: 0.2
      # encoder angle white-noise std, rad (0 disables); [0.0, 0.1]; read-only
      encoder: 1.0e-05
      # joint velocity white-noise std, rad/s (0 disables); [0.0, 1.0]; read-only
      encoder_velocity: 0.002
    watchdog:
      # lockstep: wall seconds to wait for the servo's torque (or setpoint) for a step; then the
      # damped hold takes over; [0.01, 60.0]; read-only
      lockstep_patience: 3.0
      # realtime: sim seconds without word from the servo (its torque; apart, its setpoint of each
      # tick) before the damped hold; [0.002, 10.0]; read-only
      servo_timeout: 0.05
      # damped hold: the servo's kd times this, the servo's kp, about the joint angles when the hold
      # began; [0.0, 100.0]; read-only
      hold_damping: 2.0
