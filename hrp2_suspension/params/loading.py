"""Loading and checking parameters: lookups in the table, validation of values and of the
periods between nodes, ROS 2 YAML files, and the core settings built from them (ROS-free)."""

from __future__ import annotations

import dataclasses
import difflib
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ..core.bounds import bounds_of
from ..core.errors import ParameterError
from ..core.estimation import KalmanConfig
from ..core.gait import GaitParameters
from ..core.judge import JudgeConfig
from ..core.pattern import PatternConfig
from ..core.robot import DEFAULT_ROBOT, model_path
from ..core.servo import ServoConfig
from ..core.stabilizer import StabilizerConfig
from ..core.suspension import SuspensionConfig
from ..sim.hardware import SensorNoise
from ..spec import Settings
from .declaration import ParamSpec
from .table import GAIT_FIELDS, NODE_PARAMS, NODES

if TYPE_CHECKING:
    from ..robots.description import RobotDescription

_PERIOD_TOLERANCE = 1e-9
_BY_NAME: dict[str, dict[str, ParamSpec]] = {
    node: {p.name: p for p in specs} for node, specs in NODE_PARAMS.items()
}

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


def flatten(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings to dotted names, as rcl's YAML parser does."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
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
    given = flatten(values or {})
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
        if _multiple(v["clock_period"], v["timestep"]) is None:
            raise ParameterError(
                f"mujoco_bridge.clock_period: {v['clock_period']} s is not a whole number of "
                f"timesteps ({v['timestep']} s)")
    elif node == "pattern_generator":
        if v["preview_time"] < v["dt"]:
            raise ParameterError(
                f"pattern_generator.preview_time: {v['preview_time']} s is shorter than "
                f"pattern_generator.dt {v['dt']} s"
            )
        for name in ("step_period", "ds_ratio"):  # 0: automatic from the speed
            if v[name] != 0.0:
                try:
                    bounds_of(GaitParameters, name).check(f"pattern_generator.{name}", v[name])
                except ParameterError as err:
                    raise ParameterError(f"{err} (0: automatic from the speed)") from None


def model_timestep() -> float:
    """The physics timestep of the shipped MJCF model (``<option timestep>``), s."""
    option = ET.parse(model_path()).getroot().find("option")
    text = option.get("timestep") if option is not None else None
    return float(text) if text is not None else 0.002  # MuJoCo's default


def _multiple(period: float, base: float) -> int | None:
    """``period / base`` when it is a whole number >= 1, else None."""
    ratio = period / base
    whole = round(ratio)
    return whole if whole >= 1 and abs(ratio - whole) <= _PERIOD_TOLERANCE * max(ratio, 1) else None


def check_periods(params: Mapping[str, Mapping[str, Any]]) -> int:
    """Check that the periods of the graph fit together (docs/contracts.md, "Timing"); return
    the physics steps per control period.

    ``joint_servo.dt`` equals ``mujoco_bridge.timestep`` (the servo steps on every joint-state
    sample, i.e. every physics step); ``pattern_generator.dt`` is a whole multiple of it and
    equals ``joint_servo.command_period``, ``stabilizer.dt`` and ``motion_suspension.dt``. Nodes
    or parameters missing from ``params`` count at their defaults.

    Raises:
        ParameterError: Naming the two parameters that do not fit.
    """

    def get(node: str, name: str) -> float:
        return float(params.get(node, {}).get(name, _specs(node)[name].default))

    physics = get("mujoco_bridge", "timestep")
    pattern = get("pattern_generator", "dt")
    if abs(get("joint_servo", "dt") - physics) > _PERIOD_TOLERANCE:
        raise ParameterError(f"joint_servo.dt: {get('joint_servo', 'dt')} s differs from "
                             f"mujoco_bridge.timestep {physics} s (the servo steps on every "
                             "physics step)")
    substeps = _multiple(pattern, physics)
    if substeps is None:
        raise ParameterError(f"pattern_generator.dt: {pattern} s is not a whole multiple of "
                             f"mujoco_bridge.timestep {physics} s")
    for node, name in (("joint_servo", "command_period"), ("stabilizer", "dt"),
                       ("motion_suspension", "dt")):
        if abs(get(node, name) - pattern) > _PERIOD_TOLERANCE:
            raise ParameterError(
                f"{node}.{name}: {get(node, name)} s differs from pattern_generator.dt {pattern} s"
            )
    return substeps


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
    return {node: validate(node, params, strict_types=True)
            for node, params in _sections(path).items()}


def _sections(path: str | Path) -> dict[str, Mapping[str, Any]]:
    """The ``ros__parameters`` of each node in a ROS 2 parameter file, as written (nested,
    not validated; :func:`load_yaml` says what it refuses)."""
    path = Path(path)
    try:
        data = yaml.load(path.read_text(), Loader=_Loader)  # noqa: S506 - a SafeLoader
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, Mapping) or not data:
        raise ParameterError(f"{path}: expected 'node_name: {{ros__parameters: ...}}' entries")
    out: dict[str, Mapping[str, Any]] = {}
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
        out[node] = params
    return out


