"""Every node's parameters in one declarative table (ROS-free).

:data:`NODE_PARAMS` lists, per node of the graph, each parameter its ``config/<node>.yaml`` sets:
name, kind, default, description (with units), range and read-only flag, what an rclpy node
needs to declare it with a ``ParameterDescriptor`` (``FloatingPointRange`` / ``IntegerRange``)
and what the one-process loop needs to build its :class:`~hrp2_suspension.spec.Settings`.
Defaults and ranges of the core's values are read from the core dataclasses (``PatternConfig``,
``SuspensionConfig``, ``GaitParameters``, ...), never written again here; the shipped
``config/<node>.yaml`` files list every one at its default. :data:`WIRING_PARAMS` lists the run's
wiring each node also declares (``mode``, ``run_spec``, ``config_dir``, ...: bringup and the
launch file set them on the command line, no YAML holds them); :data:`DECLARED_PARAMS` is both,
every parameter a node declares. docs/parameters.md and the comments of ``config/*.yaml`` are
made from them (:mod:`.docs`, ``make docs``).

Names follow ROS 2 conventions: groups are dotted (``kalman.gyro_noise``, ``noise.gyro``) and may be
written nested in the YAML, as ``rcl``'s parameter parser flattens them the same way.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from ..core.bounds import bounds_of
from ..core.estimation import JUDGE_KALMAN, TILT_MEASUREMENTS, KalmanConfig
from ..core.gait import MAX_SPEED_KMH, GaitParameters
from ..core.judge import JudgeConfig
from ..core.pattern import PatternConfig
from ..core.robot import N_JOINTS
from ..core.servo import ServoConfig
from ..core.servo_stop import STOP_MODES, ServoStopConfig
from ..core.stabilizer import StabilizerConfig
from ..core.suspension import GATES, STRATEGIES, SuspensionConfig
from ..sim.hardware import SensorNoise
from ..spec import LOG_WINDOW_S
from .declaration import ParamSpec


def _default_joint_names() -> tuple[str, ...]:
    from ..core.robot import DEFAULT_ROBOT
    from ..robots.description import load_description

    return load_description(DEFAULT_ROBOT).joint_names


NODES: tuple[str, ...] = (
    "mujoco_bridge",
    "pattern_generator",
    "motion_suspension",
    "stabilizer",
    "joint_servo",
)
"""The node names of the graph (docs/contracts.md, "Topics and QoS"), in data-flow order."""


_PATTERN = PatternConfig()
_STAB = StabilizerConfig()
_KALMAN = KalmanConfig()
_SERVO = ServoConfig.nominal()  # the default robot's file (a run's robot file sets its own)
_SERVO_JOINTS = _default_joint_names()
_NOISE = SensorNoise()


def _floats(values: tuple[Any, ...]) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _kalman_params(k: KalmanConfig = _KALMAN) -> tuple[ParamSpec, ...]:
    """An attitude filter's noise model (the stabilizer's and the judge's own)."""
    return (
        ParamSpec(
            "kalman.gyro_noise",
            "float",
            k.gyro_noise,
            "Kalman: white-noise std of the gyro, rad/s",
            minimum=0.0,
        ),
        ParamSpec(
            "kalman.bias_walk",
            "float",
            k.bias_walk,
            "Kalman: gyro-bias random walk, rad/s per sqrt(s)",
            minimum=0.0,
        ),
        ParamSpec(
            "kalman.accel_angle_noise",
            "float",
            k.accel_angle_noise,
            "Kalman: std of the accelerometer tilt (commanded body acceleration removed), rad",
            minimum=0.0,
            exclusive_minimum=True,
        ),
        ParamSpec(
            "kalman.tilt_measurement",
            "str",
            k.tilt_measurement,
            f"Kalman: the accelerometer's tilt as {' or '.join(TILT_MEASUREMENTS)} (the angle "
            "of the specific force, or its horizontal part over g: unbiased in the mean)",
        ),
    )


def _control_dt(default: float, description: str) -> ParamSpec:
    return ParamSpec(
        "dt",
        "float",
        default,
        description,
        minimum=0.0,
        maximum=0.1,
        read_only=True,
        exclusive_minimum=True,
    )


def _patience(default: float, waits_for: str, then: str) -> ParamSpec:
    """Lockstep mode's wall-clock patience for an input (a dead producer is noticed after it)."""
    return ParamSpec("watchdog.lockstep_patience", "float", default,
                     f"lockstep: wall seconds to wait for {waits_for}; then {then}",
                     minimum=0.01, maximum=60.0)


