"""The node graph as five processes (lockstep and realtime), against the one-process run."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hrp2_suspension.graph import LAYOUTS, run_graph
from hrp2_suspension.lifecycle import node_pids
from hrp2_suspension.loop import ClosedLoop
from hrp2_suspension.nodes.common import CPU_LATENCY_DEVICE
from hrp2_suspension.ros_env import default_ros_env
from hrp2_suspension.sim.scenarios import ScenarioOptions
from hrp2_suspension.spec import RunSpec

CLI = [sys.executable, "-m", "hrp2_suspension.cli"]


@pytest.fixture(scope="module")
def obstacle_pair() -> tuple[dict, dict, object, object]:
    spec = RunSpec(scenario="obstacle", speed_kmh=1.35, duration=7.5)
    loop = ClosedLoop(spec)
    in_process = loop.run()
    graph = run_graph(spec, "lockstep")  # the default: all five nodes in one process
    assert graph["exit_codes"].keys() == {
        "mujoco_bridge+joint_servo+pattern_generator+motion_suspension+stabilizer"}
    return in_process, graph, loop.log, graph.log


def test_lockstep_obstacle_matches_the_one_process_run(obstacle_pair) -> None:
    one, graph, log1, log2 = obstacle_pair
    assert graph["mode"] == "lockstep"
    assert graph["suspended"] is True and graph["trigger"] == "posture"
    assert graph["fell"] is False and graph["steps_after_judge"] <= 1
    assert graph["trigger"] == one["trigger"]
    assert graph["fell"] == one["fell"]
    assert graph["steps_after_judge"] == one["steps_after_judge"]
    # what docs/architecture.md states: the same trigger, t_judge and t_s, the CoM within
    # 10 um at every tick
    assert graph["t_judge"] == pytest.approx(one["t_judge"], abs=1e-9)
    assert graph["t_start"] == pytest.approx(one["t_start"], abs=1e-9)
    com1, com2 = np.asarray(log1.com), np.asarray(log2.com)
    assert com1.shape == com2.shape
    assert float(np.max(np.abs(com1 - com2))) < 1e-5


def test_jvrc1_on_the_lockstep_graph_is_its_one_process_run() -> None:
    """A robot from its URDF, the five nodes in one process in lockstep: the same walk as the
    one-process loop (the CoM within 10 um at every tick), never judged."""
    spec = RunSpec(scenario="walk", speed_kmh=1.35, duration=5.0, seed=3, robot="jvrc1")
    loop = ClosedLoop(spec)
    one = loop.run()
    graph = run_graph(spec, "lockstep")
    assert graph["robot"] == one["robot"] == "jvrc1"
    assert not graph["fell"] and not graph["suspended"] and graph["steps"] == one["steps"] >= 2
    com1, com2 = np.asarray(loop.log.com), np.asarray(graph.log.com)
    assert com1.shape == com2.shape
    assert float(np.max(np.abs(com1 - com2))) < 1e-5


@pytest.mark.parametrize(("layout", "processes"), [
    ("composed", {"mujoco_bridge+joint_servo", "pattern_generator+motion_suspension+stabilizer"}),
    ("separate", {"mujoco_bridge", "pattern_generator", "motion_suspension", "stabilizer",
                  "joint_servo"}),
    ("realtime", {"mujoco_bridge+joint_servo+pattern_generator+motion_suspension+stabilizer"}),
])
def test_every_process_layout_matches_the_one_process_run(obstacle_pair, layout,
                                                          processes) -> None:
    """The two-process layout (sensors, references and commands on topics between the
    hardware side and the controllers), one process per node (everything on topics) and the
    realtime run of the single-process default (each tick inside its step, on the wall clock)
    all equal the one-process run."""
    one, _, log1, _ = obstacle_pair
    mode = "realtime" if layout == "realtime" else "lockstep"
    graph = run_graph(RunSpec(scenario="obstacle", speed_kmh=1.35, duration=7.5), mode,
                      layout="single" if layout == "realtime" else layout)
    assert graph["exit_codes"].keys() == processes
    # the 5 ms nodes apart from the bridge read a tick's samples in one message
    # (wire.bundle); beside it, by a call
    bundled = "sensors from sensors/tick" in graph.node_logs["motion_suspension"]
    assert bundled == (layout != "realtime")
    for key in ("trigger", "t_judge", "t_start", "steps_after_judge", "fell", "steps"):
        assert graph[key] == one[key], key
    com1, com2 = np.asarray(log1.com), np.asarray(graph.log.com)
    assert com1.shape == com2.shape
    assert float(np.max(np.abs(com1 - com2))) < 1e-5


@pytest.fixture(scope="module")
def lost_references_run() -> tuple[dict, object]:
    spec = RunSpec(scenario="walk", speed_kmh=2.8, duration=5.8,
                   options=ScenarioOptions(fault="ref_drop", fault_at=5.3))
    loop = ClosedLoop(spec)
    return spec, loop.run(), loop.log


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_lost_references_equal_the_one_process_run(lost_references_run, mode: str) -> None:
    """ref_drop at 2.8 km/h, all five in one loop, equals the one-process run, the judge's
    status of every tick too. Realtime: the judge runs the ticks of the lost references at
    their instants (it had waited 10 ms for each, the servo held without a command and its
    braking hit the floor: judged by an impact, 5 ms after the fault). Lockstep: the status of
    a lost reference's tick is its own (it showed the next tick's, built after that tick ran
    inside the handing on of its output)."""
    spec, one, log1 = lost_references_run
    graph = run_graph(spec, mode)
    assert one["trigger"] == "reference" and one["fell"] is False
    for key in ("trigger", "t_judge", "t_start", "steps_after_judge", "fell", "steps"):
        assert graph[key] == one[key], key
    log2 = graph.log
    com1, com2 = np.asarray(log1.com), np.asarray(log2.com)
    assert com1.shape == com2.shape
    assert float(np.max(np.abs(com1 - com2))) < 1e-5
    assert log2.state == log1.state
    for source, values in log1.value.items():  # the first tick's servo error comes later
        assert np.array_equal(log2.value[source][1:], values[1:], equal_nan=True), source


def test_graph_log_is_complete_for_the_pictures(obstacle_pair) -> None:
    _, graph, _, log = obstacle_pair
    assert len(log.zmp_ref) == len(log.t) == len(log.sflag)
    assert any(log.sflag) and any(log.jflag["posture"])
    assert np.isfinite(np.asarray(log.zmp_ref)[:-1]).all()


def test_operator_stop_through_the_service() -> None:
    domain = os.environ["ROS_DOMAIN_ID"]
    # 4 s of sim after the request: at 4.7x real time (a fast host) 1.6 s of sim was 0.35 s of
    # wall, and the stop (at the next Aflag instant) had not started when the run ended
    spec = RunSpec(scenario="operator", speed_kmh=1.35, duration=9.0,
                   options=ScenarioOptions(stop_at=4.9))
    result = run_graph(spec, "lockstep")
    assert result["trigger"] == "operator"
    assert result["suspended"] is True and result["fell"] is False
    assert result["steps_after_judge"] <= 1
    assert result["t_judge"] >= 4.9 - 1e-9
    assert node_pids(domain) == []  # nothing left behind


# realtime, a step started more than 1 ms after its instant is late. What this 2-core shared
# machine gave in 2 s walks: 0-5 late starts of 2000 (one process, load 1-12) and 5-138 (five
# processes); a pacer that wakes 2 ms after each instant (broken on purpose) 1686 and 1560, one
# that does not wait 0 late but 2.05x real time. The hypervisor's stolen time makes steps late
# too, up to 1.8 per stolen ms (docs/performance.md, "Deadlines"): those are allowed on top.
LATE_FRACTION = 0.2
LATE_PER_STOLEN_MS = 3.0


def _check_pacing(result: dict) -> None:
    """The realtime pacer kept the wall clock: no step ahead of it, few late."""
    steps = result["physics_steps"]
    late = result["late_start_steps"]
    assert result["deadline_misses"] == late + result["torque_missing_steps"]
    assert result["deadline_miss_ratio"] == pytest.approx(result["deadline_misses"] / steps)
    assert late <= LATE_FRACTION * steps + LATE_PER_STOLEN_MS * 1e3 * result["cpu_steal_s"], (
        late, result["cpu_steal_s"])
    # never ahead of the wall clock (the last step is taken at its instant, the run ends
    # after it); behind it only by the re-syncs of a stall (a 1 s stall in 2 s: 0.5)
    assert 0.5 <= result["real_time_factor"] <= 1.0


def test_realtime_mode_walks_and_counts_deadlines() -> None:
    # whether the robot keeps its balance in realtime mode depends on the machine's load (the
    # benchmark measures the deadline misses); the test checks the mode runs and reports them
    result = run_graph(RunSpec(scenario="walk", speed_kmh=1.35, duration=2.0), "realtime")
    assert result["mode"] == "realtime"
    # the process asked that idle CPUs poll (graph.REALTIME_CPU_LATENCY_US), where permitted
    granted = os.access(CPU_LATENCY_DEVICE, os.W_OK)
    assert result["scheduling"].endswith(
        "CPU latency <= 0 us" if granted else "CPU latency: the kernel's (0 us refused)")
    _check_pacing(result)
    # one process: the servo's torque comes by a call in the step, the controllers' command in
    # the step that carries their tick, whenever the step runs: none missing, none late
    assert result["torque_missing_steps"] == 0
    assert result["late_command_ticks"] == 0 and result["commands_after_their_step"] == 0
    # a missed deadline runs on the last torque (the settled stance's before the first): never
    # zero torque on every joint
    assert result["zero_torque_steps"] == 0
    if not result["fell"]:
        assert result["sim_time_s"] == pytest.approx(2.0, abs=0.01)
        # the hypervisor's stolen time, second by second, where the kernel reports it
        from hrp2_suspension.sim.realtime import StealMeter

        assert result["seconds_measured"] == (2 if StealMeter._read() is not None else 0)
    assert 0 <= result["seconds_with_cpu_steal"] <= result["seconds_measured"]
    assert result["cpu_steal_s"] >= 0.0
    assert 0 <= result["late_start_steps_in_seconds_with_steal"] <= result["late_start_steps"]
    # each step's own duration, the tick's steps apart (one in five); the last step ends the
    # run before its own is counted
    durations = result["step_duration_ms"]
    counted = durations["tick"]["steps"] + durations["other"]["steps"]
    assert counted == result["physics_steps"] - 1
    assert durations["tick"]["steps"] == counted // 5
    for d in durations.values():
        assert 0.0 < d["median"] <= d["p99"] <= d["max"]


def test_realtime_with_the_servo_apart_never_steps_without_its_torque() -> None:
    """One process per node on the wall clock: the bridge evaluates the servo's law from its
    setpoints on every step, so no step goes without the servo's torque (before, 637 of the
    first 735 steps did and the robot fell at 0.7 s); the ticks' commands are counted."""
    result = run_graph(RunSpec(scenario="walk", speed_kmh=1.35, duration=2.0), "realtime",
                       layout="separate")
    assert len(result["exit_codes"]) == 5 and set(result["exit_codes"].values()) == {0}
    assert result["physics_steps"] == 2000 or result["fell"]
    assert result["torque_missing_steps"] == 0
    assert result["zero_torque_steps"] == 0
    _check_pacing(result)
    # the driver counts the ticks it steps on the servo's setpoints: up to its damped hold,
    # which came at 0.08-0.16 s in every run here (docs/changelog.md: 0.08-0.62 s, the servo process
    # 75 ms behind its joint samples at the start), else to the end; measured 9-29 ticks late
    # (0.82-0.94 of those before the hold), no setpoint after its step
    held_at = result["watchdog"]["t"] if result["watchdog"] else result["sim_time_s"]
    driven = round(held_at / 0.005) + 1
    assert result["late_command_ticks"] <= driven
    assert result["late_command_ratio"] <= 1.0
    assert result["commands_after_their_step"] <= driven


