# Joint Servo: 1 kHz PD torque law (joints, gains, limits: the robot file). Every parameter at its
# code default (test/test_parameter_docs.py); hrp2_suspension.params checks names, types and ranges.
# The comments are made from hrp2_suspension/params/table.py by `make docs`: change a value here, a
# description there. docs/parameters.md says what each one does and how to set it on a running node.
joint_servo:
  ros__parameters:
    # joint order of every joint vector (right leg then left leg); 12 values; read-only
    joint_names: [RLEG_HIP_Y, RLEG_HIP_R, RLEG_HIP_P, RLEG_KNEE, RLEG_ANKLE_P, RLEG_ANKLE_R, LLEG_HIP_Y, LLEG_HIP_R, LLEG_HIP_P, LLEG_KNEE, LLEG_ANKLE_P, LLEG_ANKLE_R]
    # PD stiffness per joint, Nm/rad; 12 values, each >= 0.0; live
    kp: [5000.0, 5000.0, 5000.0, 6000.0, 3000.0, 3000.0, 5000.0, 5000.0, 5000.0, 6000.0, 3000.0, 3000.0]
    # PD damping per joint, Nm s/rad; 12 values, each >= 0.0; live
    kd: [30.0, 30.0, 30.0, 50.0, 20.0, 20.0, 30.0, 30.0, 30.0, 50.0, 20.0, 20.0]
    # torque limit per joint, Nm; 12 values, each >= 0.0; read-only
    torque_limit: [200.0, 300.0, 300.0, 400.0, 300.0, 200.0, 200.0, 300.0, 300.0, 400.0, 300.0, 200.0]
    # servo period, s (a whole multiple of mujoco_bridge.timestep); (0.0, 0.01]; read-only
    dt: 0.001
    # period of the joint commands it interpolates, s (= pattern_generator.dt); (0.0, 0.1];
    # read-only
    command_period: 0.005
    watchdog:
      # lockstep: wall seconds to wait for the stabilizer's joint command; then it stops
      # (watchdog.stop_on_command_loss); [0.01, 60.0]; read-only
      lockstep_patience: 1.5
      # realtime: sim seconds without a new joint command before it stops
      # (watchdog.stop_on_command_loss); [0.005, 10.0]; read-only
      command_timeout: 0.02
      # what the servo does once its joint commands stop (watchdog.command_timeout,
      # watchdog.lockstep_patience): land_and_hold or hold_last (a lifted foot lowered onto the
      # support sole's plane in 0.3 s, then a hold of that command with twice the damping; or the
      # last command held, a foot in the air if it was lifted); read-only
      stop_on_command_loss: land_and_hold
    realtime:
      # realtime: sim seconds after its sensors' instant at which a joint command takes effect,
      # however early it came: one constant latency (varying from tick to tick, it shakes the
      # servo); a later one is used on arrival and counted late; [0.0, 0.004]; read-only
      command_delay: 0.004