_BRIDGE: tuple[ParamSpec, ...] = (
    ParamSpec(
        "timestep",
        "float",
        0.001,
        "physics timestep, s (fixed by the MJCF model's <option timestep>)",
        minimum=0.0,
        maximum=0.01,
        read_only=True,
        exclusive_minimum=True,
    ),
    ParamSpec("clock_period", "float", 0.005,
              "sim seconds between two /clock messages, a whole number of timesteps (every "
              "5 ms tick: what the pattern generator keeps time by; each message costs the "
              "bridge and every reader 50-100 us)", minimum=0.001, maximum=1.0,
              read_only=True),
    ParamSpec("seed", "int", 0, "seed of the sensor-noise generator", minimum=0,
              maximum=2**31 - 1, read_only=True),
    ParamSpec("realtime", "bool", False,
              "kept for older parameter files: mode (on every node) chooses lockstep or "
              "realtime; true with mode lockstep is a start-up error naming both",
              read_only=True),
    ParamSpec("startup_timeout", "float", 60.0,
              "wall seconds to wait at start-up for every node in another process (discovered, "
              "its readers and writers, the servo's law heard; a line a second names what is "
              "missing); then an error naming them and a non-zero exit, no step taken",
              minimum=0.0, maximum=86400.0, exclusive_minimum=True, read_only=True),
    ParamSpec("log_window", "float", LOG_WINDOW_S,
              "sim seconds of 5 ms ticks the bridge keeps for the result record's per-tick "
              "fields and the pictures (a longer run keeps its last ones, in bounded memory; "
              "the whole-run figures are counted as it goes)",
              minimum=1.0, maximum=86400.0, read_only=True),
    ParamSpec("floor_height", "float", 0.0, "height of the floor plane, m", minimum=-1.0,
              maximum=1.0, read_only=True),
    ParamSpec("floor_friction", "float", 1.0, "sliding friction coefficient of the floor",
              minimum=0.0, maximum=5.0, read_only=True),
    ParamSpec("noise.gyro", "float", _NOISE.gyro, "gyro white-noise std, rad/s (0 disables)",
              minimum=0.0, maximum=1.0),
    ParamSpec("noise.accel", "float", _NOISE.accel,
              "accelerometer white-noise std, m/s^2 (0 disables)", minimum=0.0, maximum=10.0),
    ParamSpec("noise.force", "float", _NOISE.force,
              "foot F/T force white-noise std, N (0 disables)", minimum=0.0, maximum=100.0),
    ParamSpec("noise.torque", "float", _NOISE.torque,
              "foot F/T torque white-noise std, Nm (0 disables)", minimum=0.0, maximum=10.0),
    ParamSpec("noise.encoder", "float", _NOISE.encoder,
              "encoder angle white-noise std, rad (0 disables)", minimum=0.0, maximum=0.1),
    ParamSpec("noise.encoder_velocity", "float", _NOISE.encoder_velocity,
              "joint velocity white-noise std, rad/s (0 disables)", minimum=0.0, maximum=1.0),
    _patience(3.0, "the servo's torque (or setpoint) for a step", "the damped hold takes over"),
    ParamSpec("watchdog.servo_timeout", "float", 0.05,
              "realtime: sim seconds without word from the servo (its torque; apart, its "
              "setpoint of each tick) before the damped hold",
              minimum=0.002, maximum=10.0),
    ParamSpec("watchdog.hold_damping", "float", 2.0,
              "damped hold: the servo's kd times this, the servo's kp, about the joint angles "
              "when the hold began", minimum=0.0, maximum=100.0),
)

def _mirror(name: str, cls: type, description: str, read_only: bool = True,
            prefix: str = "") -> ParamSpec:
    """The parameter ``prefix + name`` mirroring field ``name`` of core dataclass ``cls``: its
    default (when it has one) and its range are the field's."""
    field = next(f for f in dataclasses.fields(cls) if f.name == name)
    default = field.default
    if isinstance(default, bool):
        return ParamSpec(prefix + name, "bool", default, description, read_only=read_only)
    kind = "int" if isinstance(default, int) else "float"
    return ParamSpec(prefix + name, kind, default, description, read_only=read_only,
                     **bounds_of(cls, name).as_kwargs())