def start_bringup(domain: str, log: Path, *options: str) -> subprocess.Popen:
    with open(log, "wb") as out:
        return subprocess.Popen(CLI + ["bringup", "--duration", "60", *options],
                                env=default_ros_env(domain_id=int(domain)), stdout=out,
                                stderr=subprocess.STDOUT)


def wait_for(proc: subprocess.Popen, log: Path, done: Callable[[str], bool],
             seconds: float) -> None:
    """Until ``done(the log so far)``; fails with the log if the process ends or time runs out."""
    deadline = time.monotonic() + seconds
    while not done(log.read_text()):
        assert proc.poll() is None, log.read_text()
        assert time.monotonic() < deadline, log.read_text()
        time.sleep(0.1)


def stop(proc: subprocess.Popen, sig: signal.Signals) -> int:
    """``sig`` to bringup and its exit code (SIGKILL if it has not ended in 30 s: no process
    outlives the test)."""
    proc.send_signal(sig)
    try:
        return proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise


def test_bringup_and_the_operator_terminal(tmp_path: Path) -> None:
    """`hrp2-suspension bringup` + `hrp2-suspension suspend` twice while walking, then Ctrl-C:
    the robot stops, the status names the operator, the second call changes nothing."""
    domain = str(int(os.environ["ROS_DOMAIN_ID"]) % 100 + 120)
    env = default_ros_env(domain_id=int(domain))
    log = tmp_path / "bringup.log"
    proc = start_bringup(domain, log)
    code = None
    try:
        wait_for(proc, log, lambda text: "graph connected" in text, 90)

        def walking(text: str) -> bool:  # the stand phase lasts 3 s
            times = re.findall(r"sim time ([0-9.]+) s", text)
            return bool(times) and float(times[-1]) >= 4.0

        wait_for(proc, log, walking, 90)
        first = subprocess.run(CLI + ["suspend"], env=env, capture_output=True, text=True,
                               timeout=60)
        second = subprocess.run(CLI + ["suspend"], env=env, capture_output=True, text=True,
                                timeout=60)
        assert first.returncode == 0 and "new stop request" in first.stdout, first
        assert second.returncode == 0 and "already latched" in second.stdout, second
        assert "first source operator" in second.stdout
        # stopped by the request
        wait_for(proc, log, lambda text: "state stopped, trigger operator" in text, 60)
    finally:
        code = stop(proc, signal.SIGINT)
    assert code == 0, log.read_text()
    assert node_pids(domain) == []


