"""The parameter table is the one source: docs/parameters.md and the comments of config/*.yaml are
made from it (`make docs`, hrp2_suspension/params/docs.py) and current; the shipped YAMLs hold
its defaults; every node declares exactly the table's parameters (its own and the run's wiring),
with the table's descriptor."""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from rclpy.signals import SignalHandlerOptions

from hrp2_suspension.cli import main
from hrp2_suspension.nodes.common import descriptor
from hrp2_suspension.params import (
    DECLARED_PARAMS,
    NODE_PARAMS,
    NODES,
    WIRING_PARAMS,
    ParameterError,
    defaults,
    docs,
    flatten,
    load_yaml,
)

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config"
RCLPY_OWN = {"use_sim_time", "start_type_description_service"}  # rclpy declares them itself
DOMAIN = 163 if os.environ.get("ROS_DOMAIN_ID") != "163" else 164


def _tree(tmp_path: Path) -> Path:
    """A copy of the generated files, to spoil."""
    root = tmp_path / "tree"
    shutil.copytree(CONFIG, root / "config", ignore=shutil.ignore_patterns("sros2", "rviz",
                                                                           "foxglove"))
    (root / "docs").mkdir()
    shutil.copy(REPO / docs.DOC_PATH, root / docs.DOC_PATH)
    return root


def _raw(path: Path) -> dict[str, Any]:
    return yaml.safe_load(path.read_text())


# ------------------------------------------------------------------------------ current
def test_the_reference_and_the_yaml_comments_are_what_the_table_makes() -> None:
    stale = docs.stale(REPO)
    assert stale == [], f"stale: {', '.join(map(str, stale))}; run `make docs`"


@pytest.mark.parametrize("node", NODES)
def test_shipped_yaml_holds_every_parameter_at_the_tables_default(node: str) -> None:
    path = CONFIG / f"{node}.yaml"
    assert set(flatten(_raw(path)[node]["ros__parameters"])) == {
        s.name for s in NODE_PARAMS[node]}
    assert load_yaml(path) == {node: defaults(node)}


def test_docs_check_names_the_stale_files_and_writes_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = _tree(tmp_path)
    assert main(["docs", "--check", "--root", str(root)]) == 0
    servo = root / "config" / "joint_servo.yaml"
    servo.write_text(servo.read_text().replace("# PD stiffness", "# PD stifness"))
    reference = root / docs.DOC_PATH
    reference.write_text(reference.read_text().replace("| `kp` |", "| `kp2` |"))
    spoiled = {p: p.read_text() for p in (servo, reference)}
    capsys.readouterr()
    assert main(["docs", "--check", "--root", str(root)]) == 1
    err = capsys.readouterr().err
    assert "config/joint_servo.yaml" in err and "docs/parameters.md" in err
    assert "stabilizer" not in err
    assert {p: p.read_text() for p in spoiled} == spoiled  # nothing written
    assert main(["docs", "--root", str(root)]) == 0
    assert docs.stale(root) == []
    assert servo.read_text() == (CONFIG / "joint_servo.yaml").read_text()


def test_docs_keeps_the_values_a_yaml_sets(tmp_path: Path) -> None:
    """A changed value stays (only comments are made again); a missing one comes back at its
    default; a name the table does not know is an error, not dropped."""
    root = _tree(tmp_path)
    path = root / "config" / "stabilizer.yaml"
    data = _raw(path)
    data["stabilizer"]["ros__parameters"]["damping_gain"] = 75.0
    del data["stabilizer"]["ros__parameters"]["kalman"]["bias_walk"]
    path.write_text(yaml.safe_dump(data))  # every comment gone
    assert main(["docs", "--root", str(root)]) == 0
    written = _raw(path)
    assert written["stabilizer"]["ros__parameters"]["damping_gain"] == 75.0
    data["stabilizer"]["ros__parameters"]["kalman"]["bias_walk"] = defaults(
        "stabilizer")["kalman.bias_walk"]
    assert written == data
    assert path.read_text() == docs.yaml_text("stabilizer", flatten(
        data["stabilizer"]["ros__parameters"]))
    data["stabilizer"]["ros__parameters"]["k_zmq"] = -0.1
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ParameterError, match="stabilizer.k_zmq"):
        docs.stale(root)