def _automatic(name: str, description: str) -> ParamSpec:
    """A gait value that is 0 for "automatic from the speed", else in the core's range (the
    rule is checked by ``loading``)."""
    bounds = bounds_of(GaitParameters, name)
    return ParamSpec(name, "float", 0.0,
                     f"{description} (0: automatic from the speed, else >= {bounds.minimum})",
                     minimum=0.0, maximum=bounds.maximum, read_only=True)


_PATTERN_PARAMS: tuple[ParamSpec, ...] = (
    _mirror("dt", PatternConfig, "sample period T of the references, s"),
    _mirror("preview_time", PatternConfig, "stage-1 preview horizon, s (>= dt; HRP-2: 1.6 s)"),
    _mirror("second_stage_time", PatternConfig, "stage-2 preview horizon, s (0 disables it)"),
    _mirror("body_height", PatternConfig, "waist height above the floor, m"),
    _mirror("q_e", PatternConfig, "preview-control weight on the ZMP tracking error, 1/m^2"),
    _mirror("r", PatternConfig, "preview-control weight on the CoM jerk, s^6/m^2"),
    _mirror("second_stage_gain", PatternConfig, "share of the stage-2 CoM correction applied"),
    _mirror("com_iterations", PatternConfig,
            "fixed-point steps placing the body under the planned CoM"),
    # gait: per-run
    ParamSpec("speed_kmh", "float", 1.35, "walking speed, km/h", minimum=0.0,
              maximum=MAX_SPEED_KMH, read_only=True, exclusive_minimum=True),
    _automatic("step_period", "step period, s"),
    _automatic("ds_ratio", "double-support share of the step period"),
    # gait: fixed
    _mirror("foot_spacing", GaitParameters, "lateral distance between the sole centres, m"),
    _mirror("step_height", GaitParameters, "swing-foot lift height, m"),
    _mirror("swing_margin", GaitParameters,
            "share of the swing at each end with no horizontal foot motion, 1"),
    _mirror("zmp_offset_x", GaitParameters,
            "single-support ZMP reference ahead of the sole centre, m (< 0: behind)"),
    _mirror("stand_time", GaitParameters,
            "standing time before the first step, s (covers the preview horizons)"),
    ParamSpec("realtime.reference_lead", "int", 3,
              "realtime: periods ahead of its tick's sensors at which a reference is made (they "
              "depend on time alone); across processes it must arrive before the judge stops "
              "waiting for it, motion_suspension's watchdog.reference_timeout after them "
              "(lockstep: 1)", minimum=1, maximum=20),
)

_STABILIZER_PARAMS: tuple[ParamSpec, ...] = (
    _control_dt(_STAB.dt, "control period, s (= pattern_generator.dt)"),
    ParamSpec("k_cog", "float", _STAB.k_cog, "k1: ZMP feedback on the CoM position error, m/m",
              maximum=0.0, read_only=False),
    ParamSpec("k_cog_vel", "float", _STAB.k_cog_vel,
              "k2: ZMP feedback on the CoM velocity error, s", maximum=0.0, read_only=False),
    ParamSpec("k_zmp", "float", _STAB.k_zmp, "k3: ZMP feedback on the ZMP error, m/m",
              maximum=0.0, read_only=False),
    ParamSpec("com_vel_cutoff", "float", _STAB.com_vel_cutoff,
              "cutoff of the low-pass on the actual CoM velocity, Hz", minimum=0.0,
              maximum=100.0, exclusive_minimum=True, read_only=False),
    ParamSpec("sole_inset", "float", _STAB.sole_inset,
              "desired ZMP kept this far inside the sole in single support, m", minimum=0.0,
              maximum=0.05, read_only=False),
    ParamSpec("damping_gain", "float", _STAB.damping_gain,
              "ankle damping control gain D, Nm s/rad", minimum=1.0, maximum=1e5, read_only=False),
    ParamSpec("damping_time", "float", _STAB.damping_time,
              "ankle damping return-to-zero time constant, s", minimum=0.0, maximum=100.0,
              exclusive_minimum=True, read_only=False),
    ParamSpec("ankle_limit", "float", _STAB.ankle_limit,
              "limit of the ankle orientation offsets, rad", minimum=0.0, maximum=0.5,
              read_only=False),
    ParamSpec("contact_force", "float", _STAB.contact_force,
              "vertical load below which a foot is not under damping control, N", minimum=0.0,
              maximum=2000.0, read_only=False),
    ParamSpec("force_diff_gain", "float", _STAB.force_diff_gain,
              "foot-force-difference control gain, N s/m", minimum=1.0, maximum=1e7,
              read_only=False),
    ParamSpec("force_diff_time", "float", _STAB.force_diff_time,
              "foot-force-difference return-to-zero time constant, s", minimum=0.0,
              maximum=100.0, exclusive_minimum=True, read_only=False),
    ParamSpec("force_diff_limit", "float", _STAB.force_diff_limit,
              "limit of the foot height offset, m", minimum=0.0, maximum=0.1, read_only=False),
    *_kalman_params(),
    _patience(0.5, "a sensor sample of a tick", "the tick runs on the latest"),
)

