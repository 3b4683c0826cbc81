"""Issue "What a ROS 2 user reaches for", part 3: the shipped Foxglove layout and RViz config are
what ``hrp2_suspension.viewers`` writes, and every topic and message path they name is in a
recorded bag with that type and field (read with the independent rosbags reader)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
import yaml
from rosbags.highlevel import AnyReader

from hrp2_suspension import viewers

BAG = Path(__file__).resolve().parent.parent / "bags" / "obstacle_1.35kmh.mcap"
_ELEMENT = re.compile(r'\.(\w+)(?:\[(\d+|:)\])?(?:\{(\w+)=="([^"]*)"\})?')


@pytest.fixture(scope="module")
def bag() -> dict[str, tuple[str, list[Any]]]:
    """topic -> (type, its messages in the second half of the run: walking, judged, stopped)."""
    out: dict[str, tuple[str, list[Any]]] = {}
    with AnyReader([BAG]) as reader:
        half = (reader.start_time + reader.end_time) // 2
        for connection in reader.connections:
            out[connection.topic] = (connection.msgtype, [])
        for connection, log_ns, raw in reader.messages():
            if log_ns >= half or connection.topic == "/sim/run_spec":
                out[connection.topic][1].append(reader.deserialize(raw, connection.msgtype))
    return out


def resolve(msg: Any, path: str) -> list[Any]:
    """The values a Foxglove message path (``.a.b[3]``, ``.a[:]{key=="k"}.value``) selects."""
    values = [msg]
    consumed = 0
    for m in _ELEMENT.finditer(path):
        assert m.start() == consumed, f"cannot parse {path!r} at {path[consumed:]!r}"
        consumed = m.end()
        field, index, key, wanted = m.groups()
        nxt = []
        for v in values:
            assert hasattr(v, field), f"{type(v).__name__} has no field {field!r} ({path})"
            v = getattr(v, field)
            if index is None:
                nxt.append(v)
                continue
            items = list(v) if index == ":" else [list(v)[int(index)]]
            if key is not None:
                items = [i for i in items if str(getattr(i, key)) == wanted]
            nxt += items
        values = nxt
    assert consumed == len(path), f"cannot parse {path!r} at {path[consumed:]!r}"
    return values


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def test_the_committed_views_are_the_generated_ones() -> None:
    for path, text in viewers.files().items():
        assert path.read_text() == text, f"{path}: run python -m hrp2_suspension.viewers"


def test_every_plot_path_is_a_number_in_the_bag(bag) -> None:
    layout = json.loads(viewers.FOXGLOVE.read_text())
    plots = {k: v for k, v in layout["configById"].items() if k.startswith("Plot!")}
    assert len(plots) == 5
    checked = 0
    for panel, config in plots.items():
        for series in config["paths"]:
            value = series["value"]
            if _is_number(value):  # a reference line (phi_threshold, count_max)
                continue
            topic, path = value[:value.index(".")], value[value.index("."):]
            assert topic in bag, f"{panel}: {topic} is not in the bag"
            messages = bag[topic][1]
            assert messages, f"{panel}: no {topic} message"
            for msg in (messages[0], messages[-1]):
                found = resolve(msg, path)
                assert len(found) == 1, f"{panel}: {value} selects {len(found)} values"
                assert _is_number(str(found[0])), f"{panel}: {value} = {found[0]!r}"
            checked += 1
    assert checked >= 13


def test_fig5_series_move_in_the_obstacle_bag(bag) -> None:
    """The flags the Fig 5 plots draw rise in the run that is judged (not constant zero)."""
    status = bag["/motion_suspension/status"][1]
    for key in ("posture.jflag", "aflag", "sflag"):
        series = [float(resolve(m, viewers.status_path(key)[len("/motion_suspension/status"):])[0])
                  for m in status]
        assert max(series) == 1.0 and min(series) == 0.0, key


def test_reference_lines_are_the_shipped_settings() -> None:
    from hrp2_suspension.params import settings_from_config

    judge = settings_from_config().judge
    layout = json.loads(viewers.FOXGLOVE.read_text())
    lines = {s["label"]: float(s["value"]) for c in layout["configById"].values()
             for s in c.get("paths", []) if _is_number(s["value"])}
    assert lines == {"phi_threshold": judge.posture_threshold,
                     "count_phi_max": judge.posture_count_max}


def test_3d_panel_and_rviz_displays_are_marker_arrays_in_the_bag(bag) -> None:
    layout = json.loads(viewers.FOXGLOVE.read_text())
    three_d = layout["configById"]["3D!robot"]
    rviz = yaml.safe_load(viewers.RVIZ.read_text())
    manager = rviz["Visualization Manager"]
    marker_displays = [d for d in manager["Displays"]
                       if d["Class"] == "rviz_default_plugins/MarkerArray"]
    rviz_topics = {d["Topic"]["Value"] for d in marker_displays}
    assert set(three_d["topics"]) == rviz_topics == {"/viz/robot", "/viz/suspension"}
    assert all(t["visible"] for t in three_d["topics"].values())
    frame = manager["Global Options"]["Fixed Frame"]
    assert three_d["followTf"] == frame == "world"
    for topic in rviz_topics:
        msgtype, messages = bag[topic]
        assert msgtype == "visualization_msgs/msg/MarkerArray"
        assert messages and all(m.header.frame_id == frame
                                for msg in messages[::50] for m in msg.markers)
    # RViz subscribes with the QoS written there: it must match what the bag's writer offered
    for d in marker_displays:
        assert d["Topic"]["Reliability Policy"] == "Reliable"
    # every layout item the mosaic names is configured
    names = re.findall(r'"((?:3D|Plot)![a-z0-9_]+)"', json.dumps(layout["layout"]))
    assert sorted(names) == sorted(layout["configById"])


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_users_best_effort_volatile_subscriber_hears_every_stream(tmp_path: Path,
                                                                    mode: str) -> None:
    """What `ros2 topic echo`/`hz`, RViz or Foxglove do by default from their own terminal:
    a best-effort, volatile subscriber of every stream of a running `bringup` gets messages
    (docs/contracts.md, "Topics and QoS"); the run spec, sent once, comes to a transient-local
    one."""
    import os
    import signal
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from test_graph import start_bringup, stop, wait_for

    from hrp2_suspension.bags.mcap_io import get_message_class
    from hrp2_suspension.lifecycle import node_pids
    from hrp2_suspension.wire import topics

    domain = int(os.environ.get("ROS_DOMAIN_ID", "0")) % 20 + (80 if mode == "lockstep" else 100)
    log = tmp_path / "bringup.log"
    proc = start_bringup(str(domain), log, "--mode", mode)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("test_user_terminal", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    heard: dict[str, int] = {}
    user = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
    # sent once (or when changed; transient-local) / per operator request or release
    once = {topics.RUN_SPEC, topics.SERVO_LAW, topics.SUSPEND_EVENTS, topics.RESTART}
    streams = {**topics.TOPIC_TYPES, topics.SENSOR_BUNDLE: topics.SENSOR_BUNDLE_TYPE}
    for topic, msgtype in streams.items():
        if topic in once:
            continue
        node.create_subscription(get_message_class(msgtype), topic,
                                 lambda _, t=topic: heard.__setitem__(t, heard.get(t, 0) + 1),
                                 user, raw=True)
    clock_ns: list[int] = []  # /clock comes every clock_period (5 ms), at the ticks' instants
    node.create_subscription(get_message_class(topics.TOPIC_TYPES[topics.CLOCK]), topics.CLOCK,
                             lambda m: clock_ns.append(m.clock.sec * 10**9 + m.clock.nanosec),
                             user)
    late = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
    for topic in (topics.RUN_SPEC, topics.SERVO_LAW):
        node.create_subscription(get_message_class(topics.TOPIC_TYPES[topic]), topic,
                                 lambda _, t=topic: heard.__setitem__(t, 1), late, raw=True)
    wanted = set(streams) - {topics.SUSPEND_EVENTS, topics.RESTART}
    try:
        wait_for(proc, log, lambda text: "graph connected" in text, 90)
        deadline = time.monotonic() + 60
        while set(heard) != wanted and time.monotonic() < deadline:
            assert proc.poll() is None, log.read_text()
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        code = stop(proc, signal.SIGTERM)
    assert sorted(wanted - set(heard)) == []
    assert clock_ns and all(ns % 5_000_000 == 0 for ns in clock_ns), clock_ns[:10]
    assert code == 0, log.read_text()
    assert node_pids(str(domain)) == []
