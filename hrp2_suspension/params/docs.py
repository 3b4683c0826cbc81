"""docs/parameters.md and the comments of ``config/<node>.yaml``, made from the parameter table
(:mod:`.table`) alone: ``make docs`` (``hrp2-suspension docs``) writes them,
``hrp2-suspension docs --check`` names the files that differ (test/test_parameter_docs.py).

A YAML file keeps the values it sets: only its comments are made again (a header, then above
each parameter ``# <description>; <range>; <live|read-only>``). A parameter of the table the
file does not set is written at its default; one the table does not know is an error, not
dropped.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from ..core.errors import ParameterError
from .declaration import Kind, ParamSpec
from .loading import _sections, flatten
from .table import NODE_PARAMS, NODES, WIRING_PARAMS

SOURCE_ROOT = Path(__file__).resolve().parents[2]
"""The source tree this package is in (``config/`` and ``docs/`` beside it)."""

DOC_PATH = Path("docs") / "parameters.md"
"""Where the parameter reference goes, relative to the tree's root."""

SUMMARIES: dict[str, str] = {
    "mujoco_bridge": "MuJoCo bridge: physics, sensors (noise) and motors; publishes /clock.",
    "pattern_generator": "Pattern Generator: two-stage ZMP preview control (PatternConfig) and "
                         "the walk (gait).",
    "motion_suspension": "Motion Suspension System: Judge of Suspension (eqs 1-9) and "
                         "Suspension Motion Generator (eqs 10-13).",
    "stabilizer": "Stabilizer: ZMP feedback (StabilizerConfig) and its attitude Kalman filter.",
    "joint_servo": "Joint Servo: 1 kHz PD torque law (joints, gains, limits: the robot file).",
}
"""What each node is, one sentence: the first line of its YAML and of its section."""

_ROS_TYPES: dict[Kind, str] = {
    "float": "double", "int": "integer", "bool": "bool", "str": "string",
    "float_list": "double array", "str_list": "string array",
}  # as ``ros2 param describe`` names them

_WIDTH = 100


def config_path(node: str) -> Path:
    """``config/<node>.yaml``, relative to the tree's root."""
    return Path("config") / f"{node}.yaml"


# ------------------------------------------------------------------------------ pieces
def yaml_value(value: Any) -> str:
    """``value`` as PyYAML writes it in flow style (``1.0e-05``, ``false``, ``''``, ``[a, b]``):
    read back by ``yaml.safe_load`` (and rcl) as the same value."""
    if isinstance(value, tuple):
        value = list(value)
    text = yaml.safe_dump([value], default_flow_style=True, width=10**9, sort_keys=False)
    return text.strip()[1:-1]


def live_text(spec: ParamSpec) -> str:
    """``live`` (a set on the running node counts from its next tick) or ``read-only``."""
    return "read-only" if spec.read_only else "live"


def range_text(spec: ParamSpec) -> str:
    """The range; for a list, per element (``each >= 0.0``); ``-`` when there is none."""
    text = spec.range_text()
    if spec.kind.endswith("_list") and text != "-":
        return f"each {text}"
    return text


def default_text(spec: ParamSpec) -> str:
    """The default as the reference gives it: a list by its length, counted from the default
    (``12 values``, or ``12 x 0.0`` when they are all one value), else its YAML."""
    default = spec.default
    if isinstance(default, tuple):
        if len(set(default)) == 1:
            return f"{len(default)} x `{yaml_value(default[0])}`"
        return f"{len(default)} values"
    return f"`{yaml_value(default)}`"


def comment(spec: ParamSpec) -> str:
    """The comment above a parameter in its YAML: description; range; live or read-only (a
    list's length with its range)."""
    parts = [spec.description]
    extent = range_text(spec)
    if isinstance(spec.default, tuple):
        count = f"{len(spec.default)} values"
        parts.append(count if extent == "-" else f"{count}, {extent}")
    elif extent != "-":
        parts.append(extent)
    parts.append(live_text(spec))
    return "; ".join(parts)


def _markdown(text: str) -> str:
    """``text`` in a Markdown table cell."""
    return text.replace("|", "\\|").replace("<", "&lt;").replace(">", "&gt;")


def _comment_lines(text: str, indent: str = "") -> list[str]:
    """``text`` as YAML comment lines of at most 100 characters, never broken inside a
    backquoted span."""
    kept = re.sub(r"`[^`]*`", lambda m: m.group().replace(" ", "\0"), text)
    return [f"{indent}# {line}".replace("\0", " ") for line in
            textwrap.wrap(kept, _WIDTH - len(indent) - 2, break_on_hyphens=False)]


# ------------------------------------------------------------------------------ the YAML files
def yaml_header(node: str) -> list[str]:
    """The comment lines a node's YAML starts with."""
    return _comment_lines(
        f"{SUMMARIES[node]} Every parameter at its code default (test/test_parameter_docs.py); "
        "hrp2_suspension.params checks names, types and ranges. The comments are made from "
        "hrp2_suspension/params/table.py by `make docs`: change a value here, a description "
        "there. docs/parameters.md says what each one does and how to set it on a running node.")


def file_values(node: str, path: Path) -> dict[str, Any]:
    """The values ``path`` sets for ``node``, by dotted name, as written (not validated).

    Raises:
        ParameterError: Unparsable YAML, another node's section, or a name the table does not
            know (writing the file again would lose it).
    """
    sections = _sections(path)
    if set(sections) != {node}:
        raise ParameterError(f"{path}: expected the one section '{node}', found "
                             f"{', '.join(sections) or 'none'}")
    values = flatten(sections[node])
    known = {spec.name for spec in NODE_PARAMS[node]}
    for name in values:
        if name not in known:
            raise ParameterError(f"{path}: {node}.{name} is not in the parameter table "
                                 "(hrp2_suspension/params/table.py)")
    return values