_SERVO_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("joint_names", "str_list", _SERVO_JOINTS,
              "joint order of every joint vector (right leg then left leg)", read_only=True,
              length=N_JOINTS),
    ParamSpec("kp", "float_list", _floats(_SERVO.kp), "PD stiffness per joint, Nm/rad",
              minimum=0.0, length=N_JOINTS, read_only=False),
    ParamSpec("kd", "float_list", _floats(_SERVO.kd), "PD damping per joint, Nm s/rad",
              minimum=0.0, length=N_JOINTS, read_only=False),
    ParamSpec("torque_limit", "float_list", _floats(_SERVO.torque_limit),
              "torque limit per joint, Nm", minimum=0.0, length=N_JOINTS),
    ParamSpec("dt", "float", _SERVO.dt,
              "servo period, s (a whole multiple of mujoco_bridge.timestep)", minimum=0.0,
              maximum=0.01, read_only=True, exclusive_minimum=True),
    ParamSpec("command_period", "float", _SERVO.command_period,
              "period of the joint commands it interpolates, s (= pattern_generator.dt)",
              minimum=0.0, maximum=0.1, read_only=True, exclusive_minimum=True),
    _patience(1.5, "the stabilizer's joint command", "it stops (watchdog.stop_on_command_loss)"),
    ParamSpec("watchdog.command_timeout", "float", 0.02,
              "realtime: sim seconds without a new joint command before it stops "
              "(watchdog.stop_on_command_loss)", minimum=0.005, maximum=10.0),
    ParamSpec("watchdog.stop_on_command_loss", "str", ServoStopConfig().mode,
              "what the servo does once its joint commands stop (watchdog.command_timeout, "
              f"watchdog.lockstep_patience): {' or '.join(STOP_MODES)} (a lifted foot lowered "
              "onto the support sole's plane in 0.3 s, then a hold of that command with twice "
              "the damping; or the last command held, a foot in the air if it was lifted)"),
    ParamSpec("realtime.command_delay", "float", 0.004,
              "realtime: sim seconds after its sensors' instant at which a joint command takes "
              "effect, however early it came: one constant latency (varying from tick to "
              "tick, it shakes the servo); a later one is used on arrival and counted late",
              minimum=0.0, maximum=0.004),
)

_JUDGE_TEXT = {
    "posture_threshold": "phi_threshold of eq 2: body-posture error that sets Eflag_phi, rad",
    "posture_count_max": "count_phi_max of eq 3: 5 ms ticks of posture error to latch Jflag",
    "impact_threshold": "vertical force on either foot that counts as an impact, N",
    "impact_count_max": "count_max of the impact source, ticks",
    "capture_point_source": "judge by the capture point too (beyond the paper; off keeps the "
                            "paper's sources)",
    "capture_point_threshold": "distance of the measured capture point (estimated CoM + its "
                               "velocity / omega) from the reference's that counts as an error "
                               "(a push, a trip), m",
    "capture_point_count_max": "count_max of the capture-point source, ticks",
    "slip_threshold": "slip observer: relative speed of the two loaded soles, m/s",
    "slip_count_max": "count_max of the slip source, ticks",
    "slip_min_force": "slip observer: both feet must carry at least this, N",
    "servo_error_threshold": "servo tracking error of any joint that counts as an error, rad",
    "servo_count_max": "count_max of the servo source (saturation or tracking error), ticks",
    "stale_ticks": "no new or bit-identical IMU/F-T/encoder sample for this many ticks = stale",
    "sensor_count_max": "count_max of the invalid/stale sensor source, ticks",
    "reference_count_max": "count_max of the reference source: ticks without a new pattern "
                           "reference (dead or late pattern generator)",
    "aflag_margin": "epsilon of eq 8: margin on |distance to right foot - to left foot|, m",
    "foot_height_tolerance": "equal foot heights of eq 8 within this, m",
}


