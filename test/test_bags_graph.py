"""Issue "MCAP bags": a recorded graph run reads back everywhere, the report from the bag alone
matches the run, and replaying the reference bags into a fresh motion_suspension reproduces
their decisions."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from hrp2_suspension.bags.mcap_io import BagReader
from hrp2_suspension.bags.report import report
from hrp2_suspension.cli import main
from hrp2_suspension.graph import rejudge, run_graph
from hrp2_suspension.lifecycle import node_pids
from hrp2_suspension.spec import RunSpec

BAGS = Path(__file__).resolve().parent.parent / "bags"
REFERENCE = sorted(BAGS.glob("*.mcap"))
TICK = 0.005


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    bag = tmp_path_factory.mktemp("bag") / "obstacle.mcap"
    result = run_graph(RunSpec(scenario="obstacle", speed_kmh=1.35, duration=6.5), "lockstep",
                       bag=bag)
    return result, bag


def test_rosbags_reads_every_message(recorded) -> None:
    _, bag = recorded
    counts: dict[str, int] = {}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)  # raises on a single bad message
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    steps = 6500  # 1 ms steps of 6.5 s, each publishing the sensors
    ticks = 1300  # 5 ms ticks
    for topic in ("/joint_states", "/imu/data_raw", "/foot/right/wrench",
                  "/foot/left/wrench", "/servo/effort_command"):
        assert counts[topic] == steps, topic
    assert counts["/clock"] == ticks  # every clock_period (5 ms)
    assert "/sensors/tick" not in counts  # it carries the four streams: not recorded
    for topic in ("/pattern/phase", "/pattern/body", "/suspension/joint_reference",
                  "/suspension/feet", "/motion_suspension/status", "/stabilizer/joint_command",
                  "/sim/ground_truth", "/servo/error"):
        # the pattern generator works a tick ahead: the references of the tick after the end too
        assert counts[topic] == ticks + topic.startswith("/pattern/"), topic
    assert counts["/servo/setpoint"] == ticks  # the servo's, heard by the recorder
    assert counts["/sim/run_spec"] == counts["/servo/law"] == 1
    # the viewers' markers, 50 Hz of sim time (every 20 ms: the bridge's steps, the judge's
    # reference times)
    assert counts["/viz/robot"] == 325
    assert counts["/viz/suspension"] in (324, 325)


def test_robot_markers_are_the_bodies_of_the_ground_truth(recorded) -> None:
    """Issue 12: each viz/robot marker where MuJoCo puts its geom for the ground truth's qpos
    at the same stamp (body pose and the geom's place in it), within 1 mm."""
    import mujoco

    from hrp2_suspension.sim.hardware import MujocoRobot

    _, bag = recorded
    model = MujocoRobot().model  # the robot's geoms (the bag's terrain is checked by name)
    data = mujoco.MjData(model)
    markers: dict[int, object] = {}
    truth: dict[int, object] = {}
    with AnyReader([bag]) as reader:
        wanted = [c for c in reader.connections if c.topic in ("/viz/robot", "/sim/ground_truth")]
        for connection, log_ns, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, connection.msgtype)
            (markers if connection.topic == "/viz/robot" else truth)[log_ns] = msg
    common = sorted(set(markers) & set(truth))
    assert len(common) == len(markers) == 325
    worst = 0.0
    for ns in common[::5]:
        gt = truth[ns]
        qpos = np.array(gt.position)[[i for i, n in enumerate(gt.name) if n.startswith("qpos")]]
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        seen = {m.ns for m in markers[ns].markers}
        assert "obstacle" in seen  # the scenario's terrain is drawn too
        for m in markers[ns].markers:
            if m.id != 0 or m.ns == "obstacle":
                continue
            geom = model.geom(m.ns).id
            body = model.geom_bodyid[geom]
            expect = data.xpos[body] + data.xmat[body].reshape(3, 3) @ model.geom_pos[geom]
            p = m.pose.position
            worst = max(worst, float(np.max(np.abs(np.array([p.x, p.y, p.z]) - expect))))
    assert worst < 1e-3


