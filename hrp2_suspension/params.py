"""Every node's parameters in one declarative table, and the loaders built on it (ROS-free).

:data:`NODE_PARAMS` lists, per node of the graph (``mujoco_bridge``, ``pattern_generator``,
``motion_suspension``, ``stabilizer``, ``joint_servo``), each parameter's name, kind, default,
description (with units), range and read-only flag: what an rclpy node needs to declare it with a
``ParameterDescriptor`` (``FloatingPointRange`` / ``IntegerRange``), and what the one-process loop
needs to build its :class:`~hrp2_suspension.loop.Settings`. The defaults are read from the core
dataclasses (``PatternConfig()``, ``StabilizerConfig()``, ``ServoConfig.nominal()``, ...), and the
shipped ``config/<node>.yaml`` files list every parameter at those defaults.

Names follow ROS 2 conventions: groups are dotted (``kalman.gyro_noise``, ``noise.gyro``) and may be
written nested in the YAML, as ``rcl``'s parameter parser flattens them the same way.

Values are checked the way ROS 2 would check them, plus ranges: in a YAML file a float parameter
must be written as a float (``50.0``, not ``50``: ROS 2 refuses an integer for a double
parameter); booleans are never numbers; lists have a fixed length; floats are finite.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import yaml

from .core.estimation import KalmanConfig
from .core.gait import GaitParameters
from .core.judge import JudgeConfig
from .core.pattern import PatternConfig
from .core.robot import JOINT_NAMES, N_JOINTS, model_path
from .core.servo import ServoConfig
from .core.stabilizer import StabilizerConfig
from .core.suspension import STRATEGIES, SuspensionConfig
from .sim.hardware import SensorNoise

if TYPE_CHECKING:
    from .loop import Settings

Kind = Literal["float", "int", "bool", "str", "float_list", "str_list"]
"""Parameter kinds; they map to ROS 2 DOUBLE, INTEGER, BOOL, STRING, DOUBLE_ARRAY, STRING_ARRAY."""

NODES: tuple[str, ...] = (
    "mujoco_bridge",
    "pattern_generator",
    "motion_suspension",
    "stabilizer",
    "joint_servo",
)
"""The node names of the graph (contracts, see DESIGN.md), in data-flow order."""

_PERIOD_TOLERANCE = 1e-9


class ParameterError(ValueError):
    """A parameter value, name or file that cannot be used.

    The message starts with ``<node>.<parameter>:`` (or ``<node>:`` for a problem with a node
    as a whole, or the file name for a file that cannot be parsed).
    """


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    Attributes:
        name: Parameter name; dotted for groups (``kalman.gyro_noise``).
        kind: Value kind (see :data:`Kind`).
        default: Default value (a tuple for list kinds).
        description: One line, with units.
        minimum: Inclusive lower bound (per element for ``float_list``), or None.
        maximum: Inclusive upper bound (per element for ``float_list``), or None.
        read_only: Fixed once the node has started (``ParameterDescriptor.read_only``).
        length: Required number of elements for list kinds, or None for any length.
        exclusive_minimum: The lower bound itself is not allowed (``value > minimum``). ROS 2
            ranges are inclusive: a node declares ``minimum`` as the range's ``from_value`` and
            rejects the bound itself in its set-parameters callback (via :func:`validate`).
    """

    name: str
    kind: Kind
    default: Any
    description: str
    minimum: float | int | None = None
    maximum: float | int | None = None
    read_only: bool = False
    length: int | None = None
    exclusive_minimum: bool = False

    def check(self, node: str, value: Any, *, strict_types: bool = False) -> Any:
        """Return ``value`` converted to this parameter's Python type, or raise.

        Args:
            node: Node name, used in error messages.
            value: The candidate value.
            strict_types: Refuse integers for float kinds (what ROS 2 does with a YAML file).

        Returns:
            A ``float``, ``int``, ``bool``, ``str`` or a tuple of floats / strings.

        Raises:
            ParameterError: Wrong type, wrong length, non-finite or out of range.
        """
        where = f"{node}.{self.name}"
        if self.kind == "float":
            return self._check_float(where, value, strict_types)
        if self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(f"{where}: expected an integer, got {_describe(value)}")
            self._check_range(where, value)
            return int(value)
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ParameterError(f"{where}: expected true or false, got {_describe(value)}")
            return value
        if self.kind == "str":
            if not isinstance(value, str):
                raise ParameterError(f"{where}: expected a string, got {_describe(value)}")
            return value
        # list kinds
        if isinstance(value, str | bytes) or not isinstance(value, list | tuple):
            raise ParameterError(f"{where}: expected a list, got {_describe(value)}")
        if self.length is not None and len(value) != self.length:
            raise ParameterError(f"{where}: expected {self.length} values, got {len(value)}")
        if self.kind == "float_list":
            return tuple(
                self._check_float(f"{where}[{i}]", v, strict_types) for i, v in enumerate(value)
            )
        for i, v in enumerate(value):
            if not isinstance(v, str):
                raise ParameterError(f"{where}[{i}]: expected a string, got {_describe(v)}")
        return tuple(value)

    def _check_float(self, where: str, value: Any, strict_types: bool) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(f"{where}: expected a float, got {_describe(value)}")
        if isinstance(value, int) and strict_types:
            raise ParameterError(
                f"{where}: expected a float, got the integer {value} (write {value}.0: ROS 2 "
                "refuses an integer for a double parameter)"
            )
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"{where}: {value} is not a finite number")
        self._check_range(where, value)
        return value

    def _check_range(self, where: str, value: float | int) -> None:
        if self.minimum is not None:
            if self.exclusive_minimum and value <= self.minimum:
                raise ParameterError(f"{where}: {value} is not above the minimum {self.minimum}")
            if value < self.minimum:
                raise ParameterError(f"{where}: {value} is below the minimum {self.minimum}")
        if self.maximum is not None and value > self.maximum:
            raise ParameterError(f"{where}: {value} is above the maximum {self.maximum}")