def _judge_params() -> tuple[ParamSpec, ...]:
    return tuple(_mirror(f.name, JudgeConfig, _JUDGE_TEXT[f.name], read_only=False,
                         prefix="judge.") for f in dataclasses.fields(JudgeConfig))


_SUSP = SuspensionConfig()
_SUSPENSION_PARAMS: tuple[ParamSpec, ...] = (
    _control_dt(_PATTERN.dt, "control period, s (= pattern_generator.dt)"),
    *_kalman_params(JUDGE_KALMAN),
    *_judge_params(),
    _mirror("t_e", SuspensionConfig, "T_e of eqs 10-11: time to bring the body to rest, s "
            "(0: the one with eq 13's largest margin, sqrt(2 z_c / g); else >= 0.05)",
            read_only=False, prefix="suspension."),
    _mirror("alpha", SuspensionConfig, "alpha of eq 13: about half the foot length, m",
            read_only=False, prefix="suspension."),
    ParamSpec("suspension.strategy", "str", _SUSP.strategy,
              f"stop strategy: {' or '.join(STRATEGIES)} (the paper's eqs 10-12, or the "
              "capture point held in the support polygon, from any phase)", read_only=False),
    ParamSpec("suspension.gate", "str", _SUSP.gate,
              f"when the stop begins after a Jflag: {' or '.join(GATES)} (eq 9's middle of "
              "double support, or at once in any phase, a lifted foot landing first)",
              read_only=False),
    _patience(0.5, "a sensor sample or the pattern's reference of a tick",
              "the tick runs on the latest (a missing reference raises the judge's reference "
              "source)"),
    ParamSpec("watchdog.reference_timeout", "float", 0.004,
              "realtime: sim seconds a pattern reference may lag the sensors before the tick "
              "runs without it (at once when a later one has come, or when the pattern "
              "generator in this process has made it); keep it under the control period "
              "(pattern_generator.dt, 5 ms), so that the tick's command still comes within "
              "its tick", minimum=0.001, maximum=10.0),
    ParamSpec("watchdog.servo_error_timeout", "float", 0.02,
              "realtime: sim seconds without the servo's error (servo/error, one a tick) "
              "after which the servo counts as failed (the servo source sees an unknown "
              "error, saturated), as lockstep does once watchdog.lockstep_patience has passed; "
              "at least two control periods (an error a tick late is not silence)",
              minimum=0.01, maximum=10.0),
)

NODE_PARAMS: dict[str, tuple[ParamSpec, ...]] = {
    "mujoco_bridge": _BRIDGE,
    "pattern_generator": _PATTERN_PARAMS,
    "motion_suspension": _SUSPENSION_PARAMS,
    "stabilizer": _STABILIZER_PARAMS,
    "joint_servo": _SERVO_PARAMS,
}
"""Every node's own parameters: what its ``config/<node>.yaml`` sets."""

MODES: tuple[str, ...] = ("lockstep", "realtime")
"""The values of every node's ``mode``."""

RUN_SPEC = ParamSpec(
    "run_spec", "str", "{}",
    "the run as JSON: scenario, speed_kmh, duration, seed, noise, step_period, ds_ratio, "
    "options {obstacle_x, obstacle_height, drop_height, rise_height, drop_x, stop_at, "
    "release_after, stop_every, slip_x, friction, fault_at, fault_joint, fault_fraction, "
    "fault, fault_duration, fault_delay, push_at, push_impulse, push_direction}",
    read_only=True,
)
ROBOT = ParamSpec(
    "robot", "str", "hrp2c",
    "the robot: a shipped robot's name (hrp2c, jvrc1) or a robot file's path "
    "(docs/new-robot.md); a run_spec that names one must name the same", read_only=True)
MODE = ParamSpec("mode", "str", "lockstep",
                 "lockstep (the bridge steps when the servo's command for the step has arrived) "
                 "or realtime (the bridge steps on the wall clock)", read_only=True)
REALTIME_PRIORITY = ParamSpec(
    "realtime_priority", "int", 0,
    "SCHED_FIFO priority of the process's loop thread while it spins, as ros2_control runs "
    "its loop; its other threads at 30 (0: the normal scheduler; the process takes the highest "
    "of its nodes'). Without the permission: a warning, and the normal scheduler", minimum=0,
    maximum=98,
    read_only=True)