def test_suspension_markers_are_the_zmps_of_their_stamps(recorded) -> None:
    """viz/suspension's ZMP reference is suspension/zmp_reference of the array's stamp and its
    measured ZMP the stabilizer's zmp of the marker's own stamp (handed by a call in the
    single-process graph); the judge's text turns to the stop."""
    _, bag = recorded
    by_topic: dict[str, dict[int, object]] = {"/viz/suspension": {}, "/zmp": {},
                                              "/suspension/zmp_reference": {}}
    with AnyReader([bag]) as reader:
        wanted = [c for c in reader.connections if c.topic in by_topic]
        for connection, log_ns, raw in reader.messages(connections=wanted):
            by_topic[connection.topic][log_ns] = reader.deserialize(raw, connection.msgtype)
    measured = 0
    texts = []
    for ns, array in by_topic["/viz/suspension"].items():
        markers = {m.ns: m for m in array.markers}
        ref = by_topic["/suspension/zmp_reference"][ns].point
        assert (markers["zmp_reference"].pose.position.x,
                markers["zmp_reference"].pose.position.y) == (ref.x, ref.y)
        zmp = markers["zmp_measured"]
        if zmp.action == 0:  # ADD
            stamp = zmp.header.stamp.sec * 1_000_000_000 + zmp.header.stamp.nanosec
            point = by_topic["/zmp"][stamp].point
            assert (zmp.pose.position.x, zmp.pose.position.y) == (point.x, point.y)
            assert ns - stamp <= 5_000_000  # the latest: at most one tick old
            measured += 1
        texts.append(markers["judge"].text)
    assert measured >= 0.9 * len(by_topic["/viz/suspension"])
    assert texts[0] == "walking" and texts[-1].startswith("stopped (posture at")


@pytest.mark.usefixtures("offscreen_gl")
def test_report_draws_the_markers_of_the_bag(recorded, tmp_path: Path) -> None:
    from PIL import Image

    _, bag = recorded
    png = tmp_path / "frames.png"
    assert main(["report", str(bag), "--frames", str(png), "--frame-dt", "0.5"]) == 0
    image = np.asarray(Image.open(png).convert("RGB"), dtype=float)
    assert image.shape[1] % 320 == 0 and image.shape[1] >= 3 * 320
    frame = image[:400, :320]
    assert frame.std() > 10  # not a blank picture: floor, robot and overlay


def test_report_from_the_bag_alone_matches_the_run(recorded) -> None:
    result, bag = recorded
    from_bag, log, spec = report(bag)
    assert spec.scenario == "obstacle"
    for key in ("trigger", "suspended", "fell", "steps_after_judge"):
        assert from_bag[key] == result[key], key
    for key in ("t_judge", "t_start", "t_disturbance"):
        assert from_bag[key] == pytest.approx(result[key], abs=TICK), key
    assert from_bag["distance_m"] == pytest.approx(result["distance_m"], abs=1e-6)
    assert len(log.t) == len(log.sflag) and any(log.jflag["posture"])


def test_report_command_writes_json_and_plot(recorded, tmp_path: Path) -> None:
    _, bag = recorded
    out, png = tmp_path / "r.json", tmp_path / "r.png"
    assert main(["report", str(bag), "--json", str(out), "--plot", str(png)]) == 0
    assert json.loads(out.read_text())["trigger"] == "posture"
    assert png.stat().st_size > 10_000


@contextlib.contextmanager
def _stalled(after_s: float = 4.0, times: int = 3, seconds: float = 0.8) -> Iterator[None]:
    """While the body runs: ``after_s`` after a node process appears on this session's domain
    (rejudge's only one), stop it (SIGSTOP) for ``seconds``, ``times`` times, 0.5 s apart: a
    busy machine descheduling it."""
    done = threading.Event()

    def stall() -> None:
        pid = None
        while pid is None and not done.is_set():
            pid = next(iter(node_pids(os.environ["ROS_DOMAIN_ID"])), None)
            time.sleep(0.05)
        if done.wait(after_s) or pid is None:
            return
        for _ in range(times):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGSTOP)
                time.sleep(seconds)
                os.kill(pid, signal.SIGCONT)
            time.sleep(0.5)

    staller = threading.Thread(target=stall, daemon=True)
    staller.start()
    try:
        yield
    finally:
        done.set()
        staller.join()