def _describe(value: Any) -> str:
    """A short 'the <type> <value>' for error messages."""
    kind = {bool: "boolean", int: "integer", float: "float", str: "string"}.get(
        type(value), type(value).__name__
    )
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"the {kind} {text}"


# ------------------------------------------------------------------------------ the table
_PATTERN = PatternConfig()
_STAB = StabilizerConfig()
_KALMAN = KalmanConfig()
# the judge's own filter trusts the gyro longer (walking accelerations are not posture errors)
_JUDGE_KALMAN = KalmanConfig(accel_angle_noise=0.3)
_SERVO = ServoConfig.nominal()
_NOISE = SensorNoise()
_GAIT = {f.name: f.default for f in dataclasses.fields(GaitParameters)}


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


def _patience(default: float, waits_for: str) -> ParamSpec:
    """Lockstep mode's wall-clock patience for an input (a dead producer is noticed after it)."""
    return ParamSpec("watchdog.lockstep_patience", "float", default,
                     f"lockstep: wall seconds to wait for {waits_for} before going on without "
                     "it", minimum=0.01, maximum=60.0)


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
    ParamSpec("seed", "int", 0, "seed of the sensor-noise generator", minimum=0,
              maximum=2**31 - 1, read_only=True),
    ParamSpec("realtime", "bool", False,
              "step on the wall clock with the latest command (false: lockstep)", read_only=True),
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
    _patience(3.0, "the servo's torque command; then the damped hold takes over"),
    ParamSpec("watchdog.servo_timeout", "float", 0.05,
              "realtime: sim seconds without a servo torque command before the damped hold",
              minimum=0.002, maximum=10.0),
    ParamSpec("watchdog.hold_damping", "float", 2.0,
              "damped hold: the servo's kd times this, the servo's kp, about the joint angles "
              "when the hold began", minimum=0.0, maximum=100.0),
)