# ------------------------------------------------------------------------------ the comments
_DOUBLED = re.compile(r"\b([A-Za-z][A-Za-z_-]*)[\s;,:]+\1\b")


@pytest.mark.parametrize("node", NODES)
def test_every_yaml_parameter_has_its_comment_above_it(node: str) -> None:
    """``# <description>; <range>; <live|read-only>`` (lists: their length with the range;
    no range: none), the last line of the comment block right above the parameter."""
    lines = (CONFIG / f"{node}.yaml").read_text().splitlines()
    by_name = {s.name: s for s in NODE_PARAMS[node]}
    path: list[str] = []  # node, ros__parameters, groups..., key
    seen = 0
    for i, line in enumerate(lines):
        key = re.match(r"^( *)([a-z_]+):(.*)$", line)
        if key is None:
            continue
        path = [*path[:len(key.group(1)) // 2], key.group(2)]
        if not key.group(3).strip():  # a group
            continue
        spec = by_name[".".join(path[2:])]
        block: list[str] = []
        j = i - 1
        while lines[j].lstrip().startswith("#"):
            block.insert(0, lines[j].lstrip()[2:])
            j -= 1
        text = " ".join(block)
        assert text == docs.comment(spec), (node, spec.name)
        assert text.startswith(spec.description)
        assert text.endswith("; read-only" if spec.read_only else "; live")
        if spec.range_text() != "-":
            assert f"; {spec.range_text()}" in text or f"each {spec.range_text()}" in text
        if isinstance(spec.default, tuple):
            assert f"{len(spec.default)} values" in text
        assert not _DOUBLED.search(text), text
        seen += 1
    assert seen == len(NODE_PARAMS[node])


def test_the_reference_has_a_table_per_node_in_data_flow_order() -> None:
    text = (REPO / docs.DOC_PATH).read_text()
    assert text.startswith("# Parameters\n")
    assert "make docs" in text and "--params-file config/<node>.yaml" in text
    sections = re.findall(r"^## (\S+)$", text, flags=re.M)
    assert sections == list(NODES)
    header = "| parameter | type | default | range | set while running | meaning |"
    for node, body in zip(NODES, text.split("\n## ")[1:], strict=True):
        assert header in body
        rows = re.findall(r"^\| `([^`]+)` \|", body, flags=re.M)
        assert rows == [s.name for s in DECLARED_PARAMS[node]], node
        for spec in DECLARED_PARAMS[node]:
            if isinstance(spec.default, tuple):  # a list by its count, taken from the default
                row = next(r for r in body.splitlines() if r.startswith(f"| `{spec.name}` |"))
                assert f"| {len(spec.default)} " in row
        assert not _DOUBLED.search(body.replace("|", " ")), node


# ------------------------------------------------------------------------------ the nodes
@pytest.fixture(scope="module")
def built_nodes() -> Iterator[dict[str, Any]]:
    """The five nodes in one fresh context, never spun (as test_nodes.py's fuzz_nodes)."""
    from hrp2_suspension.nodes.compose import _node_classes

    classes = _node_classes()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN, signal_handler_options=SignalHandlerOptions.NO)
    nodes: dict[str, Any] = {}
    try:
        for name in NODES:
            nodes[name] = classes[name](context=ctx)
        yield nodes
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize("name", NODES)
def test_a_node_declares_exactly_the_tables_parameters(built_nodes: dict[str, Any],
                                                       name: str) -> None:
    """What the running node declares (its parameter services' answer) is the table's, each
    with the table's descriptor and default; the wiring is read-only."""
    node = built_nodes[name]
    declared = set(node.list_parameters([], 0).names) - RCLPY_OWN
    assert declared == {s.name for s in DECLARED_PARAMS[name]}
    specs = DECLARED_PARAMS[name]
    got = node.describe_parameters([s.name for s in specs])
    for spec, desc in zip(specs, got, strict=True):
        assert desc == descriptor(spec), spec.name
        value = node.get_parameter(spec.name).value
        expected = spec.default
        assert (tuple(value) if isinstance(expected, tuple) else value) == expected, spec.name
    assert all(s.read_only for s in WIRING_PARAMS[name])
