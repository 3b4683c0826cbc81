"""Parameters set on a running node: live ones take effect from the next tick, the rest are
refused, and a bad value changes nothing (core, nodes in process, the graph)."""

from __future__ import annotations

import os
import re
import signal
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.signals import SignalHandlerOptions

from hrp2_suspension.core.errors import ParameterError
from hrp2_suspension.core.robot import RobotModel
from hrp2_suspension.core.servo import JointServo
from hrp2_suspension.core.suspension import SuspensionConfig
from hrp2_suspension.core.units import MotionSuspensionUnit
from hrp2_suspension.lifecycle import node_pids
from hrp2_suspension.nodes.joint_servo import JointServoNode
from hrp2_suspension.nodes.motion_suspension import MotionSuspensionNode
from hrp2_suspension.nodes.stabilizer import StabilizerNode
from hrp2_suspension.params import NODE_PARAMS, settings_from_config
from hrp2_suspension.wire.convert import stamp_ns, status_values

DOMAIN = int(os.environ.get("ROS_DOMAIN_ID", "0")) % 30 + 170  # and + 30 (Fast DDS: <= 232)
# the ticks from the first tick that uses a posture threshold of 0.004 rad to the judgement of
# the 1.35 km/h walk (eqs 3-4, count_max 4): computed from the one-process 60 s walk's phi_err
# (the lockstep graph's equals it), the counter starting from 0 at each tick after 4 s, the
# Jflag latched 3 ticks after it at 90 % of them and at most 23 ticks after (phi_err is below
# 0.004 rad at 7 % of the ticks); a threshold taking effect later, or a slower count, is later
JUDGED_WITHIN_TICKS = 23


# ------------------------------------------------------------------------------ core
def test_servo_gains_change_the_next_torque() -> None:
    config = settings_from_config().servo
    servo = JointServo(config, np.zeros(12))
    q, dq = np.full(12, -0.01), np.zeros(12)
    before = servo.step(q, dq).copy()
    servo.set_gains(tuple(2.0 * k for k in config.kp), config.kd)
    after = servo.step(q, dq)
    unsaturated = ~servo.saturated
    assert unsaturated.any()
    assert np.allclose(after[unsaturated], 2.0 * before[unsaturated])


def test_t_e_is_fixed_once_the_stop_began() -> None:
    s = settings_from_config()
    unit = MotionSuspensionUnit(RobotModel(), s.judge, s.judge_kalman, s.suspension, 0.8, 0.005)
    unit.reconfigure(s.judge, SuspensionConfig(t_e=0.5))  # before a stop: taken
    assert unit.system.strategy.t_e == 0.5
    unit.system.judge.state.t_s = 4.2  # the stop has begun
    with pytest.raises(ParameterError, match="suspension.t_e"):
        unit.reconfigure(s.judge, SuspensionConfig(t_e=0.9))
    assert unit.system.strategy.t_e == 0.5


def test_every_live_parameter_is_one_a_node_applies() -> None:
    """What docs/parameters.md says is live: the judge, T_e, alpha, the strategy and the gate, the
    stabilizer's gains and limits, the servo's PD gains; nothing of the bridge or the pattern
    generator."""
    live = {node: {p.name for p in specs if not p.read_only} for node, specs in
            NODE_PARAMS.items()}
    assert live["mujoco_bridge"] == set() and live["pattern_generator"] == set()
    assert live["joint_servo"] == {"kp", "kd"}
    assert live["motion_suspension"] == {n for n in live["motion_suspension"]
                                         if n.startswith(("judge.", "suspension."))}
    assert {"judge.posture_threshold", "suspension.t_e"} <= live["motion_suspension"]
    assert {"suspension.strategy", "suspension.gate"} <= live["motion_suspension"]
    assert {"k_zmp", "damping_gain"} <= live["stabilizer"] and "dt" not in live["stabilizer"]