_PATTERN_PARAMS: tuple[ParamSpec, ...] = (
    _control_dt(_PATTERN.dt, "sample period T of the references, s"),
    ParamSpec("preview_time", "float", _PATTERN.preview_time,
              "stage-1 preview horizon, s (>= dt; HRP-2: 1.6 s)", minimum=0.0, maximum=5.0,
              read_only=True, exclusive_minimum=True),
    ParamSpec("second_stage_time", "float", _PATTERN.second_stage_time,
              "stage-2 preview horizon, s (0 disables stage 2)", minimum=0.0, maximum=5.0,
              read_only=True),
    ParamSpec("body_height", "float", _PATTERN.body_height,
              "waist height above the floor, m", minimum=0.5, maximum=0.76, read_only=True),
    ParamSpec("q_e", "float", _PATTERN.q_e,
              "preview-control weight on the ZMP tracking error, 1/m^2", minimum=0.0,
              read_only=True, exclusive_minimum=True),
    ParamSpec("r", "float", _PATTERN.r, "preview-control weight on the CoM jerk, s^6/m^2",
              minimum=0.0, read_only=True, exclusive_minimum=True),
    ParamSpec("second_stage_gain", "float", _PATTERN.second_stage_gain,
              "share of the stage-2 CoM correction applied, 1",
              minimum=0.0, maximum=2.0, read_only=True),
    ParamSpec("com_iterations", "int", _PATTERN.com_iterations,
              "fixed-point steps placing the body under the planned CoM", minimum=0,
              maximum=20, read_only=True),
    # gait: per-run
    ParamSpec("speed_kmh", "float", 1.35, "walking speed, km/h", minimum=0.0, maximum=5.0,
              read_only=True, exclusive_minimum=True),
    ParamSpec("step_period", "float", 0.0,
              "step period, s (0: automatic from the speed, else >= 0.2)", minimum=0.0,
              maximum=3.0, read_only=True),
    ParamSpec("ds_ratio", "float", 0.0,
              "double-support share of the step period (0: automatic, else >= 0.05)",
              minimum=0.0, maximum=0.6, read_only=True),
    # gait: fixed
    ParamSpec("foot_spacing", "float", _GAIT["foot_spacing"],
              "lateral distance between the sole centres, m", minimum=0.05, maximum=0.4,
              read_only=True),
    ParamSpec("step_height", "float", _GAIT["step_height"], "swing-foot lift height, m",
              minimum=0.0, maximum=0.2, read_only=True),
    ParamSpec("swing_margin", "float", _GAIT["swing_margin"],
              "share of the swing at each end with no horizontal foot motion, 1", minimum=0.0,
              maximum=0.45, read_only=True),
    ParamSpec("zmp_offset_x", "float", _GAIT["zmp_offset_x"],
              "single-support ZMP reference ahead of the sole centre, m (< 0: behind)",
              minimum=-0.1, maximum=0.1, read_only=True),
    ParamSpec("stand_time", "float", 3.0,
              "standing time before the first step, s (covers the preview horizons)",
              minimum=0.0, maximum=60.0, read_only=True),
)

_STABILIZER_PARAMS: tuple[ParamSpec, ...] = (
    _control_dt(_STAB.dt, "control period, s (= pattern_generator.dt)"),
    ParamSpec("k_cog", "float", _STAB.k_cog, "k1: ZMP feedback on the CoM position error, m/m",
              maximum=0.0),
    ParamSpec("k_cog_vel", "float", _STAB.k_cog_vel,
              "k2: ZMP feedback on the CoM velocity error, s", maximum=0.0),
    ParamSpec("k_zmp", "float", _STAB.k_zmp, "k3: ZMP feedback on the ZMP error, m/m",
              maximum=0.0),
    ParamSpec("com_vel_cutoff", "float", _STAB.com_vel_cutoff,
              "cutoff of the low-pass on the actual CoM velocity, Hz", minimum=0.0,
              maximum=100.0, exclusive_minimum=True),
    ParamSpec("sole_inset", "float", _STAB.sole_inset,
              "desired ZMP kept this far inside the sole in single support, m", minimum=0.0,
              maximum=0.05),
    ParamSpec("damping_gain", "float", _STAB.damping_gain,
              "ankle damping control gain D, Nm s/rad", minimum=1.0, maximum=1e5),
    ParamSpec("damping_time", "float", _STAB.damping_time,
              "ankle damping return-to-zero time constant, s", minimum=0.0, maximum=100.0,
              exclusive_minimum=True),
    ParamSpec("ankle_limit", "float", _STAB.ankle_limit,
              "limit of the ankle orientation offsets, rad", minimum=0.0, maximum=0.5),
    ParamSpec("contact_force", "float", _STAB.contact_force,
              "vertical load below which a foot is not under damping control, N", minimum=0.0,
              maximum=2000.0),
    ParamSpec("force_diff_gain", "float", _STAB.force_diff_gain,
              "foot-force-difference control gain, N s/m", minimum=1.0, maximum=1e7),
    ParamSpec("force_diff_time", "float", _STAB.force_diff_time,
              "foot-force-difference return-to-zero time constant, s", minimum=0.0,
              maximum=100.0, exclusive_minimum=True),
    ParamSpec("force_diff_limit", "float", _STAB.force_diff_limit,
              "limit of the foot height offset, m", minimum=0.0, maximum=0.1),
    ParamSpec("posture_gain", "float", _STAB.posture_gain,
              "body-posture error fed back to the body command, rad/rad", minimum=0.0,
              maximum=1.0),
    ParamSpec("posture_time", "float", _STAB.posture_time,
              "posture feedback time constant, s", minimum=0.0, maximum=100.0,
              exclusive_minimum=True),
    *_kalman_params(),
    _patience(0.5, "a sensor sample of a tick; then the tick runs on the latest"),
)

