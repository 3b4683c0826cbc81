"""The node graph as five processes (lockstep and realtime), against the one-process run."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from hrp2_suspension.graph import LAYOUTS, run_graph
from hrp2_suspension.lifecycle import node_pids
from hrp2_suspension.loop import ClosedLoop
from hrp2_suspension.sim.scenarios import ScenarioOptions
from hrp2_suspension.spec import RunSpec


@pytest.fixture(scope="module")
def obstacle_pair() -> tuple[dict, dict, object, object]:
    spec = RunSpec(scenario="obstacle", speed_kmh=1.35, duration=7.5)
    loop = ClosedLoop(spec)
    in_process = loop.run()
    graph = run_graph(spec, "lockstep")  # composed: the bridge and the servo in one process
    assert graph["exit_codes"].keys() == {"mujoco_bridge+joint_servo", "pattern_generator",
                                          "motion_suspension", "stabilizer"}
    return in_process, graph, loop.log, graph.log


def test_lockstep_obstacle_matches_the_one_process_run(obstacle_pair) -> None:
    one, graph, log1, log2 = obstacle_pair
    assert graph["mode"] == "lockstep"
    assert graph["suspended"] is True and graph["trigger"] == "posture"
    assert graph["fell"] is False and graph["steps_after_judge"] <= 1
    assert graph["trigger"] == one["trigger"]
    assert graph["fell"] == one["fell"]
    assert graph["steps_after_judge"] == one["steps_after_judge"]
    # what README states: the same trigger, t_judge and t_s, the CoM within 10 um at every tick
    assert graph["t_judge"] == pytest.approx(one["t_judge"], abs=1e-9)
    assert graph["t_start"] == pytest.approx(one["t_start"], abs=1e-9)
    com1, com2 = np.asarray(log1.com), np.asarray(log2.com)
    assert com1.shape == com2.shape
    assert float(np.max(np.abs(com1 - com2))) < 1e-5


def test_one_process_per_node_matches_the_one_process_run(obstacle_pair) -> None:
    """The separate layout (the servo's torque over servo/effort_command) equals the one-process
    run as the composed default does."""
    one, _, log1, _ = obstacle_pair
    graph = run_graph(RunSpec(scenario="obstacle", speed_kmh=1.35, duration=7.5), "lockstep",
                      layout="separate")
    assert graph["exit_codes"].keys() == {"mujoco_bridge", "pattern_generator",
                                          "motion_suspension", "stabilizer", "joint_servo"}
    for key in ("trigger", "t_judge", "t_start", "steps_after_judge", "fell", "steps"):
        assert graph[key] == one[key], key
    com1, com2 = np.asarray(log1.com), np.asarray(graph.log.com)
    assert com1.shape == com2.shape
    assert float(np.max(np.abs(com1 - com2))) < 1e-5


def test_graph_log_is_complete_for_the_pictures(obstacle_pair) -> None:
    _, graph, _, log = obstacle_pair
    assert len(log.zmp_ref) == len(log.t) == len(log.sflag)
    assert any(log.sflag) and any(log.jflag["posture"])
    assert np.isfinite(np.asarray(log.zmp_ref)[:-1]).all()


def test_operator_stop_through_the_service() -> None:
    domain = os.environ["ROS_DOMAIN_ID"]
    spec = RunSpec(scenario="operator", speed_kmh=1.35, duration=6.5,
                   options=ScenarioOptions(stop_at=4.9))
    result = run_graph(spec, "lockstep")
    assert result["trigger"] == "operator"
    assert result["suspended"] is True and result["fell"] is False
    assert result["steps_after_judge"] <= 1
    assert result["t_judge"] >= 4.9 - 1e-9
    assert node_pids(domain) == []  # nothing left behind


def test_realtime_mode_walks_and_counts_deadlines() -> None:
    # whether the robot keeps its balance in realtime mode depends on the machine's load (the
    # benchmark measures the deadline misses); the test checks the mode runs and reports them
    result = run_graph(RunSpec(scenario="walk", speed_kmh=1.35, duration=2.0), "realtime")
    assert result["mode"] == "realtime"
    assert 0.0 <= result["deadline_miss_ratio"] <= 1.0
    assert 0 <= result["deadline_misses"] <= 2000
    # a missed deadline runs on the last torque (the settled stance's before the first): never
    # zero torque on every joint
    assert result["zero_torque_steps"] == 0
    if not result["fell"]:
        assert result["sim_time_s"] == pytest.approx(2.0, abs=0.01)


def test_bringup_and_the_operator_terminal(tmp_path: Path) -> None:
    """`hrp2-suspension bringup` + `hrp2-suspension suspend` twice while walking, then Ctrl-C:
    the robot stops, the status names the operator, the second call changes nothing."""
    import signal
    import subprocess
    import sys
    import time

    from hrp2_suspension.ros_env import default_ros_env

    domain = str(int(os.environ["ROS_DOMAIN_ID"]) % 100 + 120)
    env = default_ros_env(domain_id=int(domain))
    cli = [sys.executable, "-m", "hrp2_suspension.cli"]
    log = tmp_path / "bringup.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(cli + ["bringup", "--duration", "60"], env=env, stdout=out,
                                stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 90
        while "graph connected" not in log.read_text():
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.5)
        import re

        def sim_time() -> float:
            times = re.findall(r"sim time ([0-9.]+) s", log.read_text())
            return float(times[-1]) if times else 0.0

        while sim_time() < 4.0:  # walking (the stand phase lasts 3 s)
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.5)
        first = subprocess.run(cli + ["suspend"], env=env, capture_output=True, text=True,
                               timeout=60)
        second = subprocess.run(cli + ["suspend"], env=env, capture_output=True, text=True,
                                timeout=60)
        assert first.returncode == 0 and "new stop request" in first.stdout, first
        assert second.returncode == 0 and "already latched" in second.stdout, second
        assert "first source operator" in second.stdout
        deadline = time.monotonic() + 60
        while "state stopped, trigger operator" not in log.read_text():  # stopped by the request
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.5)
    finally:
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=30)
    assert code == 0, log.read_text()
    assert node_pids(domain) == []


def test_sigterm_stops_bringup_and_every_node(tmp_path: Path) -> None:
    """SIGTERM (systemd, `docker stop`) while the nodes are still starting: bringup stops every
    child and exits 0; no node process is left."""
    import signal
    import subprocess
    import sys
    import time

    from hrp2_suspension.ros_env import default_ros_env

    domain = str(int(os.environ["ROS_DOMAIN_ID"]) % 50 + 50)
    log = tmp_path / "bringup.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "hrp2_suspension.cli", "bringup", "--duration", "60"],
            env=default_ros_env(domain_id=int(domain)), stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while "[bringup] pids" not in log.read_text():
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        assert len(node_pids(domain)) == len(LAYOUTS["composed"])
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0, log.read_text()
    assert node_pids(domain) == []