# ------------------------------------------------------------------------------ nodes in process
@pytest.fixture
def session():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN, signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor(context=ctx)
    nodes = []

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node

    def spin_until(done, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            assert time.monotonic() < deadline, "timed out"
            executor.spin_once(timeout_sec=0.05)

    try:
        yield ctx, add, spin_until
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)


def _set(client: AsyncParameterClient, spin_until, name: str, value) -> tuple[bool, str]:
    future = client.set_parameters([Parameter(name, value=value)])
    spin_until(future.done)
    (result,) = future.result().results
    return result.successful, result.reason


def test_parameter_client_sets_live_values_and_is_refused_the_rest(session) -> None:
    ctx, add, spin_until = session
    judge = add(MotionSuspensionNode(context=ctx))
    stabilizer = add(StabilizerNode(context=ctx))
    servo = add(JointServoNode(context=ctx))
    client_node = add(rclpy.create_node("test_params", context=ctx))
    clients = {n.get_name(): AsyncParameterClient(client_node, n.get_name())
               for n in (judge, stabilizer, servo)}
    spin_until(lambda: all(c.services_are_ready() for c in clients.values()))
    ms = clients["motion_suspension"]

    ok, why = _set(ms, spin_until, "judge.posture_threshold", 0.004)
    assert ok, why
    assert judge.unit.system.judge.config.posture_threshold == 0.004
    assert judge.get_parameter("judge.posture_threshold").value == 0.004
    ok, why = _set(ms, spin_until, "suspension.t_e", 0.5)
    assert ok and judge.unit.system.strategy.t_e == 0.5, why

    # out of range, a rule of the core (count >= 1), a read-only one: refused, nothing changed
    # (rclpy's range check comes first; the bound of an exclusive minimum is ours)
    for name, value, reason in [("judge.posture_threshold", -1.0, "out of range"),
                                ("judge.posture_threshold", 0.0, "not above the minimum"),
                                ("judge.posture_count_max", 0, "judge.posture_count_max"),
                                ("dt", 0.01, "read-only"),
                                ("suspension.strategy", "x", "unknown stop strategy 'x'")]:
        ok, why = _set(ms, spin_until, name, value)
        assert not ok and reason in why, (name, why)
    assert judge.unit.system.judge.config.posture_threshold == 0.004
    assert judge.get_parameter("judge.posture_threshold").value == 0.004
    assert judge.settings.pattern.dt == 0.005
    assert judge.unit.system.strategy.name == "linear_deceleration"
    ok, why = _set(ms, spin_until, "suspension.strategy", "capture_point")
    assert ok and judge.unit.system.strategy.name == "capture_point", why

    ok, why = _set(clients["stabilizer"], spin_until, "k_zmp", -0.5)
    assert ok and stabilizer.unit.stabilizer.config.k_zmp == -0.5, why
    ok, why = _set(clients["stabilizer"], spin_until, "k_zmp", 0.5)  # must be <= 0
    assert not ok and "k_zmp out of range" in why
    kp = [4000.0] * 12
    ok, why = _set(clients["joint_servo"], spin_until, "kp", kp)
    assert ok and servo.servo.kp.tolist() == kp, why
    ok, why = _set(clients["joint_servo"], spin_until, "torque_limit", [10.0] * 12)
    assert not ok and "read-only" in why

    # the change appears in the judge's status
    fields = judge.changed_parameters
    assert fields == {"judge.posture_threshold": 0.004, "suspension.t_e": 0.5,
                      "suspension.strategy": "capture_point"}


