"""The bridge's start-up gate, ROS-free (hrp2_suspension.startup): what the first step waits for
in each process layout, the words of the wait, the timeout and the mode check."""

from __future__ import annotations

import pytest

from hrp2_suspension.graph import LAYOUTS
from hrp2_suspension.startup import (
    EXIT_MODE,
    EXIT_TIMEOUT,
    GRAPH_NODES,
    Endpoint,
    GraphView,
    StartupWait,
    graph_needs,
    process_groups,
    readers_wanted,
)
from hrp2_suspension.wire import topics
from hrp2_suspension.wire.qos import REALTIME_STREAMS


def layout(name: str) -> str:
    return " ".join("+".join(g) for g in LAYOUTS[name])


def full_view(needs, reliable: bool = True, drop: str | None = None) -> GraphView:
    """The graph with every need met (``drop``: one node absent altogether)."""
    readers: dict[str, list[Endpoint]] = {}
    writers: dict[str, list[Endpoint]] = {}
    for need in needs:
        if need.kind == "reader":
            readers.setdefault(need.topic, []).append(Endpoint(sorted(need.by)[0], reliable))
        elif need.kind == "writer":
            writers.setdefault(need.topic, []).append(Endpoint(need.node, reliable))
        elif need.kind == "extra":
            readers.setdefault(need.topic, []).extend(
                Endpoint("recorder", True) for _ in range(need.count))

    def keep(eps: list[Endpoint]) -> tuple[Endpoint, ...]:
        return tuple(e for e in eps if e.node != drop)

    return GraphView(nodes=frozenset(n for n in (*GRAPH_NODES, "recorder") if n != drop),
                     readers={t: keep(e) for t, e in readers.items()},
                     writers={t: keep(e) for t, e in writers.items()},
                     heard=frozenset() if drop == "joint_servo" else frozenset({topics.SERVO_LAW}))


def test_process_groups_reject_unknown_and_repeated_nodes() -> None:
    assert process_groups("") == [frozenset({n}) for n in GRAPH_NODES]
    groups = process_groups("mujoco_bridge+joint_servo")
    assert frozenset({"mujoco_bridge", "joint_servo"}) in groups and len(groups) == 4
    with pytest.raises(ValueError, match=r"unknown node\(s\) \['judge'\]"):
        process_groups("mujoco_bridge+judge")
    with pytest.raises(ValueError, match=r"\['stabilizer'\] in more than one process"):
        process_groups("stabilizer mujoco_bridge+stabilizer")


def test_separate_layout_waits_for_all_four_nodes_and_their_endpoints() -> None:
    needs = graph_needs(layout("separate"))
    nodes = {n.node for n in needs if n.kind == "node"}
    assert nodes == set(GRAPH_NODES) - {"mujoco_bridge"}
    wanted = readers_wanted(needs)
    # each node apart its own bundle reader (the servo too); the pattern generator /clock
    assert wanted[topics.SENSOR_BUNDLE] == 3 and topics.JOINT_STATES not in wanted
    assert wanted[topics.CLOCK] == 1 and wanted[topics.PATTERN_TICK] == 1
    assert wanted[topics.JOINT_COMMAND] == 1 and wanted[topics.SERVO_ERROR] == 1
    writers = {(n.node, n.topic) for n in needs if n.kind == "writer"}
    assert ("joint_servo", topics.SERVO_SETPOINT) in writers
    assert ("motion_suspension", topics.STATUS) in writers
    assert ("stabilizer", topics.JOINT_COMMAND) in writers
    assert any(n.kind == "heard" and n.node == "joint_servo" for n in needs)


def test_composed_layout_shares_the_sensor_reader_and_links_by_calls() -> None:
    needs = graph_needs(layout("composed"), beside={"joint_servo"})
    bundle = [n for n in needs if n.kind == "reader" and n.topic == topics.SENSOR_BUNDLE]
    assert len(bundle) == 1  # one subscription for the two 5 ms nodes of that process
    assert bundle[0].by == frozenset({"motion_suspension", "stabilizer"})
    topics_needed = {n.topic for n in needs}
    # by calls inside each process: the references
    assert topics.PATTERN_TICK not in topics_needed
    assert topics.CLOCK not in topics_needed  # the pattern generator keeps time by the judge
    assert topics.JOINT_STATES not in topics_needed  # the servo is beside the bridge
    assert topics.JOINT_COMMAND in topics_needed  # the stabilizer is in the other process
    assert not any(n.kind == "heard" for n in needs)