def yaml_text(node: str, values: Mapping[str, Any] | None = None) -> str:
    """``config/<node>.yaml``: ``values`` (dotted names; the default where one is missing) in
    the table's order, groups nested, each with its comment from the table."""
    values = values or {}
    tree: dict[str, Any] = {}  # group -> subtree, or name -> spec; in first-seen order
    for spec in NODE_PARAMS[node]:
        *groups, leaf = spec.name.split(".")
        where = tree
        for group in groups:
            where = where.setdefault(group, {})
        where[leaf] = spec

    lines = [*yaml_header(node), f"{node}:", "  ros__parameters:"]

    def write(subtree: dict[str, Any], depth: int) -> None:
        indent = "  " * depth
        for key, item in subtree.items():
            if isinstance(item, dict):
                lines.append(f"{indent}{key}:")
                write(item, depth + 1)
                continue
            value = values.get(item.name, item.default)
            lines.extend(_comment_lines(comment(item), indent))
            lines.append(f"{indent}{key}: {yaml_value(value)}")

    write(tree, 2)
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ the reference
def _intro() -> list[str]:
    return [
        "# Parameters",
        "",
        "Every parameter of every node of the graph: its name, type, default and range, whether "
        "a running node takes a new value (live) or refuses it (read-only), and what it does. "
        "This file is generated from the parameter table, `hrp2_suspension/params/table.py`, "
        "by `make docs` (`hrp2-suspension docs`), which also writes the comments of "
        "`config/*.yaml`; do not edit it. `test/test_parameter_docs.py` fails when this file "
        "or a comment differs from the table, when a shipped YAML's values are not the "
        "table's defaults, and when a node declares a parameter the table does not list "
        "(or the other way round).",
        "",
        "At start-up a node takes its values from ROS 2 parameter files: "
        "`--params-file config/<node>.yaml` (`ros2 run hrp2_suspension stabilizer --ros-args "
        "--params-file config/stabilizer.yaml -p damping_gain:=75.0`). "
        "`hrp2-suspension bringup` and the launch file give each node its `config/<node>.yaml` "
        "(bringup's `--config DIR`: another folder of them), then `--params-file FILE` "
        "(launch: `params_file:=FILE`) over it; `hrp2-suspension run --config DIR` reads the "
        "same files in one process. A value outside its range (or a list of the wrong length) "
        "stops the node with exit code 2, naming it "
        "(`test/test_nodes.py::test_out_of_range_yaml_value_exits_2_naming_it`). "
        "On a running node (`ros2 param set /motion_suspension judge.posture_threshold 0.004`, "
        "or rclpy's `AsyncParameterClient`) a live parameter takes effect from the node's next "
        "tick, checked by the same rules as at start-up; a read-only one is refused, and so is "
        "an invalid value, with nothing changed "
        "(`test/test_live_parameters.py::"
        "test_parameter_client_sets_live_values_and_is_refused_the_rest`).",
        "",
        "Each table lists first what `config/<node>.yaml` sets, then the run's wiring "
        "(from `run_spec` on): no YAML holds them; bringup and `run --graph` set them on the "
        "command line (`-p name:=value`), the launch file `mode`, `run_spec`, `config_dir` "
        "and `params_file`, and a node started by hand takes their defaults. Besides these, "
        "rclpy declares "
        "`use_sim_time` and `start_type_description_service` on every node. A per-joint "
        "list's default is counted here; its values are in the node's YAML.",
    ]


def _node_section(node: str) -> list[str]:
    own, wiring = NODE_PARAMS[node], WIRING_PARAMS[node]
    lines = [
        "", f"## {node}", "",
        f"{SUMMARIES[node]} Its file: `{config_path(node).as_posix()}` ({len(own)} parameters); "
        f"the run's wiring: {len(wiring)} more.",
        "",
        "| parameter | type | default | range | set while running | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for spec in own + wiring:
        live = "read-only" if spec.read_only else "**live**"
        lines.append(f"| `{spec.name}` | {_ROS_TYPES[spec.kind]} | {default_text(spec)} | "
                     f"{_markdown(range_text(spec))} | {live} | {_markdown(spec.description)} |")
    return lines


def parameters_markdown() -> str:
    """docs/parameters.md."""
    lines = _intro()
    for node in NODES:
        lines += _node_section(node)
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ the files
def generated(root: Path = SOURCE_ROOT) -> dict[Path, str]:
    """Every generated file under ``root`` (relative path: its text). Each YAML keeps the
    values it sets now.

    Raises:
        ParameterError: See :func:`file_values`.
    """
    out = {DOC_PATH: parameters_markdown()}
    for node in NODES:
        path = root / config_path(node)
        values = file_values(node, path) if path.is_file() else {}
        out[config_path(node)] = yaml_text(node, values)
    return out


def stale(root: Path = SOURCE_ROOT) -> list[Path]:
    """The generated files under ``root`` that differ from what :func:`generated` makes (or
    are missing), relative paths."""
    return [path for path, text in generated(root).items()
            if not (root / path).is_file() or (root / path).read_text() != text]


def write(root: Path = SOURCE_ROOT) -> list[Path]:
    """Write every stale generated file under ``root``; return them (relative paths)."""
    files = generated(root)
    changed = [path for path, text in files.items()
               if not (root / path).is_file() or (root / path).read_text() != text]
    for path in changed:
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_text(files[path])
    return changed
