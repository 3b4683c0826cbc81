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
                                 "RegisterEventHandler"),
        "launch.event_handlers": module("launch.event_handlers", "OnProcessExit"),
        "launch.events": module("launch.events", "Shutdown"),
        "launch.substitutions": module("launch.substitutions", "LaunchConfiguration"),
        "launch_ros": module("launch_ros"),
        "launch_ros.actions": module("launch_ros.actions", "Node"),
        "launch_ros.parameter_descriptions": module("launch_ros.parameter_descriptions",
                                                    "ParameterValue"),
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


def _of(description, cls: str) -> list[Recorded]:
    (entities,) = description.args
    return [e for e in entities if type(e).__name__ == cls]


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
        yaml_path, overrides = node.kwargs["parameters"]
        assert Path(yaml_path) == REPO / "config" / f"{name}.yaml"
        assert Path(yaml_path).is_file()
        assert "use_sim_time" not in overrides  # no node reads its ROS clock
        for key in ("mode", "run_spec"):
            value = overrides[key]
            assert type(value).__name__ == "ParameterValue"
            (config,) = value.args
            assert type(config).__name__ == "LaunchConfiguration"
            assert config.args == (key,)
            assert value.kwargs == {"value_type": str}  # '{}' must stay a string


def test_launch_arguments(description) -> None:
    args = {a.args[0]: a.kwargs for a in _of(description, "DeclareLaunchArgument")}
    assert set(args) == {"mode", "run_spec"}
    assert args["mode"]["default_value"] == "lockstep"
    assert set(args["mode"]["choices"]) == {"lockstep", "realtime"}
    assert args["run_spec"]["default_value"] == "{}"


def test_launch_ends_with_the_bridge(description) -> None:
    (handler,) = _of(description, "RegisterEventHandler")
    (on_exit,) = handler.args
    bridge = next(n for n in _of(description, "Node")
                  if n.kwargs["executable"] == "mujoco_bridge")
    assert on_exit.kwargs["target_action"] is bridge
    (emit,) = on_exit.kwargs["on_exit"]
    assert type(emit.kwargs["event"]).__name__ == "Shutdown"
