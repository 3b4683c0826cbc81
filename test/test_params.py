"""Tests for hrp2_suspension.params: the parameter table, the shipped YAMLs and the loaders."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from hrp2_suspension import params as P
from hrp2_suspension.core.estimation import KalmanConfig
from hrp2_suspension.core.gait import GaitParameters
from hrp2_suspension.core.pattern import PatternConfig
from hrp2_suspension.core.servo import ServoConfig
from hrp2_suspension.core.stabilizer import StabilizerConfig
from hrp2_suspension.loop import RunSpec, Settings
from hrp2_suspension.params import ParameterError
from hrp2_suspension.sim.hardware import SensorNoise
from hrp2_suspension.wire.joints import joint_order

JOINT_NAMES = joint_order().names  # the default robot's (hrp2c's file)

CONFIG = Path(__file__).resolve().parent.parent / "config"


def _write(tmp_path: Path, node: str, values: dict[str, Any]) -> Path:
    """A one-node ROS 2 parameter file in tmp_path."""
    path = tmp_path / f"{node}.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": values}}))
    return path


def _shipped(node: str) -> dict[str, Any]:
    """The raw ros__parameters of a shipped file, flattened to dotted names."""
    data = yaml.safe_load((CONFIG / f"{node}.yaml").read_text())
    return P.flatten(data[node]["ros__parameters"])


# ------------------------------------------------------------------------------ the table
def test_table_covers_every_dataclass_field() -> None:
    names = {node: {p.name for p in specs} for node, specs in P.NODE_PARAMS.items()}
    assert set(P.NODE_PARAMS) == set(P.NODES)
    assert {f.name for f in dataclasses.fields(PatternConfig)} <= names["pattern_generator"]
    assert {f.name for f in dataclasses.fields(StabilizerConfig)} <= names["stabilizer"]
    assert {f.name for f in dataclasses.fields(ServoConfig)} <= names["joint_servo"]
    kalman = {f"kalman.{f.name}" for f in dataclasses.fields(KalmanConfig)}
    assert kalman <= names["stabilizer"] and kalman <= names["motion_suspension"]
    assert {f"noise.{f.name}" for f in dataclasses.fields(SensorNoise)} <= names["mujoco_bridge"]
    # speed_kmh is the parameter; walk_until follows from the duration, start_steps from the
    # speed (core.gait.fast_gait)
    gait = {f.name for f in dataclasses.fields(GaitParameters)} - {"speed", "walk_until",
                                                                   "start_steps"}
    assert gait <= names["pattern_generator"]
    assert set(P.GAIT_FIELDS) <= names["pattern_generator"]


def test_specs_are_self_consistent() -> None:
    for node, specs in P.NODE_PARAMS.items():
        assert len({p.name for p in specs}) == len(specs), node
        for p in specs:
            assert p.description, f"{node}.{p.name}"
            assert p.check(node, p.default, strict_types=True) == p.default
            if p.kind.endswith("_list"):
                assert p.length is not None and len(p.default) == p.length


def test_joint_names_read_only_and_fixed() -> None:
    spec = P.param_spec("joint_servo", "joint_names")
    assert spec.read_only and spec.default == JOINT_NAMES
    assert P.param_spec("mujoco_bridge", "timestep").read_only


# ------------------------------------------------------------------------------ shipped YAMLs
@pytest.mark.parametrize("node", P.NODES)
def test_shipped_yaml_lists_every_parameter_at_its_default(node: str) -> None:
    raw = _shipped(node)
    assert set(raw) == {p.name for p in P.NODE_PARAMS[node]}
    assert P.load_yaml(CONFIG / f"{node}.yaml") == {node: P.defaults(node)}


def test_shipped_yaml_is_found_through_the_package() -> None:
    for node in P.NODES:
        assert P.config_file(node) == CONFIG / f"{node}.yaml"


def test_shipped_yamls_give_the_dataclass_defaults() -> None:
    settings = P.settings_from_config()
    reference = Settings()
    assert settings.pattern == reference.pattern == PatternConfig()
    assert settings.stabilizer == reference.stabilizer == StabilizerConfig()
    assert settings.servo == reference.servo == ServoConfig.nominal()
    assert settings.kalman == reference.kalman == KalmanConfig()
    assert settings.physics_dt == reference.physics_dt
    assert settings == reference
    assert P.settings_from_config(CONFIG) == reference
    assert P.noise_from_config() == SensorNoise()


def test_gait_defaults_match_run_spec() -> None:
    gait = P.gait_defaults_from_config()
    spec = RunSpec()
    for name in P.GAIT_FIELDS:
        if name == "foot_spacing":
            assert gait[name] == GaitParameters(0.3, 0.8, 0.2).foot_spacing
        else:
            assert gait[name] == getattr(spec, name), name
    fields = {f.name for f in dataclasses.fields(RunSpec)}
    assert RunSpec(**{k: v for k, v in gait.items() if k in fields}) == spec


def test_missing_files_mean_defaults(tmp_path: Path) -> None:
    assert P.settings_from_config(tmp_path) == Settings()


# ------------------------------------------------------------------------------ overrides
def test_own_yaml_overrides_one_value(tmp_path: Path) -> None:
    values = _shipped("stabilizer")
    values["damping_gain"] = 75.0
    _write(tmp_path, "stabilizer", values)
    settings = P.settings_from_config(tmp_path)
    assert settings.stabilizer.damping_gain == 75.0
    assert settings.stabilizer == dataclasses.replace(StabilizerConfig(), damping_gain=75.0)
    assert settings.pattern == PatternConfig() and settings.servo == ServoConfig.nominal()


def test_partial_yaml_fills_defaults(tmp_path: Path) -> None:
    _write(tmp_path, "joint_servo", {"kp": [100.0] * 12})
    _write(tmp_path, "mujoco_bridge", {"noise": {"gyro": 0.0}})
    _write(tmp_path, "pattern_generator", {"speed_kmh": 2.8, "step_period": 0.45})
    assert P.settings_from_config(tmp_path).servo.kp == (100.0,) * 12
    assert P.noise_from_config(tmp_path) == dataclasses.replace(SensorNoise(), gyro=0.0)
    gait = P.gait_defaults_from_config(tmp_path)
    assert gait["speed_kmh"] == 2.8 and gait["step_period"] == 0.45 and gait["ds_ratio"] is None


def test_python_overrides() -> None:
    settings = P.settings_from_config(
        overrides={"pattern_generator": {"body_height": 0.68}, "stabilizer": {"k_zmp": 0}}
    )
    assert settings.pattern.body_height == 0.68
    assert settings.stabilizer.k_zmp == 0.0
    kalman = {"kalman": {"gyro_noise": 0.02}}
    settings = P.settings_from_config(
        overrides={"stabilizer": kalman, "motion_suspension": {"kalman.gyro_noise": 0.02}}
    )
    assert settings.kalman == KalmanConfig(gyro_noise=0.02)


def test_exponent_without_dot_reads_as_float(tmp_path: Path) -> None:
    path = tmp_path / "pattern_generator.yaml"
    path.write_text("pattern_generator:\n  ros__parameters:\n    r: 1e-7\n")
    assert P.load_yaml(path)["pattern_generator"]["r"] == 1e-7


def test_namespaced_node_key(tmp_path: Path) -> None:
    path = tmp_path / "x.yaml"
    path.write_text("/robot/stabilizer:\n  ros__parameters:\n    damping_time: 0.5\n")
    assert P.load_yaml(path)["stabilizer"]["damping_time"] == 0.5


# ------------------------------------------------------------------------------ bad values
BAD_VALUES = [
    ("stabilizer", {"damping_gian": 40.0}, "stabilizer.damping_gian", "did you mean"),
    ("joint_servo", {"kp": [5000.0] * 11}, "joint_servo.kp", "expected 12 values, got 11"),
    ("joint_servo", {"kd": [1.0] * 11 + [-1.0]}, "joint_servo.kd[11]", "below the minimum"),
    ("stabilizer", {"damping_gain": 0.0}, "stabilizer.damping_gain", "below the minimum 1.0"),
    ("pattern_generator", {"body_height": 1.6}, "pattern_generator.body_height", "maximum"),
    ("pattern_generator", {"speed_kmh": 0.0}, "pattern_generator.speed_kmh", "not above"),
    ("pattern_generator", {"step_period": 0.1}, "pattern_generator.step_period", "automatic"),
    ("pattern_generator", {"ds_ratio": 0.7}, "pattern_generator.ds_ratio", "maximum"),
    ("pattern_generator", {"preview_time": 0.002}, "pattern_generator.preview_time", "shorter"),
    ("stabilizer", {"k_cog": math.nan}, "stabilizer.k_cog", "not a finite number"),
    ("joint_servo", {"kp": [5000.0] * 11 + [math.inf]}, "joint_servo.kp[11]", "finite"),
    ("mujoco_bridge", {"realtime": 1}, "mujoco_bridge.realtime", "true or false"),
    ("mujoco_bridge", {"seed": True}, "mujoco_bridge.seed", "integer"),
    ("mujoco_bridge", {"seed": 1.5}, "mujoco_bridge.seed", "integer"),
    ("stabilizer", {"damping_time": True}, "stabilizer.damping_time", "expected a float"),
    ("stabilizer", {"damping_time": "0.5"}, "stabilizer.damping_time", "expected a float"),
    ("stabilizer", {"damping_gain": 50}, "stabilizer.damping_gain", "ROS 2 refuses"),
    ("joint_servo", {"kp": 5000.0}, "joint_servo.kp", "expected a list"),
    ("mujoco_bridge", {"timestep": 0.002}, "mujoco_bridge.timestep", "model's timestep"),
    ("mujoco_bridge", {"clock_period": 0.0025}, "mujoco_bridge.clock_period",
     "whole number of timesteps"),
    ("mujoco_bridge", {"clock_period": 0.0005}, "mujoco_bridge.clock_period",
     "below the minimum"),
    ("motion_suspension", {"kalman": {"gyro_noise": -1.0}},
     "motion_suspension.kalman.gyro_noise", "below the minimum"),
]


def test_a_joint_order_other_than_the_robots_names_the_parameter(tmp_path: Path) -> None:
    """The servo's joint order is the robot file's: any other is refused once the robot is
    known (hrp2c by default, JVRC-1's names for hrp2c too)."""
    from hrp2_suspension.robots.description import load_description

    for names in (list(reversed(JOINT_NAMES)), list(load_description("jvrc1").joint_names)):
        _write(tmp_path, "joint_servo", {"joint_names": names})
        with pytest.raises(ParameterError, match=r"^joint_servo.joint_names: must be the "
                                                 r"robot's joint order \['RLEG_HIP_Y'"):
            P.settings_from_config(tmp_path)
    assert P.settings_from_config(tmp_path, robot="jvrc1").servo.kp[0] == 5000.0


@pytest.mark.parametrize(("node", "values", "where", "what"), BAD_VALUES)
def test_bad_yaml_value_names_node_and_parameter(
    tmp_path: Path, node: str, values: dict[str, Any], where: str, what: str
) -> None:
    path = _write(tmp_path, node, values)
    with pytest.raises(ParameterError) as info:
        P.load_yaml(path)
    message = str(info.value)
    assert message.startswith(f"{where}:"), message
    assert what in message
    with pytest.raises(ParameterError, match="^" + re.escape(where)):
        P.settings_from_config(tmp_path)


def test_python_int_for_float_is_accepted_but_bool_is_not() -> None:
    assert P.validate("stabilizer", {"damping_gain": 40})["damping_gain"] == 40.0
    with pytest.raises(ParameterError, match="^stabilizer.damping_gain:"):
        P.validate("stabilizer", {"damping_gain": True})


def test_validator_messages_match_the_brief() -> None:
    with pytest.raises(ParameterError) as info:
        P.validate("joint_servo", {"kp": [1.0] * 11})
    assert str(info.value) == "joint_servo.kp: expected 12 values, got 11"
    with pytest.raises(ParameterError) as info:
        P.validate("stabilizer", {"damping_gain": 0.0})
    assert str(info.value) == "stabilizer.damping_gain: 0.0 is below the minimum 1.0"


@pytest.mark.parametrize(
    ("overrides", "where"),
    [
        ({"joint_servo": {"dt": 0.0015}}, "joint_servo.dt"),
        ({"joint_servo": {"dt": 0.002}}, "joint_servo.dt"),  # != the physics step
        ({"joint_servo": {"command_period": 0.01}}, "joint_servo.command_period"),
        ({"stabilizer": {"dt": 0.01}}, "stabilizer.dt"),
        ({"motion_suspension": {"dt": 0.004}}, "motion_suspension.dt"),
        ({"pattern_generator": {"dt": 0.004}}, "joint_servo.command_period"),
    ],
)
def test_periods_that_do_not_divide(overrides: dict[str, dict[str, Any]], where: str) -> None:
    with pytest.raises(ParameterError, match=f"^{where}:"):
        P.settings_from_config(overrides=overrides)


def test_periods_that_divide() -> None:
    assert P.check_periods({"joint_servo": {"dt": 0.001, "command_period": 0.004},
                            "pattern_generator": {"dt": 0.004}, "stabilizer": {"dt": 0.004},
                            "motion_suspension": {"dt": 0.004}}) == 4
    assert P.check_periods({}) == 5


def test_the_servo_steps_on_every_physics_step() -> None:
    # the node steps on every joint_states sample and the one-process loop every physics
    # step: a servo period of several physics steps is refused by both
    with pytest.raises(ParameterError, match="^joint_servo.dt: .*mujoco_bridge.timestep"):
        P.check_periods({"joint_servo": {"dt": 0.005}})
    with pytest.raises(ParameterError, match="^joint_servo.dt"):
        P.settings_from_config(overrides={"joint_servo": {"dt": 0.002}})


def test_period_mismatch_in_yaml(tmp_path: Path) -> None:
    _write(tmp_path, "stabilizer", {"dt": 0.01})
    with pytest.raises(ParameterError, match="^stabilizer.dt: .*pattern_generator.dt"):
        P.settings_from_config(tmp_path)


def test_judge_and_suspension_parameters_reach_settings() -> None:
    s = P.settings_from_config(
        overrides={
            "motion_suspension": {
                "judge.posture_threshold": 0.05,
                "suspension.t_e": 0.4,
                "kalman.accel_angle_noise": 0.2,
            }
        }
    )
    assert s.judge.posture_threshold == 0.05
    assert s.suspension.t_e == 0.4
    assert s.judge_kalman.accel_angle_noise == 0.2
    assert s.kalman.accel_angle_noise != 0.2  # the stabilizer's filter is its own


def test_bad_judge_value_names_the_parameter() -> None:
    with pytest.raises(ParameterError, match="^motion_suspension.judge.posture_count_max:"):
        P.settings_from_config(overrides={"motion_suspension": {"judge.posture_count_max": 0}})


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("stabilizer:\n  damping_gain: 40.0\n",
         "stabilizer: no 'ros__parameters' mapping under 'stabilizer' ({path})"),
        ("stabilizer:\n  ros__parameters: 3\n",
         "stabilizer: 'ros__parameters' must be a mapping ({path})"),
        ("stabilizer:\n  ros__parameters: {}\n  extra: 1\n",
         "stabilizer: unexpected key 'extra' next to 'ros__parameters' ({path})"),
        ("stablizer:\n  ros__parameters: {}\n", "stablizer: unknown node; the nodes are "),
        # no node to name: the file is named
        ("- 1\n", "{path}: expected 'node_name: {{ros__parameters: ...}}' entries"),
        ("stabilizer: [\n", "{path}: not valid YAML: "),
    ],
)
def test_bad_file_structure(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "stabilizer.yaml"
    path.write_text(text)
    with pytest.raises(ParameterError, match="^" + re.escape(message.format(path=path))):
        P.load_yaml(path)


def test_file_without_its_node(tmp_path: Path) -> None:
    _write(tmp_path, "stabilizer", {})
    (tmp_path / "stabilizer.yaml").rename(tmp_path / "joint_servo.yaml")
    with pytest.raises(ParameterError, match="^joint_servo: .*no 'joint_servo' entry"):
        P.settings_from_config(tmp_path)


def test_unknown_override_node() -> None:
    with pytest.raises(ParameterError, match="^servo: unknown node"):
        P.settings_from_config(overrides={"servo": {"kp": [1.0] * 12}})