# ------------------------------------------------------------------------------ the graph
def test_a_lower_posture_threshold_set_mid_walk_judges_the_walk(tmp_path) -> None:
    """`bringup` walks 60 s unjudged at 1.35 km/h; the posture threshold set by a parameter
    client at 4 s of sim time judges it by posture within JUDGED_WITHIN_TICKS ticks of the
    first tick that used it, and the status carries the new value."""
    from test_graph import start_bringup, stop, wait_for

    domain = DOMAIN + 30
    log = tmp_path / "bringup.log"
    proc = start_bringup(str(domain), log)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("test_operator_params", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    statuses: list[tuple[float, dict[str, str]]] = []  # (the tick's sim time, its values)
    from diagnostic_msgs.msg import DiagnosticArray

    from hrp2_suspension.wire import topics
    from hrp2_suspension.wire.qos import subscription

    subscription(node, DiagnosticArray, topics.STATUS,
                 lambda msg: statuses.append((stamp_ns(msg.header.stamp) * 1e-9,
                                              status_values(msg))))
    try:
        wait_for(proc, log, lambda text: "graph connected" in text, 90)

        def sim_time(text: str) -> float:
            times = re.findall(r"sim time ([0-9.]+) s", text)
            return float(times[-1]) if times else 0.0

        wait_for(proc, log, lambda text: sim_time(text) >= 4.0, 90)
        assert "trigger posture" not in log.read_text()
        client = AsyncParameterClient(node, "motion_suspension")
        assert client.wait_for_services(timeout_sec=30.0)

        def spin_until(done, timeout: float = 30.0) -> None:
            deadline = time.monotonic() + timeout
            while not done():
                assert time.monotonic() < deadline
                executor.spin_once(timeout_sec=0.05)

        ok, why = _set(client, spin_until, "judge.posture_threshold", -0.1)
        assert not ok and "judge.posture_threshold" in why
        asked_after = statuses[-1][0] if statuses else 0.0  # a tick before the request
        ok, why = _set(client, spin_until, "judge.posture_threshold", 0.004)
        assert ok, why
        spin_until(lambda: any(v.get("trigger") == "posture" for _, v in statuses), 90)
        judged = next(v for _, v in statuses if v.get("trigger") == "posture")
        assert judged["param.judge.posture_threshold"] == "0.004"
        # the first tick that used it came after the request, the judgement within
        # JUDGED_WITHIN_TICKS ticks of it
        applied = next(t for t, v in statuses if v.get("param.judge.posture_threshold") == "0.004")
        assert asked_after < applied
        t_judge = float(judged["t_judge"])
        assert applied <= t_judge <= applied + JUDGED_WITHIN_TICKS * 0.005 + 1e-9, (
            applied, t_judge)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        code = stop(proc, signal.SIGTERM)
    assert code == 0, log.read_text()
    assert node_pids(str(domain)) == []


def test_bringup_params_file_is_checked_and_given_to_every_node(tmp_path, capsys) -> None:
    """`bringup --params-file` (the launch file's params_file:=): a bad value exits 2 naming
    it before anything starts; a good file goes to each node after its own YAML."""
    from pathlib import Path

    from hrp2_suspension.cli import main
    from hrp2_suspension.graph import config_dir, node_args
    from hrp2_suspension.spec import RunSpec

    bad = tmp_path / "bad.yaml"
    bad.write_text("motion_suspension:\n  ros__parameters:\n    judge:\n"
                   "      posture_threshold: -1.0\n")
    assert main(["bringup", "--params-file", str(bad)]) == 2
    assert "motion_suspension.judge.posture_threshold" in capsys.readouterr().err
    assert main(["bringup", "--params-file", str(tmp_path / "none.yaml")]) == 2
    good = tmp_path / "good.yaml"
    args = node_args("stabilizer", RunSpec(), "lockstep", config_dir(), params_file=good)
    files = [args[i + 1] for i, a in enumerate(args) if a == "--params-file"]
    assert files == [str(config_dir() / "stabilizer.yaml"), str(good)]
    assert Path(files[0]).is_file()
    # and where it reads the other nodes' values (params.table.CONFIG_DIR, PARAMS_FILE): the
    # same files
    assert f"config_dir:={config_dir()}" in args and f"params_file:={good}" in args