CPU_LATENCY = ParamSpec(
    "cpu_latency_us", "int", -1,
    "the longest wake-up latency (us) this process asks of every CPU while it runs, through "
    "the kernel's CPU latency QoS (/dev/cpu_dma_latency), as cyclictest does: 0 keeps an idle "
    "CPU polling instead of halting, so a sample or a deadline wakes its thread at once (-1: "
    "nothing asked). Without the permission: a warning, and the kernel's idle states",
    minimum=-1, maximum=1_000_000, read_only=True)
CONFIG_DIR = ParamSpec(
    "config_dir", "str", "",
    "folder of every node's <node>.yaml of the run, where this node reads the other nodes' "
    "values it depends on (the pattern's body height for z_c and the first pose, the servo's "
    "law, the judge's stale_ticks); empty: the package's config", read_only=True)
PARAMS_FILE = ParamSpec(
    "params_file", "str", "",
    "a ROS 2 parameter file over those (bringup --params-file, the launch file's "
    "params_file:=): its other nodes' sections count here too; empty: none", read_only=True)
RESULT_PATH = ParamSpec("result_path", "str", "",
                        "write the result record (JSON) here when the run ends", read_only=True)
EXTRA_SUBSCRIBERS = ParamSpec(
    "extra_subscribers", "int", 0,
    "listeners besides the four nodes (e.g. a bag recorder) that every topic must have before "
    "the first step", minimum=0, maximum=100, read_only=True)
PROCESS_LAYOUT = ParamSpec(
    "process_layout", "str", "",
    "which nodes share a process, e.g. 'mujoco_bridge+joint_servo pattern_generator+"
    "motion_suspension+stabilizer' (nodes/compose.py links those of one process by calls): "
    "the readers the first step waits for follow from it; empty: one process per node",
    read_only=True)

_WIRING = (RUN_SPEC, ROBOT, MODE, REALTIME_PRIORITY, CPU_LATENCY)
_RUN_FILES = (CONFIG_DIR, PARAMS_FILE)  # where a node finds the other nodes' values
WIRING_PARAMS: dict[str, tuple[ParamSpec, ...]] = {
    node: (*_WIRING, *((RESULT_PATH, EXTRA_SUBSCRIBERS, PROCESS_LAYOUT)
                       if node == "mujoco_bridge" else ()), *_RUN_FILES)
    for node in NODES
}
"""The run's wiring every node declares besides its own parameters, all read-only: what bringup
(``graph.node_args``) and the launch file pass each node on the command line (``-p``); no
``config/<node>.yaml`` holds them, and the parameter files' checks (``loading``) do not know
them."""

DECLARED_PARAMS: dict[str, tuple[ParamSpec, ...]] = {
    node: NODE_PARAMS[node] + WIRING_PARAMS[node] for node in NODES
}
"""Every parameter each node declares, in the order it declares them (besides rclpy's own
``use_sim_time`` and ``start_type_description_service``)."""

GAIT_FIELDS: tuple[str, ...] = (
    "speed_kmh",
    "step_period",
    "ds_ratio",
    "foot_spacing",
    "step_height",
    "swing_margin",
    "zmp_offset_x",
    "stand_time",
)
"""The pattern_generator parameters that describe the walk rather than the generator."""


def parameter_table() -> str:
    """Every node's own parameters as one Markdown table (docs/parameters.md has every
    declared one, node by node): live ones take a set on the running node from its next tick,
    the others refuse it."""
    rows = ["| node | parameter | default | range | set while running | meaning |",
            "|---|---|---|---|---|---|"]
    for node, specs in NODE_PARAMS.items():
        for spec in specs:
            default = spec.default
            if isinstance(default, tuple):  # per-joint lists: say so rather than list 12
                default = (f"{len(default)} x {default[0]}" if len(set(default)) == 1
                           else f"{len(default)} values")
            rows.append(f"| {node} | `{spec.name}` | {default} | {spec.range_text()} | "
                        f"{'read-only' if spec.read_only else '**live**'} | "
                        f"{_markdown(spec.description)} |")
    return "\n".join(rows)


def _markdown(text: str) -> str:
    return text.replace("|", "/").replace("<", "&lt;").replace(">", "&gt;")