_SERVO_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("joint_names", "str_list", JOINT_NAMES,
              "joint order of every joint vector (right leg then left leg)", read_only=True,
              length=N_JOINTS),
    ParamSpec("kp", "float_list", _floats(_SERVO.kp), "PD stiffness per joint, Nm/rad",
              minimum=0.0, length=N_JOINTS),
    ParamSpec("kd", "float_list", _floats(_SERVO.kd), "PD damping per joint, Nm s/rad",
              minimum=0.0, length=N_JOINTS),
    ParamSpec("torque_limit", "float_list", _floats(_SERVO.torque_limit),
              "torque limit per joint, Nm", minimum=0.0, length=N_JOINTS),
    ParamSpec("dt", "float", _SERVO.dt,
              "servo period, s (a whole multiple of mujoco_bridge.timestep)", minimum=0.0,
              maximum=0.01, read_only=True, exclusive_minimum=True),
    ParamSpec("command_period", "float", _SERVO.command_period,
              "period of the joint commands it interpolates, s (= pattern_generator.dt)",
              minimum=0.0, maximum=0.1, read_only=True, exclusive_minimum=True),
    _patience(1.5, "the stabilizer's joint command; then it holds the last one"),
    ParamSpec("watchdog.command_timeout", "float", 0.02,
              "realtime: sim seconds without a new joint command before it reports holding "
              "the last one", minimum=0.005, maximum=10.0),
)