@pytest.mark.parametrize("bag", REFERENCE, ids=[b.stem for b in REFERENCE])
def test_reference_bag_decisions_are_reproduced(bag: Path) -> None:
    """Each reference bag replayed at its rate into a fresh motion_suspension. The obstacle
    bag's node is stopped 3 x 0.8 s mid-walk, as a busy machine deschedules it: the decisions
    are still the recorded ones (before the player was paced by the node's ticks, what was sent
    meanwhile came again only with DDS's repair, seconds later, and the node judged a lost
    reference)."""
    recorded_result, _, _ = report(bag)
    stall = _stalled() if bag.stem.startswith("obstacle") else contextlib.nullcontext()
    with stall:
        fresh = rejudge(bag, rate=1.0)
    assert fresh["trigger"] == recorded_result["trigger"]
    assert fresh["suspended"] is True
    assert fresh["t_judge"] == pytest.approx(recorded_result["t_judge"], abs=TICK + 1e-9)
    assert fresh["t_start"] == pytest.approx(recorded_result["t_start"], abs=TICK + 1e-9)


def test_reference_bags_exist() -> None:
    names = {b.stem for b in REFERENCE}
    assert {"obstacle_1.35kmh", "impact_2.8kmh", "operator_1.35kmh",
            "operator_jvrc1_1.35kmh"} <= names
    for b in REFERENCE:
        assert b.stat().st_size < 8_000_000  # a few MB


def test_bad_bags_are_refused_with_the_file_named(tmp_path: Path, capsys) -> None:
    good = REFERENCE[0]
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    corrupt = tmp_path / "corrupt.mcap"
    data = bytearray(good.read_bytes())
    data[len(data) // 3 : len(data) // 3 + 64] = b"\xff" * 64
    corrupt.write_bytes(bytes(data))
    for bad in (empty, truncated, corrupt, tmp_path / "missing.mcap"):
        assert main(["report", str(bad)]) == 2
        err = capsys.readouterr().err
        assert str(bad) in err and "Traceback" not in err
        assert main(["replay", str(bad)]) == 2
        err = capsys.readouterr().err
        assert str(bad) in err and "Traceback" not in err


def test_bag_without_the_needed_topics(tmp_path: Path, capsys) -> None:
    from hrp2_suspension.bags.mcap_io import BagWriter

    bag = tmp_path / "clock_only.mcap"
    with BagWriter(bag) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    assert main(["report", str(bag)]) == 2
    assert "sim/ground_truth" in capsys.readouterr().err
    with BagReader(bag) as r:
        assert r.message_count == 0


def test_copy_of_a_reference_bag_reports(tmp_path: Path) -> None:
    target = tmp_path / "copy.mcap"
    shutil.copy(REFERENCE[0], target)
    result, _, _ = report(target)
    assert result["suspended"] is True


def test_one_process_bag_reads_back_and_reports(tmp_path: Path) -> None:
    from hrp2_suspension.loop import ClosedLoop

    bag = tmp_path / "one.mcap"
    result = ClosedLoop(RunSpec(scenario="obstacle", speed_kmh=1.35, duration=6.0), bag=bag).run()
    n = 0
    counts: dict[str, int] = {}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            n += 1
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    assert n > 6000 * 6  # 1 kHz sensors, clock and efforts
    assert counts["/servo/setpoint"] == 1200 and counts["/servo/law"] == 1  # as the graph's
    from_bag, _, _ = report(bag)
    for key in ("trigger", "t_judge", "t_start", "steps_after_judge", "fell"):
        assert from_bag[key] == result[key], key
