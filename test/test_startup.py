"""The five node executables started by hand, as a lab starts them: five processes, in a
shuffled order, seconds apart, each with nothing on its command line but parameter files,
``use_sim_time`` and the mode (docs/running.md, "The five nodes one by one"). The bridge's
start-up gate (hrp2_suspension/startup.py) holds the robot until the last one is up; the run
walks in real time, the operator stops it through the real service
(``motion_suspension/suspend``, std_srvs/Trigger), and every process ends cleanly on SIGINT or
SIGTERM. A node that never comes is a
clear error naming it."""

from __future__ import annotations

import json
import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hrp2_suspension.lifecycle import PARENT_ENV, node_pids
from hrp2_suspension.params.table import NODES
from hrp2_suspension.ros_env import default_ros_env

BIN = Path(sys.executable).parent
CONFIG = Path(__file__).resolve().parent.parent / "config"
GAP_S = 1.0  # between two nodes' starts
STOP_AT_S = 5.0  # sim s: the operator's request
# a domain per test (50-57: not bringup's 42, nor test_wheel's 30-37): a SIGKILLed node of
# one test stays discovered until its lease runs out, and the next test's bridge would count
# it as up
_DOMAINS = iter(range(50, 58))


def _params(tmp: Path, run: dict, bridge: dict) -> Path:
    path = tmp / "run.yaml"
    lines = ["/**:", "  ros__parameters:", f"    run_spec: '{json.dumps(run)}'",
             "mujoco_bridge:", "  ros__parameters:"]
    lines += [f"    {key}: {value}" for key, value in bridge.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


class ByHand:
    """The node processes of one test; every one is gone when the ``with`` ends."""

    def __init__(self, tmp: Path, mode: str) -> None:
        self.tmp = tmp
        self.mode = mode
        self.env = default_ros_env(domain_id=next(_DOMAINS))
        self.env[PARENT_ENV] = str(os.getpid())  # no node outlives this test (PDEATHSIG)
        self.env["ROS_LOG_DIR"] = str(tmp / "ros_log")
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, params: Path) -> None:
        realtime = (["--params-file", str(CONFIG / "realtime.yaml")]
                    if self.mode == "realtime" else [])
        cmd = [str(BIN / name), "--ros-args", "--params-file", str(CONFIG / f"{name}.yaml"),
               *realtime, "--params-file", str(params), "-p", "use_sim_time:=true",
               "-p", f"mode:={self.mode}"]
        log = open(self.tmp / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
        self.procs[name] = subprocess.Popen(cmd, env=self.env, stdout=log,
                                            stderr=subprocess.STDOUT, start_new_session=True)
        log.close()

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text(errors="replace")

    def wait_for(self, name: str, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.log(name):
            assert time.monotonic() < deadline, f"{name} never logged {text!r}:\n{self.log(name)}"
            assert self.procs[name].poll() is None, f"{name} ended:\n{self.log(name)}"
            time.sleep(0.05)

    def stop(self, sig: int, timeout: float = 15.0) -> dict[str, int | None]:
        """Send ``sig`` to every node still running; their exit codes."""
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(sig)
        codes = {}
        for name, p in self.procs.items():
            try:
                codes[name] = p.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                codes[name] = None
        return codes

    def __enter__(self) -> ByHand:
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)


@pytest.mark.parametrize("mode, sig", [("lockstep", signal.SIGINT),
                                       ("realtime", signal.SIGTERM)],
                         ids=["lockstep-SIGINT", "realtime-SIGTERM"])
def test_five_processes_by_hand_walk_and_stop_by_the_service(tmp_path: Path, mode: str,
                                                             sig: int) -> None:
    """The operator's terminal is up before the walk: a DDS participant that joins the domain
    during a realtime walk makes every node process its discovery, and once (a terminal
    started at 9 s) the walk was judged by the posture source as the terminal came up.

    Realtime, what the walk's timing gives on a loaded 2-core machine is a bench's to measure
    (docs/performance.md, "One process per node": a false stop by another source before the
    operator's in some runs), so the realtime case checks the start, the wall clock, the
    service and the stop, and lockstep, which is exact, checks the operator's stop to the
    step."""
    from std_srvs.srv import Trigger

    from hrp2_suspension.graph import _sim_time_watch, close_session, ros_session
    from hrp2_suspension.wire import topics

    result = tmp_path / "result.json"
    params = _params(tmp_path, {"scenario": "walk", "duration": 12.0},
                     {"result_path": str(result)})
    order = list(NODES)
    random.Random(sig).shuffle(order)  # another order for each case
    with ByHand(tmp_path, mode) as graph:
        session = ros_session(graph.env, "test_operator_terminal")
        _, _, terminal, executor = session
        try:
            stop = terminal.create_client(Trigger, topics.SUSPEND_SERVICE)
            sim = {"t": 0.0}
            _sim_time_watch(terminal, sim, mode == "realtime")  # /clock
            for name in order:
                graph.start(name, params)
                time.sleep(GAP_S)
            deadline = time.monotonic() + 30.0
            while not stop.service_is_ready():
                assert time.monotonic() < deadline, graph.log("motion_suspension")
                executor.spin_once(timeout_sec=0.1)
            graph.wait_for("mujoco_bridge", f"graph connected; {mode} run of 12.0 s", 30.0)
            connected = time.monotonic()
            while sim["t"] < STOP_AT_S:  # into the walk (it walks from 3 s)
                assert time.monotonic() < connected + 30.0, sim
                executor.spin_once(timeout_sec=0.01)
            answer = stop.call_async(Trigger.Request())
            while not answer.done():
                assert time.monotonic() < connected + 20.0, "no answer to the stop request"
                executor.spin_once(timeout_sec=0.1)
        finally:
            close_session(*session)
        assert answer.result().success, answer.result().message
        assert graph.procs["mujoco_bridge"].wait(timeout=60) == 0, graph.log("mujoco_bridge")
        if mode == "realtime":
            assert time.monotonic() - connected < 12.0 + 6.0  # on the wall clock, not slower
        # the bridge ended the run; the other four spin until they are told to stop
        codes = graph.stop(sig)
    assert codes == {name: 0 for name in NODES}, codes
    bridge_log = graph.log("mujoco_bridge")
    # it said what it waited for, by name, until the last node came
    if order[-1] != "mujoco_bridge":
        assert f"for {order[-1]}" in bridge_log or "every node is up" in bridge_log
    record = json.loads(result.read_text())
    assert record["fell"] is False and record["suspended"] is True
    assert record["steps_after_judge"] <= 1
    if mode == "realtime":
        assert record["real_time_factor"] == pytest.approx(1.0, abs=0.01)
        # the operator's, or a source that fired first (the bench counts those)
        assert record["trigger"] == "operator" or record["t_judge"] < STOP_AT_S + 0.5, record
        # a step lands before the operator's stop (another source may stop it before any)
        assert record["trigger"] != "operator" or record["steps"] >= 1, record
    else:
        assert "new stop request" in answer.result().message
        assert record["trigger"] == "operator", record
        assert record["steps"] >= 1  # it walked before the stop
        # the request at the terminal's view of /clock, answered within a few ticks
        assert STOP_AT_S <= record["t_judge"] <= STOP_AT_S + 0.5
        assert record["watchdog"] is None  # the servo answered throughout
    assert node_pids(graph.env["ROS_DOMAIN_ID"]) == []


def test_a_node_that_never_comes_is_an_error_naming_it(tmp_path: Path) -> None:
    params = _params(tmp_path, {"scenario": "walk", "duration": 8.0},
                     {"result_path": str(tmp_path / "result.json"), "startup_timeout": 3.0})
    with ByHand(tmp_path, "realtime") as graph:
        for name in NODES:
            if name != "joint_servo":
                graph.start(name, params)
        code = graph.procs["mujoco_bridge"].wait(timeout=60)
        codes = graph.stop(signal.SIGINT)
    bridge_log = graph.log("mujoco_bridge")
    assert code == 1, bridge_log
    assert "waiting 1 s (of 3) for joint_servo: joint_servo: not discovered" in bridge_log
    # its timer looks every 50 ms: on a loaded machine it gives up a little after 3 s
    assert re.search(r"start-up: gave up after 3\.\d s \(startup_timeout 3 s\), no step "
                     r"taken; still waiting for joint_servo:", bridge_log), bridge_log
    assert "graph connected" not in bridge_log
    assert not (tmp_path / "result.json").exists()  # nothing moved, nothing to report
    assert all(c == 0 for n, c in codes.items() if n != "mujoco_bridge"), codes