_JUDGE_TEXT = {
    "posture_threshold": "phi_threshold of eq 2: body-posture error that sets Eflag_phi, rad",
    "posture_count_max": "count_phi_max of eq 3: 5 ms ticks of posture error to latch Jflag",
    "impact_threshold": "vertical force on either foot that counts as an impact, N",
    "impact_count_max": "count_max of the impact source, ticks",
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
    judge = JudgeConfig()
    specs = []
    for f in dataclasses.fields(JudgeConfig):
        value = getattr(judge, f.name)
        if isinstance(value, int):
            specs.append(ParamSpec(f"judge.{f.name}", "int", value, _JUDGE_TEXT[f.name],
                                   minimum=1, maximum=100000))
        else:
            specs.append(ParamSpec(f"judge.{f.name}", "float", float(value),
                                   _JUDGE_TEXT[f.name], minimum=0.0, exclusive_minimum=True))
    return tuple(specs)


_SUSP = SuspensionConfig()
_SUSPENSION_PARAMS: tuple[ParamSpec, ...] = (
    _control_dt(_PATTERN.dt, "control period, s (= pattern_generator.dt)"),
    *_kalman_params(_JUDGE_KALMAN),
    *_judge_params(),
    ParamSpec("suspension.t_e", "float", _SUSP.t_e,
              "T_e of eqs 10-11: time to bring the body to rest, s", minimum=0.0, maximum=5.0,
              exclusive_minimum=True),
    ParamSpec("suspension.alpha", "float", _SUSP.alpha,
              "alpha of eq 13: about half the foot length, m", minimum=0.0, maximum=0.5),
    ParamSpec("suspension.strategy", "str", _SUSP.strategy,
              f"stop strategy: {', '.join(STRATEGIES)}", read_only=True),
    _patience(0.5, "a sensor sample or the pattern's reference of a tick; then the tick runs "
              "on the latest (a missing reference raises the judge's reference source)"),
    ParamSpec("watchdog.reference_timeout", "float", 0.01,
              "realtime: sim seconds a pattern reference may lag the sensors before the tick "
              "runs without it", minimum=0.001, maximum=10.0),
)

NODE_PARAMS: dict[str, tuple[ParamSpec, ...]] = {
    "mujoco_bridge": _BRIDGE,
    "pattern_generator": _PATTERN_PARAMS,
    "motion_suspension": _SUSPENSION_PARAMS,
    "stabilizer": _STABILIZER_PARAMS,
    "joint_servo": _SERVO_PARAMS,
}
"""Every node's declared parameters."""

_BY_NAME: dict[str, dict[str, ParamSpec]] = {
    node: {p.name: p for p in specs} for node, specs in NODE_PARAMS.items()
}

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


# ------------------------------------------------------------------------------ lookups
def param_spec(node: str, name: str) -> ParamSpec:
    """The spec of ``node.name``; ParameterError if either is unknown."""
    return _specs(node)[_known(node, name)]


def defaults(node: str) -> dict[str, Any]:
    """Every parameter of ``node`` at its default."""
    return {p.name: p.default for p in NODE_PARAMS[_node(node)]}


def _node(node: str) -> str:
    if node not in NODE_PARAMS:
        raise ParameterError(f"{node}: unknown node; the nodes are {', '.join(NODES)}")
    return node


def _specs(node: str) -> dict[str, ParamSpec]:
    return _BY_NAME[_node(node)]


def _known(node: str, name: str) -> str:
    specs = _specs(node)
    if name not in specs:
        close = difflib.get_close_matches(name, specs, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ParameterError(f"{node}.{name}: unknown parameter{hint}")
    return name


def _flatten(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings to dotted names, as rcl's YAML parser does."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


# ------------------------------------------------------------------------------ validation
def validate(
    node: str, values: Mapping[str, Any] | None = None, *, strict_types: bool = False
) -> dict[str, Any]:
    """Check ``values`` for ``node``, fill the defaults, return every parameter's value.

    Args:
        node: One of :data:`NODES`.
        values: Parameter values by name; dotted names or nested mappings.
        strict_types: Refuse integers for float parameters (as ROS 2 does with YAML files).
            Python callers may leave it off and pass ``50`` for ``50.0``.

    Returns:
        ``{name: value}`` for every parameter of the node (lists as tuples).

    Raises:
        ParameterError: Unknown node or parameter, wrong type or length, non-finite value,
            value out of range, or values that do not fit together within the node.
    """
    specs = _specs(node)
    given = _flatten(values or {})
    out = {name: spec.default for name, spec in specs.items()}
    for name, value in given.items():
        spec = specs[_known(node, name)]
        out[name] = spec.check(node, value, strict_types=strict_types)
    _check_node(node, out)
    return out


def _check_node(node: str, v: dict[str, Any]) -> None:
    """Constraints between the parameters of one node."""
    if node == "mujoco_bridge":
        model_dt = model_timestep()
        if abs(v["timestep"] - model_dt) > _PERIOD_TOLERANCE:
            raise ParameterError(
                f"mujoco_bridge.timestep: {v['timestep']} s differs from the model's timestep "
                f"{model_dt} s"
            )
    elif node == "pattern_generator":
        if v["preview_time"] < v["dt"]:
            raise ParameterError(
                f"pattern_generator.preview_time: {v['preview_time']} s is shorter than "
                f"pattern_generator.dt {v['dt']} s"
            )
        if v["step_period"] != 0.0 and v["step_period"] < 0.2:
            raise ParameterError(
                f"pattern_generator.step_period: {v['step_period']} s must be 0 (automatic) "
                "or in [0.2, 3.0]"
            )
        if v["ds_ratio"] != 0.0 and v["ds_ratio"] < 0.05:
            raise ParameterError(
                f"pattern_generator.ds_ratio: {v['ds_ratio']} must be 0 (automatic) or in "
                "[0.05, 0.6]"
            )
    elif node == "joint_servo" and tuple(v["joint_names"]) != JOINT_NAMES:
        raise ParameterError(
            f"joint_servo.joint_names: must be the model's joint order {list(JOINT_NAMES)}"
        )


def model_timestep() -> float:
    """The physics timestep of the shipped MJCF model (``<option timestep>``), s."""
    option = ET.parse(model_path()).getroot().find("option")
    text = option.get("timestep") if option is not None else None
    return float(text) if text is not None else 0.002  # MuJoCo's default


def _multiple(period: float, base: float) -> bool:
    ratio = period / base
    return round(ratio) >= 1 and abs(ratio - round(ratio)) <= _PERIOD_TOLERANCE * max(ratio, 1)


def check_periods(params: Mapping[str, Mapping[str, Any]]) -> None:
    """Check that the periods of the graph fit together (DESIGN.md, Timing).

    ``mujoco_bridge.timestep`` divides ``joint_servo.dt``, which divides
    ``joint_servo.command_period``, which equals ``pattern_generator.dt``, ``stabilizer.dt`` and
    ``motion_suspension.dt``. Nodes missing from ``params`` count at their defaults.

    Raises:
        ParameterError: Naming the two parameters that do not fit.
    """

    def get(node: str, name: str) -> float:
        return float(params.get(node, {}).get(name, _specs(node)[name].default))

    physics = get("mujoco_bridge", "timestep")
    servo = get("joint_servo", "dt")
    command = get("joint_servo", "command_period")
    pattern = get("pattern_generator", "dt")
    if not _multiple(servo, physics):
        raise ParameterError(
            f"joint_servo.dt: {servo} s is not a whole multiple of mujoco_bridge.timestep "
            f"{physics} s"
        )
    if not _multiple(command, servo):
        raise ParameterError(
            f"joint_servo.command_period: {command} s is not a whole multiple of joint_servo.dt "
            f"{servo} s"
        )
    for node, name, value in (
        ("joint_servo", "command_period", command),
        ("stabilizer", "dt", get("stabilizer", "dt")),
        ("motion_suspension", "dt", get("motion_suspension", "dt")),
    ):
        if abs(value - pattern) > _PERIOD_TOLERANCE:
            raise ParameterError(
                f"{node}.{name}: {value} s differs from pattern_generator.dt {pattern} s"
            )


# ------------------------------------------------------------------------------ YAML
class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-6`` as a float (YAML 1.2 / rcl do; PyYAML does not)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+][0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def _node_key(key: Any, path: Path) -> str:
    """``node``, ``/node`` or ``/namespace/node`` -> ``node``."""
    if not isinstance(key, str):
        raise ParameterError(f"{path}: node name {key!r} is not a string")
    name = key.rstrip("/").rsplit("/", 1)[-1]
    if "*" in name:
        raise ParameterError(f"{key}: wildcard node names are not supported ({path})")
    return name


def load_yaml(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file (``node_name: {ros__parameters: {...}}``).

    Every node in the file is validated (:func:`validate` with ``strict_types=True``) and
    completed with its defaults.

    Args:
        path: The YAML file.

    Returns:
        ``{node: {parameter: value}}`` for the nodes in the file.

    Raises:
        OSError: The file cannot be read.
        ParameterError: Unparsable YAML, unknown node, no ``ros__parameters``, or a bad
            parameter (see :func:`validate`).
    """
    path = Path(path)
    try:
        data = yaml.load(path.read_text(), Loader=_Loader)  # noqa: S506 - a SafeLoader
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, Mapping) or not data:
        raise ParameterError(f"{path}: expected 'node_name: {{ros__parameters: ...}}' entries")
    out: dict[str, dict[str, Any]] = {}
    for key, entry in data.items():
        node = _node_key(key, path)
        _node(node)
        if not isinstance(entry, Mapping) or "ros__parameters" not in entry:
            raise ParameterError(f"{node}: no 'ros__parameters' mapping under '{key}' ({path})")
        extra = [k for k in entry if k != "ros__parameters"]
        if extra:
            raise ParameterError(
                f"{node}: unexpected key {extra[0]!r} next to 'ros__parameters' ({path})"
            )
        params = entry["ros__parameters"]
        if params is None:
            params = {}
        if not isinstance(params, Mapping):
            raise ParameterError(f"{node}: 'ros__parameters' must be a mapping ({path})")
        if node in out:
            raise ParameterError(f"{node}: given twice in {path}")
        out[node] = validate(node, params, strict_types=True)
    return out


def config_file(node: str, config_dir: Path | None = None) -> Path | None:
    """``config/<node>.yaml`` in ``config_dir``, or the package's (source tree or share)."""
    _node(node)
    if config_dir is not None:
        path = Path(config_dir) / f"{node}.yaml"
        return path if path.is_file() else None
    from .ros_env import find_share_file

    return find_share_file(f"config/{node}.yaml")


def load_config(
    config_dir: Path | None = None, overrides: Mapping[str, Mapping[str, Any]] | None = None
) -> dict[str, dict[str, Any]]:
    """Every node's parameters: ``config/<node>.yaml`` where present, then ``overrides``.

    Args:
        config_dir: Folder holding ``<node>.yaml`` files; default: the package's ``config/``
            (source tree, else the ament share directory). A node without a file gets its
            defaults. Each file must hold (at least) its own node.
        overrides: ``{node: {parameter: value}}`` applied over the files (Python types:
            integers are accepted for floats).

    Returns:
        ``{node: {parameter: value}}`` for all of :data:`NODES`, validated, periods checked.

    Raises:
        ParameterError: See :func:`load_yaml`, :func:`validate`, :func:`check_periods`; also
            when the two attitude filters' ``kalman.*`` parameters differ.
    """
    files: dict[str, dict[str, Any]] = {}
    for node in NODES:
        path = config_file(node, config_dir)
        if path is None:
            continue
        loaded = load_yaml(path)
        if node not in loaded:
            raise ParameterError(f"{node}: {path} has no '{node}' entry")
        files[node] = loaded[node]
    overrides = overrides or {}
    for node in overrides:
        _node(node)
    params = {
        node: validate(node, {**files.get(node, {}), **_flatten(overrides.get(node, {}))})
        for node in NODES
    }
    check_periods(params)
    return params


# ------------------------------------------------------------------------------ builders
def _subset(values: Mapping[str, Any], cls: type, prefix: str = "") -> dict[str, Any]:
    return {f.name: values[prefix + f.name] for f in dataclasses.fields(cls)}


def _build(node: str, cls: type, values: dict[str, Any]) -> Any:
    try:
        return cls(**values)
    except ValueError as exc:  # the dataclass's own checks
        raise ParameterError(f"{node}: {exc}") from exc


def settings_from_config(
    config_dir: Path | None = None, overrides: Mapping[str, Mapping[str, Any]] | None = None
) -> Settings:
    """The one-process loop's :class:`~hrp2_suspension.loop.Settings` from the node configs.

    Args:
        config_dir: See :func:`load_config`.
        overrides: See :func:`load_config`.

    Raises:
        ParameterError: See :func:`load_config`.
    """
    from .loop import Settings

    p = load_config(config_dir, overrides)
    return Settings(
        pattern=_build("pattern_generator", PatternConfig,
                       _subset(p["pattern_generator"], PatternConfig)),
        stabilizer=_build("stabilizer", StabilizerConfig,
                          _subset(p["stabilizer"], StabilizerConfig)),
        servo=_build("joint_servo", ServoConfig, _subset(p["joint_servo"], ServoConfig)),
        kalman=_build("stabilizer", KalmanConfig,
                      _subset(p["stabilizer"], KalmanConfig, "kalman.")),
        judge=_build("motion_suspension", JudgeConfig,
                     _subset(p["motion_suspension"], JudgeConfig, "judge.")),
        judge_kalman=_build("motion_suspension", KalmanConfig,
                            _subset(p["motion_suspension"], KalmanConfig, "kalman.")),
        suspension=_build("motion_suspension", SuspensionConfig,
                          _subset(p["motion_suspension"], SuspensionConfig, "suspension.")),
        physics_dt=p["mujoco_bridge"]["timestep"],
    )


def noise_from_config(
    config_dir: Path | None = None, overrides: Mapping[str, Mapping[str, Any]] | None = None
) -> SensorNoise:
    """The bridge's :class:`~hrp2_suspension.sim.hardware.SensorNoise` (``noise.*``)."""
    p = load_config(config_dir, overrides)
    return _build("mujoco_bridge", SensorNoise, _subset(p["mujoco_bridge"], SensorNoise, "noise."))


def gait_defaults_from_config(
    config_dir: Path | None = None, overrides: Mapping[str, Mapping[str, Any]] | None = None
) -> dict[str, Any]:
    """The gait parameters of ``pattern_generator`` (:data:`GAIT_FIELDS`).

    ``step_period`` and ``ds_ratio`` of 0 (automatic) come back as ``None``, as
    :class:`~hrp2_suspension.loop.RunSpec` takes them. ``foot_spacing`` has no RunSpec field.
    """
    p = load_config(config_dir, overrides)["pattern_generator"]
    out = {name: p[name] for name in GAIT_FIELDS}
    for name in ("step_period", "ds_ratio"):
        out[name] = out[name] or None
    return out