def config_file(node: str, config_dir: Path | None = None) -> Path | None:
    """``config/<node>.yaml`` in ``config_dir``, or the package's (source tree or share)."""
    _node(node)
    if config_dir is not None:
        path = Path(config_dir) / f"{node}.yaml"
        return path if path.is_file() else None
    from ..ros_env import find_share_file

    return find_share_file(f"config/{node}.yaml")


def robot_values(robot: RobotDescription | str | Path | None = None
                 ) -> dict[str, dict[str, Any]]:
    """What a robot file sets of the nodes' parameters: the joint servo's ``joint_names``,
    ``kp``, ``kd`` and ``torque_limit`` (its ``servo`` block, for both legs) and its
    ``parameters`` block (e.g. the pattern generator's ``body_height``); checked as any
    parameter, each error naming the robot file. Lists are lists, as a node declares them and
    a parameter file writes them."""
    from ..robots.description import RobotDescription, load_description

    desc = robot if isinstance(robot, RobotDescription) else load_description(
        robot or DEFAULT_ROBOT)
    servo = ServoConfig.of_robot(desc)
    out: dict[str, dict[str, Any]] = {"joint_servo": {
        "joint_names": list(desc.joint_names), "kp": list(servo.kp), "kd": list(servo.kd),
        "torque_limit": list(servo.torque_limit)}}
    for node, values in desc.parameters.items():
        if node not in NODES:
            raise ParameterError(f"{desc.source}: parameters.{node}: not a node "
                                 f"({', '.join(NODES)})")
        out.setdefault(node, {}).update(flatten(values))
    checked: dict[str, dict[str, Any]] = {}
    for node, values in out.items():
        try:
            valid = validate(node, values)
        except ParameterError as exc:
            raise ParameterError(f"{desc.source}: parameters: {exc}") from None
        checked[node] = {name: list(valid[name]) if isinstance(valid[name], tuple)
                         else valid[name] for name in values}
    return checked


