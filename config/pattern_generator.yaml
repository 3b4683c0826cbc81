# Pattern Generator: two-stage ZMP preview control (PatternConfig) and the walk (gait). Every
# parameter at its code default (test/test_parameter_docs.py); hrp2_suspension.params checks names,
# types and ranges. The comments are made from hrp2_suspension/params/table.py by `make docs`:
# change a value here, a description there. docs/parameters.md says what each one does and how to
# set it on a running node.
pattern_generator:
  ros__parameters:
    # sample period T of the references, s; (0.0, 0.1]; read-only
    dt: 0.005
    # stage-1 preview horizon, s (>= dt; HRP-2: 1.6 s); (0.0, 5.0]; read-only
    preview_time: 1.6
    # stage-2 preview horizon, s (0 disables it); [0.0, 5.0]; read-only
    second_stage_time: 0.8
    # waist height above the floor, m; [0.3, 1.5]; read-only
    body_height: 0.7
    # preview-control weight on the ZMP tracking error, 1/m^2; > 0.0; read-only
    q_e: 1.0
    # preview-control weight on the CoM jerk, s^6/m^2; > 0.0; read-only
    r: 1.0e-06
    # share of the stage-2 CoM correction applied; [0.0, 2.0]; read-only
    second_stage_gain: 1.0
    # fixed-point steps placing the body under the planned CoM; [0, 20]; read-only
    com_iterations: 1
    # walking speed, km/h; (0.0, 4.0]; read-only
    speed_kmh: 1.35
    # step period, s (0: automatic from the speed, else >= 0.2); [0.0, 3.0]; read-only
    step_period: 0.0
    # double-support share of the step period (0: automatic from the speed, else >= 0.05); [0.0,
    # 0.6]; read-only
    ds_ratio: 0.0
    # lateral distance between the sole centres, m; [0.05, 0.4]; read-only
    foot_spacing: 0.12
    # swing-foot lift height, m; [0.0, 0.2]; read-only
    step_height: 0.04
    # share of the swing at each end with no horizontal foot motion, 1; [0.0, 0.45]; read-only
    swing_margin: 0.1
    # single-support ZMP reference ahead of the sole centre, m (< 0: behind); [-0.1, 0.1]; read-only
    zmp_offset_x: -0.015
    # standing time before the first step, s (covers the preview horizons); [0.0, 60.0]; read-only
    stand_time: 3.0
    realtime:
      # realtime: periods ahead of its tick's sensors at which a reference is made (they depend on
      # time alone); across processes it must arrive before the judge stops waiting for it,
      # motion_suspension's watchdog.reference_timeout after them (lockstep: 1); [1, 20]; read-only
      reference_lead: 3