def test_sigterm_stops_bringup_and_every_node(tmp_path: Path) -> None:
    """SIGTERM (systemd, `docker stop`) while the nodes are still starting: bringup stops every
    child and exits 0; no node process is left."""
    domain = str(int(os.environ["ROS_DOMAIN_ID"]) % 50 + 50)
    log = tmp_path / "bringup.log"
    proc = start_bringup(domain, log)
    try:
        wait_for(proc, log, lambda text: "[bringup] pids" in text, 60)
        assert len(node_pids(domain)) == len(LAYOUTS["single"])
    finally:
        code = stop(proc, signal.SIGTERM)
    assert code == 0, log.read_text()
    assert node_pids(domain) == []


def test_children_that_outlive_their_grace_are_asked_for_stacks_together(tmp_path) -> None:
    """graph.stop_children: the children still running after the grace all get SIGUSR1 at
    once, then SIGKILL after one STACKS_S for them all. One after the other, five stuck
    children took 3 + 5 x 0.5 s, past the 5 s a stop may take."""
    from hrp2_suspension.graph import STACKS_S, Child, stop_children

    stubborn = ("import signal, sys, time\n"
                "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
                "def stacks(*_):\n"
                "    with open(sys.argv[1], 'a') as f:\n"
                "        f.write(f'{time.monotonic()}\\n')\n"
                "signal.signal(signal.SIGUSR1, stacks)\n"
                "open(sys.argv[1] + '.ready', 'w').close()\n"
                "while True:\n"
                "    time.sleep(0.01)\n")
    children = []
    for k in range(4):
        mark = tmp_path / f"usr1_{k}"
        proc = subprocess.Popen([sys.executable, "-c", stubborn, str(mark)])
        children.append(Child(f"stuck{k}", proc, Path(os.devnull)))
    try:
        for k in range(4):
            deadline = time.monotonic() + 20.0
            while not (tmp_path / f"usr1_{k}.ready").exists():
                assert time.monotonic() < deadline, "a stub child did not start"
                time.sleep(0.02)
        codes = stop_children(children, grace=0.2)
    finally:
        for c in children:
            if c.process.poll() is None:
                c.process.kill()
                c.process.wait()
    assert codes == {f"stuck{k}": -signal.SIGKILL for k in range(4)}
    stamps = [float((tmp_path / f"usr1_{k}").read_text().split()[0]) for k in range(4)]
    # together: within a fraction of STACKS_S (one after the other they were 0.5 s apart)
    assert max(stamps) - min(stamps) < 0.5 * STACKS_S