def load_config(
    config_dir: Path | None = None, overrides: Mapping[str, Mapping[str, Any]] | None = None,
    params_file: Path | None = None, robot: RobotDescription | str | Path | None = None,
) -> dict[str, dict[str, Any]]:
    """Every node's parameters: ``config/<node>.yaml`` where present and what the robot file
    sets (:func:`robot_values`: over the package's files, under a ``config_dir``'s), then
    ``params_file``, then ``overrides``.

    Args:
        config_dir: Folder holding ``<node>.yaml`` files; default: the package's ``config/``
            (source tree, else the ament share directory). A node without a file gets its
            defaults. Each file must hold (at least) its own node.
        overrides: ``{node: {parameter: value}}`` applied over the files (Python types:
            integers are accepted for floats).
        params_file: A ROS 2 parameter file of any nodes, over their ``<node>.yaml`` (what
            ``bringup --params-file`` gives every node); only the values it names count.
        robot: The robot (a description, a shipped robot's name or a file's path; default
            hrp2c): its joints, servo gains and ``parameters`` over the files.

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
    given: dict[str, Mapping[str, Any]] = {}
    if params_file is not None:
        given = _sections(params_file)
        for node, values in given.items():  # checked as ROS 2 checks it: each error named
            validate(node, values, strict_types=True)
    overrides = overrides or {}
    for node in overrides:
        _node(node)
    from_robot = robot_values(robot)
    # the robot's values over the package's own files (made for hrp2c), under a folder of
    # the user's (whose values are for the robot they run)
    package = config_file("mujoco_bridge")
    own = config_dir is None or (package is not None
                                 and Path(config_dir).resolve() == package.parent.resolve())
    below, above = ({}, from_robot) if own else (from_robot, {})
    params = {
        node: validate(node, {**below.get(node, {}), **files.get(node, {}),
                              **above.get(node, {}), **flatten(given.get(node, {})),
                              **flatten(overrides.get(node, {}))})
        for node in NODES
    }
    names = params["joint_servo"]["joint_names"]
    if tuple(names) != tuple(from_robot["joint_servo"]["joint_names"]):
        raise ParameterError("joint_servo.joint_names: must be the robot's joint order "
                             f"{list(from_robot['joint_servo']['joint_names'])}")
    check_periods(params)
    return params


# ------------------------------------------------------------------------------ builders
# the Settings fields each node's parameters make: (field, core dataclass, name prefix)
_SECTIONS: dict[str, tuple[tuple[str, type, str], ...]] = {
    "pattern_generator": (("pattern", PatternConfig, ""),),
    "stabilizer": (("stabilizer", StabilizerConfig, ""), ("kalman", KalmanConfig, "kalman.")),
    "joint_servo": (("servo", ServoConfig, ""),),
    "motion_suspension": (("judge", JudgeConfig, "judge."),
                          ("judge_kalman", KalmanConfig, "kalman."),
                          ("suspension", SuspensionConfig, "suspension.")),
}


def _subset(values: Mapping[str, Any], cls: type, prefix: str = "") -> dict[str, Any]:
    return {f.name: values[prefix + f.name] for f in dataclasses.fields(cls)}


def _build(node: str, cls: type, values: dict[str, Any]) -> Any:
    try:
        return cls(**values)
    except ValueError as exc:  # the dataclass's own checks
        raise ParameterError(f"{node}: {exc}") from exc


def settings_from_config(
    config_dir: Path | None = None, overrides: Mapping[str, Mapping[str, Any]] | None = None,
    params_file: Path | None = None, robot: RobotDescription | str | Path | None = None,
) -> Settings:
    """The one-process loop's :class:`~hrp2_suspension.spec.Settings` from the node configs.

    Args:
        config_dir: See :func:`load_config`.
        overrides: See :func:`load_config`.
        params_file: See :func:`load_config`.
        robot: See :func:`load_config`.

    Raises:
        ParameterError: See :func:`load_config`.
    """
    p = load_config(config_dir, overrides, params_file, robot)
    return Settings(**{field: _build(node, cls, _subset(p[node], cls, prefix))
                       for node, sections in _SECTIONS.items()
                       for field, cls, prefix in sections},
                    physics_dt=p["mujoco_bridge"]["timestep"])


def robot_settings(robot: RobotDescription | str | Path | None = None) -> Settings:
    """The code's default :class:`~hrp2_suspension.spec.Settings` with what the robot file sets
    (:func:`robot_values`): what a run of that robot uses when no configuration is given."""
    settings = Settings()
    for node, values in robot_values(robot).items():
        settings = with_node_values(settings, node, values)
    return settings


def with_node_values(settings: Settings, node: str, values: Mapping[str, Any]) -> Settings:
    """``settings`` with the sections ``node``'s parameters make rebuilt from ``values`` (all
    of that node's): a change on a running node, checked as at start-up (each value's range,
    the node's own rules, the core dataclasses'), without reading a file.

    Raises:
        ParameterError: As :func:`validate` and the core's checks, naming the parameter.
    """
    checked = validate(node, values)
    return dataclasses.replace(settings, **{
        field: _build(node, cls, _subset(checked, cls, prefix))
        for field, cls, prefix in _SECTIONS.get(node, ())})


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
