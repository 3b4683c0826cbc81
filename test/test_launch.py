"""launch/hrp2_suspension.launch.py: valid Python, and what it describes.

``launch``/``launch_ros`` are not installable from PyPI, so the file is run against recording
stand-ins of the few classes it uses (installed in sys.modules for this test only): that checks
every Node's package, executable, parameter files and overrides, and the launch arguments.
"""

from __future__ import annotations

import ast
import importlib.util
import re
import sys
import types
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
LAUNCH = REPO / "launch" / "hrp2_suspension.launch.py"
NODES = ("mujoco_bridge", "pattern_generator", "motion_suspension", "stabilizer", "joint_servo")


class Recorded:
    """A stand-in that keeps its constructor's arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args = args
        self.kwargs = kwargs


def _stand_ins(share: Path) -> dict[str, types.ModuleType]:
    def module(name: str, *classes: str, **attrs) -> types.ModuleType:
        m = types.ModuleType(name)
        for cls in classes:
            setattr(m, cls, type(cls, (Recorded,), {}))
        m.__dict__.update(attrs)
        return m

    def share_dir(package: str) -> str:
        assert package == "hrp2_suspension"
        return str(share)

    return {
        "launch": module("launch", "LaunchDescription"),
        "launch.actions": module("launch.actions", "DeclareLaunchArgument", "EmitEvent",
                                 "OpaqueFunction", "RegisterEventHandler"),
        "launch.event_handlers": module("launch.event_handlers", "OnProcessExit"),
        "launch.events": module("launch.events", "Shutdown"),
        "launch_ros": module("launch_ros"),
        "launch_ros.actions": module("launch_ros.actions", "Node"),
        "ament_index_python": module("ament_index_python"),
        "ament_index_python.packages": module("ament_index_python.packages",
                                              get_package_share_directory=share_dir),
    }


@pytest.fixture
def description(monkeypatch):
    """generate_launch_description() of the file, against the stand-ins; share = the repo."""
    for name, mod in _stand_ins(REPO).items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("hrp2_suspension_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def _all(description, **arguments: str) -> list[Recorded]:
    return _of(description, "", **arguments)


def _of(description, cls: str, **arguments: str) -> list[Recorded]:
    """The entities of type ``cls`` (every one for ""), those the OpaqueFunction makes
    included (run once with the arguments' defaults, overridden by ``arguments``, as launch's
    context would give them)."""
    (entities,) = description.args
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities
                if type(e).__name__ == "DeclareLaunchArgument"}
    context = types.SimpleNamespace(launch_configurations={**declared, **arguments})
    made = [m for e in entities if type(e).__name__ == "OpaqueFunction"
            for m in e.kwargs["function"](context)]
    return [e for e in [*entities, *made] if not cls or type(e).__name__ == cls]


def test_launch_file_is_valid_python_with_the_entry_point() -> None:
    tree = ast.parse(LAUNCH.read_text(), filename=str(LAUNCH))
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in functions
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert {"launch", "launch_ros.actions", "ament_index_python.packages"} <= imported
    text = LAUNCH.read_text()
    for name in NODES:
        assert f"'{name}'" in text
    assert "'.yaml'" in text and "'config'" in text


def test_arguments_are_bringups_options_one_to_one(description) -> None:
    from hrp2_suspension.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    bringup = sub.choices["bringup"]
    options = {a.dest for a in bringup._actions if a.dest != "help"}
    launch_only_not = {"config", "processes", "keep_logs", "json"}  # bringup's (docstring)
    args = {a.args[0] for a in _of(description, "DeclareLaunchArgument")}
    assert args == options - launch_only_not
    defaults = {a.dest: a.default for a in bringup._actions}
    for a in _of(description, "DeclareLaunchArgument"):
        name, default = a.args[0], a.kwargs["default_value"]
        expected = defaults[name]
        assert default == ("" if expected is None else str(expected)), name


def test_run_spec_and_params_file_from_the_arguments(description) -> None:
    from hrp2_suspension.params import robot_values
    from hrp2_suspension.spec import run_spec_from_json

    for node in _of(description, "Node", scenario="impact", duration="6.5", seed="3",
                    params_file="/tmp/p.yaml", mode="realtime", robot="jvrc1"):
        yaml_path, from_robot, params_file, overrides = node.kwargs["parameters"]
        assert params_file == "/tmp/p.yaml"
        # the robot file's values between the node's YAML and the user's parameter file
        expected = robot_values("jvrc1").get(node.kwargs["name"], {})
        assert from_robot == {k: list(v) if isinstance(v, tuple) else v
                              for k, v in expected.items()}
        spec = run_spec_from_json(overrides["run_spec"])
        assert (spec.scenario, spec.speed_kmh, spec.duration, spec.seed, spec.robot) == (
            "impact", 2.8, 6.5, 3, "jvrc1")
        assert overrides["mode"] == "realtime" and overrides["robot"] == "jvrc1"
    (walk,) = {run_spec_from_json(n.kwargs["parameters"][-1]["run_spec"]).speed_kmh
               for n in _of(description, "Node", speed_kmh="2.0")}
    assert walk == 2.0


def test_five_nodes_with_their_yaml_and_sim_time(description) -> None:
    nodes = _of(description, "Node")
    assert [n.kwargs["executable"] for n in nodes] == list(NODES)
    setup = (REPO / "setup.py").read_text()
    for node in nodes:
        name = node.kwargs["executable"]
        assert node.kwargs["package"] == "hrp2_suspension"
        assert node.kwargs["name"] == name
        # a console script of the package (what `ros2 run hrp2_suspension <name>` finds)
        assert re.search(rf"'{name} = hrp2_suspension\.nodes\.{name}:main'", setup), name
        yaml_path, from_robot, overrides = node.kwargs["parameters"]  # no params_file given
        assert overrides["robot"] == "hrp2c"  # the default robot, whose file sets the servo's
        assert set(from_robot) == ({"joint_names", "kp", "kd", "torque_limit"}
                                   if name == "joint_servo" else set())
        assert Path(yaml_path) == REPO / "config" / f"{name}.yaml"
        assert Path(yaml_path).is_file()
        assert "use_sim_time" not in overrides  # no node reads its ROS clock
        assert overrides["mode"] == "lockstep"
        assert isinstance(overrides["run_spec"], str)  # a JSON string, not a map


def test_launch_arguments(description) -> None:
    args = {a.args[0]: a.kwargs for a in _of(description, "DeclareLaunchArgument")}
    assert set(args) == {"mode", "scenario", "speed_kmh", "duration", "seed", "robot",
                         "params_file"}
    assert args["mode"]["default_value"] == "lockstep"
    assert set(args["mode"]["choices"]) == {"lockstep", "realtime"}


def test_launch_ends_with_the_bridge(description) -> None:
    everything = _all(description)
    (handler,) = [e for e in everything if type(e).__name__ == "RegisterEventHandler"]
    (on_exit,) = handler.args
    bridge = next(n for n in everything if type(n).__name__ == "Node"
                  and n.kwargs["executable"] == "mujoco_bridge")
    assert on_exit.kwargs["target_action"] is bridge
    (emit,) = on_exit.kwargs["on_exit"]
    assert type(emit.kwargs["event"]).__name__ == "Shutdown"