def test_one_process_per_node_takes_the_scheduling_of_realtime_yaml(tmp_path) -> None:
    """``run --processes separate`` schedules each node as README's ``ros2 run`` lines do
    (config/realtime.yaml, one priority for all five; a --config folder's own file first);
    the layouts with a hardware process put its loop above the controllers."""
    from hrp2_suspension.graph import REALTIME_PRIORITY, config_dir, realtime_scheduling

    shipped = realtime_scheduling("stabilizer", "separate", config_dir())
    assert shipped == {"realtime_priority": "80", "cpu_latency_us": "0"}
    assert realtime_scheduling("mujoco_bridge", "separate", tmp_path) == shipped  # no file: ours
    (tmp_path / "realtime.yaml").write_text(
        "/**:\n  ros__parameters:\n    realtime_priority: 60\n    cpu_latency_us: 10\n")
    assert realtime_scheduling("joint_servo", "separate", tmp_path) == {
        "realtime_priority": "60", "cpu_latency_us": "10"}
    for layout in ("single", "composed"):
        assert realtime_scheduling("mujoco_bridge", layout, tmp_path)["realtime_priority"] == str(
            REALTIME_PRIORITY["mujoco_bridge"])
    assert REALTIME_PRIORITY["mujoco_bridge"] > REALTIME_PRIORITY["stabilizer"]