def test_single_process_needs_nothing_and_extra_readers_count() -> None:
    assert graph_needs("", beside=GRAPH_NODES) == ()
    needs = graph_needs("", beside=GRAPH_NODES, extra=1)
    assert {n.kind for n in needs} == {"extra"}
    assert topics.JOINT_STATES in {n.topic for n in needs}


def test_waits_settles_then_starts() -> None:
    needs = graph_needs(layout("separate"))
    wait = StartupWait(needs, 60.0, "lockstep", REALTIME_STREAMS)
    view = full_view(needs)
    assert wait.update(view, 0.0).info.startswith("start-up: every node is up")
    assert not wait.update(view, 0.5).start
    # a node lost while settling restarts the settling
    assert not wait.update(full_view(needs, drop="stabilizer"), 0.8).start
    assert not wait.update(view, 1.5).start
    assert wait.update(view, 2.5).start


def test_reports_missing_nodes_by_name_once_a_second() -> None:
    needs = graph_needs(layout("separate"))
    wait = StartupWait(needs, 60.0, "realtime", REALTIME_STREAMS)
    view = full_view(needs, reliable=False, drop="joint_servo")
    lines = [wait.update(view, t / 20).info for t in range(0, 61)]
    said = [line for line in lines if line]
    assert len(said) == 3  # at 1, 2 and 3 s
    assert said[0].startswith("waiting 1 s (of 60) for joint_servo: joint_servo: not discovered")
    assert f"no writer of {topics.SERVO_SETPOINT}" in said[0]
    assert f"nothing heard on {topics.SERVO_LAW}" in said[0]
    assert "stabilizer:" not in said[0] and "pattern_generator:" not in said[0]


def test_a_node_that_never_comes_is_an_error_naming_it() -> None:
    needs = graph_needs(layout("separate"))
    wait = StartupWait(needs, 5.0, "lockstep", REALTIME_STREAMS)
    view = full_view(needs, drop="pattern_generator")
    assert wait.update(view, 10.0).error is None
    verdict = wait.update(view, 15.0)
    assert verdict.exit_code == EXIT_TIMEOUT and not verdict.start
    assert verdict.error.startswith("start-up: gave up after 5.0 s (startup_timeout 5 s), no "
                                    "step taken; still waiting for pattern_generator:")


def test_a_node_in_the_other_mode_is_an_error_at_once() -> None:
    needs = graph_needs(layout("separate"))
    wait = StartupWait(needs, 60.0, "realtime", REALTIME_STREAMS)
    view = full_view(needs, reliable=True)  # every endpoint reliable: lockstep nodes
    verdict = wait.update(view, 0.0)
    assert verdict.exit_code == EXIT_MODE
    assert "joint_servo (reader of sensors/tick)" in verdict.error
    assert verdict.error.endswith("start every node with -p mode:=realtime")


def test_timeout_must_be_positive() -> None:
    with pytest.raises(ValueError, match="startup timeout must be > 0 s"):
        StartupWait((), 0.0, "lockstep", REALTIME_STREAMS)


def test_use_sim_time_clock_reader_beside_a_lockstep_one_is_no_conflict() -> None:
    needs = graph_needs(layout("separate"))
    view = full_view(needs)
    clock = (Endpoint("pattern_generator", True), Endpoint("pattern_generator", False))
    view = GraphView(view.nodes, {**view.readers, topics.CLOCK: clock}, view.writers, view.heard)
    wait = StartupWait(needs, 60.0, "lockstep", REALTIME_STREAMS)
    assert wait.update(view, 0.0).error is None
    # in realtime the reliable one is a lockstep pattern generator's
    other = StartupWait(needs, 60.0, "realtime", REALTIME_STREAMS)
    best_effort = full_view(needs, reliable=False)
    view = GraphView(best_effort.nodes, {**best_effort.readers, topics.CLOCK: clock},
                     best_effort.writers, best_effort.heard)
    assert "pattern_generator (reader of /clock)" in other.update(view, 0.0).error
