"""The five node executables, one node in-process, and the message decoders of nodes/convert.py.

- processes: every node starts with its shipped YAML and stops cleanly on SIGINT; a YAML with an
  out-of-range value makes its node exit 2 naming the parameter, without a traceback;
- in-process (a fresh rclpy.Context per test): the motion_suspension stop service and its
  transient-local status;
- convert.py: round trips, rejections, and a fuzz of every decoder (only MessageError escapes).

Every ROS participant uses the loopback Fast DDS profile (conftest.py / default_ros_env) and a
domain id of this module's own.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, WrenchStamped
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from hrp2_suspension.core.gait import Phase
from hrp2_suspension.core.judge import JudgeState, Source, SourceState
from hrp2_suspension.core.pattern import PatternConfig, PatternGenerator
from hrp2_suspension.core.robot import SIDES, RobotModel
from hrp2_suspension.core.suspension import Eq13
from hrp2_suspension.core.types import FootWrench, References
from hrp2_suspension.nodes.motion_suspension import MotionSuspensionNode
from hrp2_suspension.nodes.mujoco_bridge import _check_status
from hrp2_suspension.params import ParameterError
from hrp2_suspension.ros_env import default_ros_env
from hrp2_suspension.run_setup import gait_parameters
from hrp2_suspension.spec import RunSpec
from hrp2_suspension.startup import ARM_AFTER, graph_needs
from hrp2_suspension.wire import convert, topics
from hrp2_suspension.wire.cdr import as_cdr, references_from_cdr, servo_error_cdr
from hrp2_suspension.wire.convert import MessageError
from hrp2_suspension.wire.convert import part_types as _part_types
from hrp2_suspension.wire.joints import joint_order
from hrp2_suspension.wire.qos import publisher, qos_for, subscription

JOINT_NAMES = joint_order().names  # the default robot's (hrp2c's file)
REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config"
NODES = ("mujoco_bridge", "pattern_generator", "motion_suspension", "stabilizer", "joint_servo")
RUN_SPEC = '{"duration": 5.0}'


def _domain(base: int) -> int:
    """A domain id of ours (150-199), never the session's default one (conftest.py)."""
    return base if str(base) != os.environ.get("ROS_DOMAIN_ID") else base + 1


DOMAIN_GRAPH = _domain(171)  # the five processes at once
DOMAIN_BAD = _domain(174)  # the bad-parameter processes
DOMAIN_IN_PROCESS = _domain(177)


# ---------------------------------------------------------------------------- processes
def node_command(name: str, params_file: Path, run_spec: str = RUN_SPEC) -> list[str]:
    """As graph.node_args of a process of its own: the module and its YAML."""
    return [sys.executable, "-m", f"hrp2_suspension.nodes.{name}", "--ros-args",
            "--params-file", str(params_file), "-p", f"run_spec:='{run_spec}'"]


class Proc:
    """One node process; stdout/stderr to files (no pipe to fill up)."""

    def __init__(self, name: str, params_file: Path, env: dict[str, str], logs: Path,
                 run_spec: str = RUN_SPEC) -> None:
        self.name = name
        self.out_path, self.err_path = logs / f"{name}.out", logs / f"{name}.err"
        with open(self.out_path, "wb") as out, open(self.err_path, "wb") as err:
            self.p = subprocess.Popen(node_command(name, params_file, run_spec), env=env,
                                      cwd=logs,
                                      stdin=subprocess.DEVNULL, stdout=out, stderr=err)

    def output(self) -> tuple[str, str]:
        return (self.out_path.read_text(errors="replace"),
                self.err_path.read_text(errors="replace"))

    def describe(self) -> str:
        out, err = self.output()
        return f"{self.name} (exit {self.p.poll()}):\n--- stdout\n{out}\n--- stderr\n{err}"

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait(timeout=10)


def _env(tmp_path: Path, domain: int) -> dict[str, str]:
    env = default_ros_env(domain_id=domain)
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(CONFIG / "fastdds_loopback.xml")
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _no_traceback(proc: Proc) -> None:
    out, err = proc.output()
    for marker in ("Traceback", "Error occurred at", "[FATAL]", "Exception in"):
        assert marker not in out + err, proc.describe()


# what each node creates last in its constructor: once the probe sees it, the node is built
_LAST_ENDPOINT = {
    "mujoco_bridge": ("sub", "/suspension/tick"),
    "pattern_generator": ("sub", "/clock"),
    "motion_suspension": ("srv", "/motion_suspension/suspend"),
    "stabilizer": ("pub", "/zmp"),
    "joint_servo": ("pub", "/servo/error"),
}


def _wait_constructed(procs: dict[str, Proc], domain: int, timeout: float) -> None:
    """Until every node's last endpoint is on the graph (a probe node on ``domain``)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    probe = rclpy.create_node("test_probe", context=ctx)
    lookups: dict[str, Callable] = {"sub": probe.get_subscriber_names_and_types_by_node,
                                    "pub": probe.get_publisher_names_and_types_by_node,
                                    "srv": probe.get_service_names_and_types_by_node}
    missing = set(procs)
    deadline = time.monotonic() + timeout
    try:
        while missing and time.monotonic() < deadline:
            for name in sorted(missing):
                dead = procs[name].p.poll() is not None
                assert not dead, f"died while starting: {procs[name].describe()}"
                kind, endpoint = _LAST_ENDPOINT[name]
                try:
                    names = {n for n, _ in lookups[kind](name, "/")}
                except Exception:  # not discovered yet
                    continue
                if endpoint in names:
                    missing.discard(name)
            time.sleep(0.2)
    finally:
        probe.destroy_node()
        rclpy.shutdown(context=ctx)
    assert not missing, f"not constructed in {timeout} s: {sorted(missing)}"


def _wait_for(predicate: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.1)
    return predicate()


def test_every_node_runs_and_exits_0_on_sigint(tmp_path) -> None:
    """All five at once (they form the graph and the bridge starts stepping): each is built,
    stays alive 3 s, and exits 0 within 10 s of SIGINT, printing no traceback."""
    env = _env(tmp_path, DOMAIN_GRAPH)
    procs: dict[str, Proc] = {}
    try:
        for name in NODES:
            # a run longer than the test: a 5 s walk ended in 2.8 s, before the 3 s alive
            procs[name] = Proc(name, CONFIG / f"{name}.yaml", env, tmp_path,
                               run_spec='{"duration": 60.0}')
        _wait_constructed(procs, DOMAIN_GRAPH, timeout=45.0)
        bridge = procs["mujoco_bridge"]
        # the graph meets: SIGINT then lands in a lockstep run, in the middle of callbacks
        assert _wait_for(lambda: "graph connected" in "".join(bridge.output()), 30.0), \
            bridge.describe()
        time.sleep(3.0)
        for proc in procs.values():
            assert proc.p.poll() is None, f"exited early: {proc.describe()}"
            _no_traceback(proc)
        t0 = time.monotonic()
        for proc in procs.values():
            proc.p.send_signal(signal.SIGINT)
        for proc in procs.values():
            try:
                proc.p.wait(timeout=max(0.1, t0 + 10.0 - time.monotonic()))
            except subprocess.TimeoutExpired:
                pytest.fail(f"still running 10 s after SIGINT: {proc.describe()}")
        for proc in procs.values():
            assert proc.p.returncode == 0, proc.describe()
            _no_traceback(proc)
    finally:
        for proc in procs.values():
            proc.kill()


def _yaml(name: str) -> dict:
    return yaml.safe_load((CONFIG / f"{name}.yaml").read_text())


def _bad(name: str, change: Callable[[dict], None]) -> dict:
    data = _yaml(name)
    change(data[name]["ros__parameters"])
    return data


# node -> (the bad YAML, what its error must name)
BAD_PARAMS = {
    "motion_suspension": (
        _bad("motion_suspension", lambda p: p["judge"].__setitem__("posture_count_max", -3)),
        "motion_suspension.judge.posture_count_max"),
    "joint_servo": (
        _bad("joint_servo", lambda p: p.__setitem__("kp", p["kp"][:11])), "joint_servo.kp"),
    "stabilizer": (
        _bad("stabilizer", lambda p: p.__setitem__("damping_gain", 0.0)),
        "stabilizer.damping_gain"),
    "mujoco_bridge": (
        _bad("mujoco_bridge", lambda p: p["noise"].__setitem__("gyro", 2.0)),
        "mujoco_bridge.noise.gyro"),
    "pattern_generator": (
        _bad("pattern_generator", lambda p: p.__setitem__("speed_kmh", 7.5)),
        "pattern_generator.speed_kmh"),
}


def test_out_of_range_yaml_value_exits_2_naming_it(tmp_path) -> None:
    """One bad value per node (all five processes at once): exit 2 within 15 s, the parameter
    named on stderr, no traceback."""
    env = _env(tmp_path, DOMAIN_BAD)
    procs: dict[str, Proc] = {}
    failures = []
    try:
        for name, (data, _) in BAD_PARAMS.items():
            params = tmp_path / f"{name}_bad.yaml"
            params.write_text(yaml.safe_dump(data))
            procs[name] = Proc(name, params, env, tmp_path)
        t0 = time.monotonic()
        for name, proc in procs.items():
            try:
                proc.p.wait(timeout=max(0.1, t0 + 15.0 - time.monotonic()))
            except subprocess.TimeoutExpired:
                failures.append(f"still running after 15 s: {proc.describe()}")
                continue
            out, err = proc.output()
            needle = BAD_PARAMS[name][1]
            if proc.p.returncode != 2 or needle not in err or "Traceback" in out + err:
                failures.append(f"expected exit 2 naming {needle}: {proc.describe()}")
    finally:
        for proc in procs.values():
            proc.kill()
    assert not failures, "\n\n".join(failures)


def test_bad_yaml_is_only_the_one_value() -> None:
    """The bad files differ from the shipped ones in exactly the value under test."""
    for name, (data, needle) in BAD_PARAMS.items():
        shipped = _yaml(name)[name]["ros__parameters"]
        bad = data[name]["ros__parameters"]
        flat = {}
        for src, out in ((shipped, "a"), (bad, "b")):
            stack = [("", src)]
            while stack:
                prefix, d = stack.pop()
                for k, v in d.items():
                    if isinstance(v, dict):
                        stack.append((f"{prefix}{k}.", v))
                    else:
                        flat.setdefault(prefix + k, {})[out] = v
        changed = [k for k, v in flat.items() if v.get("a") != v.get("b")]
        assert [f"{name}.{k}" for k in changed] == [needle]


# ---------------------------------------------------------------------------- in-process
class Session:
    def __init__(self, ctx: rclpy.Context, executor: SingleThreadedExecutor) -> None:
        self.ctx = ctx
        self.executor = executor
        self.nodes: list = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True


@pytest.fixture
def ros():
    """A fresh rclpy context (own domain id, no signal handlers) with an executor."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_IN_PROCESS,
               signal_handler_options=SignalHandlerOptions.NO)
    session = Session(ctx, SingleThreadedExecutor(context=ctx))
    try:
        yield session
    finally:
        session.executor.shutdown()
        for node in session.nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.fixture(scope="module")
def first_reference() -> References:
    pattern = PatternGenerator(RobotModel(), gait_parameters(RunSpec(duration=5.0)),
                               PatternConfig())
    return pattern.tick()


def test_motion_suspension_stop_service_and_latched_status(ros, first_reference) -> None:
    node = ros.add(MotionSuspensionNode(context=ros.ctx,
                                        parameter_overrides=[Parameter("mode", value="realtime")]))
    assert node.lockstep is False
    client_node = ros.add(rclpy.create_node("test_operator", context=ros.ctx))
    client = client_node.create_client(Trigger, topics.SUSPEND_SERVICE)
    assert ros.spin_until(client.service_is_ready)

    def calls(n: int) -> list[Trigger.Response]:
        futures = [client.call_async(Trigger.Request()) for _ in range(n)]
        assert ros.spin_until(lambda: all(f.done() for f in futures))
        return [f.result() for f in futures]

    (first,) = calls(1)
    assert first.success and first.message.startswith("new stop request"), first.message
    # batches of 10: the service queues are keep-last 10
    later = [r for _ in range(100) for r in calls(10)]
    assert len(later) == 1000
    assert all(r.success and r.message.startswith("already latched") for r in later)
    assert "first source operator" in later[-1].message

    # one tick: sensors of the tick (stamped ref.t - dt), the servo's error, the 5 references
    ref = first_reference
    t_sensors = ref.t - 0.005
    sensors = {
        topics.IMU: (Imu, qos_for(topics.IMU),
                     convert.imu_msg(t_sensors, np.zeros(3), np.array([0.0, 0.0, 9.81]))),
        topics.JOINT_STATES: (JointState, qos_for(topics.JOINT_STATES),
                              convert.joint_state_msg(t_sensors, ref.joints, np.zeros(12))),
        topics.SERVO_ERROR: (JointState, qos_for(topics.SERVO_ERROR), convert.servo_error_msg(
            t_sensors, np.zeros(12), np.zeros(12), np.zeros(12, dtype=bool))),
    }
    for side in SIDES:
        wrench = FootWrench(np.array([0.0, 0.0, 285.0]), np.zeros(3))
        sensors[topics.WRENCH[side]] = (WrenchStamped, qos_for(topics.WRENCH[side]),
                                        convert.wrench_msg(t_sensors, side, wrench))
    pubs = {topic: (client_node.create_publisher(t, topic, qos), msg)
            for topic, (t, qos, msg) in sensors.items()}
    parts = {part: publisher(client_node, t, f"{topics.PATTERN}/{part}")
             for part, t in _part_types().items()}
    forwarded: list[JointState] = []
    subscription(client_node, JointState, f"{topics.SUSPENSION}/joint_reference",
                                    forwarded.append)
    everything = [p for p, _ in pubs.values()] + list(parts.values())
    assert ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in everything))
    for pub, msg in pubs.values():
        pub.publish(msg)
    s = node.sensors
    assert ros.spin_until(lambda: s.latest_ns["imu"] == 0 and s.have_any()
                          and node.servo_error_ns == 0)
    assert node.ticks == 0
    for part, msg in convert.references_to_msgs(ref).items():
        parts[part].publish(msg)
    assert ros.spin_until(lambda: node.ticks == 1 and forwarded)
    assert convert.stamp_ns(forwarded[0].header.stamp) == convert.to_ns(ref.t)

    # a subscriber that joins after the status was published still gets it (transient local)
    statuses: list[DiagnosticArray] = []
    subscription(client_node, DiagnosticArray, topics.STATUS, statuses.append)
    assert ros.spin_until(lambda: bool(statuses))
    status = statuses[0]
    assert convert.stamp_ns(status.header.stamp) == convert.to_ns(ref.t)
    values = convert.status_values(status)
    assert values["trigger"] == "operator"
    assert values["operator.jflag"] == "1"
    summary = convert.judge_summary_from_status(values)
    assert summary["trigger"] == "operator"
    assert summary["t_judge"] == 0.0  # the request came before the first tick
    assert summary["suspended"] is True and summary["t_start"] == pytest.approx(ref.t)
    assert node.ticks == 1  # nothing else ticked


def _node_classes() -> dict[str, type]:
    from hrp2_suspension.nodes.compose import _node_classes as classes

    return classes()


@pytest.mark.parametrize("name", NODES)
def test_unknown_mode_is_a_parameter_error(ros, name) -> None:
    """Every node refuses a mode other than lockstep/realtime (the controllers used to take
    anything but 'lockstep' for realtime while the bridge refused it)."""
    cls = _node_classes()[name]
    with pytest.raises(ParameterError, match=rf"^{name}\.mode: 'real-time' is not one of"):
        ros.add(cls(context=ros.ctx, parameter_overrides=[Parameter("mode", value="real-time")]))


# ---------------------------------------------------------------------------- convert.py
def _varied(ref: References, phase: Phase) -> References:
    """``ref`` with non-trivial attitudes and every vector distinct."""
    return dataclasses.replace(
        ref, t=12.345, phase=phase, support={Phase.RIGHT: "right", Phase.LEFT: "left"}.get(phase),
        joints=ref.joints + np.linspace(-0.1, 0.1, 12),
        body_rpy=np.array([0.05, -0.12, 0.7]), body_vel=np.array([0.3, -0.02, 0.01]),
        body_acc=np.array([0.1, 0.2, -0.3]), com_vel=np.array([0.31, -0.03, 0.0]),
        sole_rpy={"right": np.array([0.0, 0.2, -0.4]), "left": np.array([-0.1, 0.0, 3.0])},
        zmp=np.array([0.123, -0.045]),
    )


def _assert_same(a: References, b: References) -> None:
    assert b.t == pytest.approx(a.t, abs=1e-9)
    for f in ("joints", "body_pos", "body_vel", "body_acc", "body_rpy", "zmp", "com", "com_vel"):
        np.testing.assert_allclose(getattr(b, f), getattr(a, f), atol=1e-12, err_msg=f)
    for side in SIDES:
        np.testing.assert_allclose(b.soles[side], a.soles[side], atol=1e-12)
        np.testing.assert_allclose(b.sole_rpy[side], a.sole_rpy[side], atol=1e-12)
    assert b.phase == a.phase and b.support == a.support


@pytest.mark.parametrize("phase", list(Phase))
def test_references_round_trip(first_reference, phase) -> None:
    ref = _varied(first_reference, phase)
    msgs = convert.references_to_msgs(ref)
    assert set(msgs) == set(topics.REFERENCE_PARTS)
    stamps = {convert.stamp_ns(m.stamp if k == "phase" else m.header.stamp)
              for k, m in msgs.items()}
    assert stamps == {convert.to_ns(ref.t)}
    _assert_same(ref, convert.references_from_msgs(msgs))
    # the bytes on the wire, unpacked in place: the same reference
    _assert_same(ref, references_from_cdr({k: as_cdr(m) for k, m in msgs.items()}))


def test_pattern_reference_round_trip(first_reference) -> None:
    _assert_same(first_reference,
                 convert.references_from_msgs(convert.references_to_msgs(first_reference)))


def _broken(change: Callable[[dict], None], ref: References) -> dict:
    msgs = convert.references_to_msgs(ref)
    change(msgs)
    return msgs


def _set(obj, attr, value):
    setattr(obj, attr, value)


REFERENCE_DEFECTS = {
    "swapped joint names": lambda m: _set(m["joint_reference"], "name",
                                          [JOINT_NAMES[1], JOINT_NAMES[0], *JOINT_NAMES[2:]]),
    "11 joint names": lambda m: _set(m["joint_reference"], "name", list(JOINT_NAMES[:11])),
    "11 positions": lambda m: _set(m["joint_reference"], "position",
                                   list(m["joint_reference"].position)[:11]),
    "NaN position": lambda m: m["joint_reference"].position.__setitem__(3, math.nan),
    "4 body poses": lambda m: _set(m["body"], "poses", list(m["body"].poses)[:4]),
    "3 feet": lambda m: _set(m["feet"], "poses", [*m["feet"].poses, Pose()]),
    "zero quaternion": lambda m: _set(m["feet"].poses[1].orientation, "w", 0.0),
    "NaN body position": lambda m: _set(m["body"].poses[0].position, "x", math.nan),
    "Inf CoM": lambda m: _set(m["body"].poses[3].position, "z", math.inf),
    "NaN quaternion": lambda m: _set(m["body"].poses[0].orientation, "x", math.nan),
    "NaN ZMP": lambda m: _set(m["zmp_reference"].point, "y", math.nan),
    "unknown phase": lambda m: _set(m["phase"], "frame_id", "flying"),
    "missing part": lambda m: m.pop("feet"),
}


@pytest.mark.parametrize("defect", list(REFERENCE_DEFECTS))
def test_bad_reference_is_a_message_error(first_reference, defect) -> None:
    """From the messages or from their bytes alike (the same error)."""
    msgs = _broken(REFERENCE_DEFECTS[defect], first_reference)
    with pytest.raises(MessageError) as from_msgs:
        convert.references_from_msgs(msgs)
    with pytest.raises(MessageError) as from_cdr:
        references_from_cdr({k: as_cdr(m) for k, m in msgs.items()})
    assert str(from_cdr.value) == str(from_msgs.value)


def test_joint_decoders_reject_names_lengths_nan() -> None:
    q = np.linspace(-0.5, 0.5, 12)
    msg = convert.joint_state_msg(1.5, q, 2 * q, 3 * q)
    t, pos, vel = convert.joints_from_msg(msg)
    assert t == 1.5
    np.testing.assert_array_equal(pos, q)
    np.testing.assert_array_equal(vel, 2 * q)
    np.testing.assert_array_equal(convert.effort_from_msg(msg)[1], 3 * q)
    no_vel = convert.joint_state_msg(1.5, q)
    np.testing.assert_array_equal(convert.joints_from_msg(no_vel)[2], np.zeros(12))
    for bad in (
        convert.joint_state_msg(1.5, q[:11]),
        convert.joint_state_msg(1.5, q, q[:5]),
        convert.joint_state_msg(1.5, np.where(np.arange(12) == 4, np.nan, q)),
        JointState(name=list(reversed(JOINT_NAMES)), position=list(q)),
        JointState(name=[*JOINT_NAMES, "HEAD"], position=[*q, 0.0]),
    ):
        with pytest.raises(MessageError):
            convert.joints_from_msg(bad)
    nan_ok = convert.joint_state_msg(1.5, np.full(12, np.nan))
    assert np.isnan(convert.joints_from_msg(nan_ok, allow_nan=True)[1]).all()
    with pytest.raises(MessageError):
        convert.effort_from_msg(convert.joint_state_msg(1.5, q, None, np.full(12, np.inf)))
    err = convert.servo_error_msg(2.0, np.array([0.01] * 11 + [-0.2]), np.zeros(12),
                                  np.arange(12) == 7)
    assert convert.servo_error_from_msg(err) == (2.0, pytest.approx(0.2), True)


def test_servo_setpoint_and_law_round_trip_and_reject_what_a_driver_cannot_use() -> None:
    q = np.linspace(-0.5, 0.5, 12)
    assert convert.setpoint_from_msg(convert.setpoint_msg(0.125, None)) == (125_000_000, None)
    t_ns, back = convert.setpoint_from_msg(convert.setpoint_msg(0.125, q))
    assert t_ns == 125_000_000
    np.testing.assert_array_equal(back, q)
    kp, kd, limit = np.full(12, 5000.0), np.full(12, 30.0), np.full(12, 200.0)
    for got, sent in zip(convert.servo_law_from_msg(convert.servo_law_msg(0.0, kp, kd, limit)),
                         (kp, kd, limit), strict=True):
        np.testing.assert_array_equal(got, sent)
    for bad in (convert.setpoint_msg(0.1, np.where(np.arange(12) == 3, np.nan, q)),
                convert.setpoint_msg(0.1, q[:11]),
                JointState(name=list(reversed(JOINT_NAMES)))):
        with pytest.raises(MessageError):
            convert.setpoint_from_msg(bad)
    for bad in (convert.servo_law_msg(0.0, -kp, kd, limit),
                convert.servo_law_msg(0.0, kp, np.full(12, np.inf), limit),
                convert.joint_state_msg(0.0, kp, kd)):  # no torque limits
        with pytest.raises(MessageError):
            convert.servo_law_from_msg(bad)


def test_sensor_messages_round_trip() -> None:
    t, gyro, accel = convert.imu_from_msg(convert.imu_msg(0.25, np.array([0.1, -0.2, 0.3]),
                                                          np.array([0.4, 0.5, 9.6])))
    assert t == 0.25
    np.testing.assert_allclose(gyro, [0.1, -0.2, 0.3])
    np.testing.assert_allclose(accel, [0.4, 0.5, 9.6])
    w = FootWrench(np.array([1.0, -2.0, 300.0]), np.array([0.5, -0.25, 0.0]))
    t, back = convert.wrench_from_msg(convert.wrench_msg(0.003, "left", w))
    assert t == pytest.approx(0.003, abs=1e-12)
    np.testing.assert_allclose(back.force, w.force)
    np.testing.assert_allclose(back.torque, w.torque)


def test_status_round_trip() -> None:
    state = JudgeState(t=1.3, aflag=True, epsilon_j=0.004, sflag=True, t_judge=1.25,
                       trigger=Source.IMPACT, t_s=1.3)
    state.sources[Source.IMPACT] = SourceState(eflag=True, count=1, jflag=True, value=912.5)
    msg = convert.status_msg(1.3, state, "suspending", Eq13(lhs=0.05, rhs=0.12, v_y=0.01),
                             {"rejected.imu/data_raw": "3"})
    (entry,) = msg.status
    assert entry.level == DiagnosticStatus.WARN
    assert entry.message == "suspending (impact)"
    values = convert.status_values(msg)
    assert values["impact.count"] == "1" and values["impact.value"] == "912.5"
    assert values["rejected.imu/data_raw"] == "3"
    _check_status(values)  # the bridge accepts it
    assert convert.judge_summary_from_status(values) == {
        "suspended": True, "trigger": "impact", "t_judge": 1.25, "t_start": 1.3,
        "state": "suspending", "eq13_lhs_m": 0.05, "eq13_rhs_m": 0.12, "eq13_v_y_mps": 0.01,
        "eq13_satisfied": True,
    }
    idle = convert.status_values(convert.status_msg(0.5, JudgeState(t=0.5), "walking", None))
    assert convert.judge_summary_from_status(idle) == {
        "suspended": False, "trigger": None, "t_judge": None, "t_start": None,
        "state": "walking"}
    with pytest.raises(MessageError):
        convert.status_values(DiagnosticArray(status=[DiagnosticStatus(name="other")]))
    for key in ("t_judge", "eq13_rhs_m"):
        with pytest.raises(MessageError):
            convert.judge_summary_from_status({**values, key: "soon"})
    for key in ("impact.count", "slip.value"):
        with pytest.raises(MessageError):
            _check_status({**values, key: "many"})


# ---------------------------------------------------------------------------- fuzz
FUZZ = settings(max_examples=200, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

floats = st.floats(allow_nan=True, allow_infinity=True)
small_floats = st.one_of(st.floats(-10.0, 10.0), floats)
stamps = st.builds(Time, sec=st.integers(-(2**31), 2**31 - 1),
                   nanosec=st.integers(0, 2**32 - 1))
joint_names = st.one_of(
    st.just(list(JOINT_NAMES)),
    st.permutations(JOINT_NAMES).map(list),
    st.lists(st.one_of(st.sampled_from(JOINT_NAMES), st.text(max_size=12)), max_size=14),
)
vectors = st.one_of(st.lists(small_floats, min_size=12, max_size=12),
                    st.lists(small_floats, max_size=14))


@st.composite
def joint_states(draw) -> JointState:
    return JointState(header=Header(stamp=draw(stamps)), name=draw(joint_names),
                      position=draw(vectors), velocity=draw(st.one_of(st.just([]), vectors)),
                      effort=draw(st.one_of(st.just([]), vectors)))


def _point(draw) -> Point:
    return Point(x=draw(small_floats), y=draw(small_floats), z=draw(small_floats))


@st.composite
def poses(draw) -> Pose:
    pose = Pose(position=_point(draw))
    o = pose.orientation
    if draw(st.booleans()):  # a unit quaternion, the usual case
        q = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(4)])
        n = float(np.linalg.norm(q))
        q = q / n if n > 1e-3 else np.array([0.0, 0.0, 0.0, 1.0])
        o.x, o.y, o.z, o.w = (float(v) for v in q)
    else:
        o.x, o.y, o.z, o.w = (draw(floats) for _ in range(4))
    return pose


@st.composite
def reference_parts(draw) -> dict[str, object]:
    stamp = draw(stamps)
    parts: dict[str, object] = {
        "joint_reference": JointState(header=Header(stamp=stamp), name=draw(joint_names),
                                      position=draw(vectors)),
        "zmp_reference": PointStamped(header=Header(stamp=stamp), point=_point(draw)),
        "body": PoseArray(header=Header(stamp=stamp),
                          poses=draw(st.lists(poses(), min_size=0, max_size=7))),
        "feet": PoseArray(header=Header(stamp=stamp),
                          poses=draw(st.lists(poses(), min_size=0, max_size=4))),
        "phase": Header(stamp=stamp, frame_id=draw(st.one_of(
            st.sampled_from([p.value for p in Phase]), st.text(max_size=15)))),
    }
    for part in draw(st.lists(st.sampled_from(topics.REFERENCE_PARTS), max_size=2)):
        parts.pop(part, None)
    return parts


@st.composite
def diagnostic_arrays(draw) -> DiagnosticArray:
    keys = st.one_of(
        st.sampled_from(["state", "trigger", "t_judge", "t_s", "sflag", "eq13_lhs_m",
                         "eq13_rhs_m", "eq13_v_y_mps", "eq13_satisfied", "impact.count",
                         "posture.value", "operator.jflag"]),
        st.text(max_size=12))
    value_text = st.one_of(st.text(max_size=10), floats.map(repr), st.integers().map(str))
    statuses = st.lists(st.builds(
        DiagnosticStatus,
        name=st.one_of(st.just("motion_suspension"), st.text(max_size=20)),
        values=st.lists(st.builds(KeyValue, key=keys, value=value_text), max_size=8)),
        max_size=3)
    return DiagnosticArray(status=draw(statuses))


def _only_message_errors(fn: Callable, *args, **kwargs) -> None:
    with contextlib.suppress(MessageError):
        fn(*args, **kwargs)


@FUZZ
@given(joint_states(), st.booleans())
def test_fuzz_joint_decoders(msg, allow_nan) -> None:
    _only_message_errors(convert.joints_from_msg, msg, allow_nan=allow_nan)
    _only_message_errors(convert.effort_from_msg, msg)
    _only_message_errors(convert.servo_error_from_msg, msg)


def _unit_pose(draw) -> Pose:
    pose = Pose(position=Point(x=draw(st.floats(-10.0, 10.0)), y=draw(st.floats(-10.0, 10.0)),
                               z=draw(st.floats(-10.0, 10.0))))
    q = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(4)])
    n = float(np.linalg.norm(q))
    q = q / n if n > 1e-3 else np.array([0.0, 0.0, 0.0, 1.0])
    o = pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in q)
    return pose


# what a well-formed reference is given to be refused (one at a time)
FLAWS = ("none", "joint_nan", "joint_count", "joint_order", "zmp_inf", "body_implausible",
         "body_count", "foot_quaternion", "phase", "missing")


@st.composite
def well_formed_reference_parts(draw) -> tuple[dict[str, object], str]:
    """The five parts as a pattern generator sends them (right names and counts, finite
    values, a known phase), and at most one flaw that the decoder must refuse: (parts, flaw)."""
    stamp = draw(stamps)
    position = [draw(st.floats(-3.0, 3.0)) for _ in JOINT_NAMES]
    names = list(JOINT_NAMES)
    body = [_unit_pose(draw) for _ in range(5)]
    feet = [_unit_pose(draw) for _ in range(2)]
    zmp = Point(x=draw(st.floats(-10.0, 10.0)), y=draw(st.floats(-10.0, 10.0)))
    phase = draw(st.sampled_from([p.value for p in Phase]))
    flaw = draw(st.one_of(st.just("none"), st.sampled_from(FLAWS[1:])))  # half without
    k = draw(st.integers(0, 11))
    if flaw == "joint_nan":
        position[k] = math.nan
    elif flaw == "joint_count":
        del position[k]
    elif flaw == "joint_order":
        names = names[::-1]
    elif flaw == "zmp_inf":
        zmp.x = math.inf
    elif flaw == "body_implausible":
        body[k % 5].position.y = 1e7
    elif flaw == "body_count":
        del body[k % 5]
    elif flaw == "foot_quaternion":
        o = feet[k % 2].orientation
        o.x = o.y = o.z = o.w = 0.0
    elif flaw == "phase":
        phase = "walking"
    parts: dict[str, object] = {
        "joint_reference": JointState(header=Header(stamp=stamp), name=names, position=position),
        "zmp_reference": PointStamped(header=Header(stamp=stamp), point=zmp),
        "body": PoseArray(header=Header(stamp=stamp), poses=body),
        "feet": PoseArray(header=Header(stamp=stamp), poses=feet),
        "phase": Header(stamp=stamp, frame_id=phase),
    }
    if flaw == "missing":
        del parts[topics.REFERENCE_PARTS[k % 5]]
    return parts, flaw


def test_fuzz_references_from_msgs() -> None:
    """Anything (about half the draws) and well-formed references, half of them with one flaw
    (the other half): a flaw is refused, a well-formed one decodes to its own values, and
    whatever gets through is a complete, finite reference. The unconstrained draws alone
    almost never decode (under 1 in 200), so the decoded checks are counted."""
    decoded: list[str] = []

    @FUZZ
    @given(st.one_of(reference_parts().map(lambda parts: (parts, None)),
                     well_formed_reference_parts()))
    def check(drawn: tuple[dict[str, object], str | None]) -> None:
        parts, flaw = drawn
        try:
            ref = convert.references_from_msgs(parts)
        except MessageError:
            assert flaw != "none", parts
            event("refused")
            return
        assert flaw in (None, "none"), flaw
        event("decoded")
        decoded.append("well-formed" if flaw else "any")
        for v in (ref.joints, ref.body_pos, ref.body_vel, ref.body_acc, ref.body_rpy, ref.zmp,
                  ref.com, ref.com_vel, *ref.soles.values(), *ref.sole_rpy.values()):
            assert np.all(np.isfinite(v))
        assert ref.phase == Phase(parts["phase"].frame_id)
        assert ref.t == convert.stamp_ns(parts["joint_reference"].header.stamp) / 10**9
        assert np.array_equal(ref.joints, parts["joint_reference"].position)
        zmp = parts["zmp_reference"].point
        assert ref.zmp.tolist() == [zmp.x, zmp.y]
        body = parts["body"].poses
        assert ref.body_pos.tolist() == [body[0].position.x, body[0].position.y,
                                         body[0].position.z]
        assert ref.com.tolist() == [body[3].position.x, body[3].position.y, body[3].position.z]
        for side, foot in zip(SIDES, parts["feet"].poses, strict=True):
            assert ref.soles[side].tolist() == [foot.position.x, foot.position.y,
                                                foot.position.z]

    check()
    # 23-79 of the 200 draws decoded with seeds 1-12, none of the unconstrained ones (17 once,
    # in a fresh clone without the example database): a floor that the draws' chance meets
    assert len(decoded) >= 10, decoded


@FUZZ
@given(diagnostic_arrays())
def test_fuzz_status_decoders(msg) -> None:
    try:
        values = convert.status_values(msg)
    except MessageError:
        return
    _only_message_errors(convert.judge_summary_from_status, values)
    _only_message_errors(_check_status, values)


# ---------------------------------------------------------------------------- node callbacks
@pytest.fixture(scope="module")
def fuzz_nodes():
    """The five nodes in one context, never spun: their subscription callbacks are called
    directly with whatever hypothesis makes."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_IN_PROCESS + 1,
               signal_handler_options=SignalHandlerOptions.NO)
    nodes = {name: cls(context=ctx) for name, cls in _node_classes().items()}
    try:
        yield nodes
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.shutdown(context=ctx)


@st.composite
def imus(draw) -> Imu:
    msg = Imu(header=Header(stamp=draw(stamps)))
    for v in (msg.angular_velocity, msg.linear_acceleration):
        v.x, v.y, v.z = (draw(st.one_of(small_floats, st.floats(-1e300, 1e300)))
                         for _ in range(3))
    return msg


@st.composite
def wrenches(draw) -> WrenchStamped:
    msg = WrenchStamped(header=Header(stamp=draw(stamps)))
    for v in (msg.wrench.force, msg.wrench.torque):
        v.x, v.y, v.z = (draw(st.one_of(st.floats(-2000.0, 2000.0), floats)) for _ in range(3))
    return msg


# near the nodes' own stamps (0 and the first ticks) as well as anywhere
near_stamps = st.one_of(stamps, st.integers(0, 40).map(lambda k: Time(sec=0, nanosec=k * 10**6)))


@st.composite
def plausible_joint_states(draw) -> JointState:
    """Right names and lengths, any values, stamps near the run's start: what gets past the
    decoders into the controllers."""
    return JointState(header=Header(stamp=draw(near_stamps)), name=list(JOINT_NAMES),
                      position=[draw(st.one_of(st.floats(-3.0, 3.0), floats))
                                for _ in range(12)],
                      velocity=[draw(st.one_of(st.floats(-10.0, 10.0), floats))
                                for _ in range(12)],
                      effort=[draw(st.floats(-500.0, 500.0)) for _ in range(12)])


@FUZZ
@given(st.lists(st.one_of(
    st.tuples(st.just("imu"), imus()), st.tuples(st.just("joints"), joint_states()),
    st.tuples(st.just("joints"), plausible_joint_states()),
    st.tuples(st.sampled_from(SIDES), wrenches()),
    st.tuples(st.just("parts"), reference_parts()),
    st.tuples(st.just("servo"), st.one_of(joint_states(), plausible_joint_states())),
    st.tuples(st.just("status"), diagnostic_arrays()),
    st.tuples(st.just("clock"), stamps)), min_size=1, max_size=12))
def test_fuzz_every_node_callback_rejects_and_never_raises(fuzz_nodes, inputs) -> None:
    """Whatever arrives on any input of any node (wrong names or lengths, NaN, huge values,
    stamps in any order), no exception escapes a callback: a node would exit on one."""
    from rosgraph_msgs.msg import Clock

    n = fuzz_nodes
    five_ms = ("motion_suspension", "stabilizer")
    for kind, msg in inputs:
        if kind == "imu":
            for name in five_ms:
                n[name].sensors.take(topics.IMU, msg)
        elif kind == "joints":
            for name in five_ms:
                n[name].sensors.take(topics.JOINT_STATES, msg)
            n["joint_servo"].on_joints(msg)
        elif kind in SIDES:
            for name in five_ms:
                n[name].sensors.take(topics.WRENCH[kind], msg)
        elif kind == "parts":
            for name in five_ms:
                for part, m in msg.items():
                    n[name].refs._add(part, m)
        elif kind == "servo":
            n["motion_suspension"].on_servo(msg)
            n["joint_servo"].on_command(msg)
            n["mujoco_bridge"].on_setpoint(msg)
            n["mujoco_bridge"].on_servo_law(msg)
        elif kind == "status":
            n["mujoco_bridge"].on_status(msg)
        else:
            n["pattern_generator"].on_clock(Clock(clock=msg))
    for name in five_ms:  # the patience timers' work too
        n[name]._try_tick()
    n["joint_servo"]._drain()
    assert len(n["motion_suspension"].refs._parts) <= 64  # bounded whatever the stamps


def test_joint_servo_holds_its_last_command_when_commands_stop(ros) -> None:
    """Lockstep: commands stop, none for the tick within the patience -> the servo goes on
    holding the last command (not zero torque), and waits for commands again once one comes in
    time. Apart from the bridge it answers each tick with a setpoint for its motor driver: the
    command it took, or a hold (no positions)."""
    from hrp2_suspension.nodes.joint_servo import JointServoNode

    node = ros.add(JointServoNode(context=ros.ctx, parameter_overrides=[
        Parameter("watchdog.lockstep_patience", value=0.3)]))
    peer = ros.add(rclpy.create_node("test_servo_peer", context=ros.ctx))
    joints = publisher(peer, JointState, topics.JOINT_STATES)
    commands = publisher(peer, JointState, topics.JOINT_COMMAND)
    efforts: list[JointState] = []
    subscription(peer, JointState, topics.EFFORT_COMMAND, efforts.append)
    setpoints: list[tuple[int, np.ndarray | None]] = []
    subscription(peer, JointState, topics.SERVO_SETPOINT,
                 lambda m: setpoints.append(convert.setpoint_from_msg(m)))
    assert ros.spin_until(lambda: joints.get_subscription_count() > 0
                          and commands.get_subscription_count() > 0
                          and peer.count_subscribers(topics.EFFORT_COMMAND) > 0
                          and node.count_publishers(topics.EFFORT_COMMAND) > 0)
    q_cmd = node.servo.command.copy()
    q = q_cmd - 0.01  # 10 mrad off the command: a holding servo pushes back

    def command(t: float) -> None:
        commands.publish(JointState(header=convert.header(t, "base"), name=list(JOINT_NAMES),
                                    position=[float(v) for v in q_cmd]))

    # before the first command the graph is starting: waited for beyond the patience
    joints.publish(convert.joint_state_msg(0.0, q, np.zeros(12)))
    ros.spin_until(lambda: False, timeout=0.45)
    assert efforts == [] and not node.holding
    command(0.005)
    assert ros.spin_until(lambda: len(efforts) == 1)
    for k in range(1, 5):
        joints.publish(convert.joint_state_msg(k * 0.001, q, np.zeros(12)))
    assert ros.spin_until(lambda: len(efforts) == 5)
    assert not node.holding
    # then they stop: the tick at 5 ms waits for its command
    joints.publish(convert.joint_state_msg(0.005, q, np.zeros(12)))
    t0 = time.monotonic()
    ros.spin_until(lambda: False, timeout=0.15)
    assert len(efforts) == 5  # lockstep: waiting for the command of the tick
    assert ros.spin_until(lambda: len(efforts) == 6, timeout=3.0)
    assert time.monotonic() - t0 >= 0.3
    assert node.holding and node.holds == 1
    torque = np.asarray(efforts[5].effort)
    np.testing.assert_allclose(torque, np.asarray(node.config.kp) * 0.01, rtol=1e-9)
    # the rest of the tick runs on without waiting; a command in time ends the hold
    for k in range(6, 10):
        joints.publish(convert.joint_state_msg(k * 0.001, q, np.zeros(12)))
    command(0.015)
    assert ros.spin_until(lambda: 15_000_000 in node.commands and len(efforts) >= 10)
    joints.publish(convert.joint_state_msg(0.010, q, np.zeros(12)))
    assert ros.spin_until(lambda: len(efforts) >= 11)
    assert not node.holding and node.last_command_ns == 15_000_000
    assert ros.spin_until(lambda: len(setpoints) == 3)
    assert [t for t, _ in setpoints] == [0, 5_000_000, 10_000_000]
    assert setpoints[1][1] is None  # the hold
    for _, sent in (setpoints[0], setpoints[2]):
        np.testing.assert_array_equal(sent, q_cmd)



def test_the_bridge_lets_a_servo_beside_it_decide_on_its_own_patience_first(ros) -> None:
    """Lockstep, the servo in the bridge's process waiting for its command after a stall of
    the process (both patiences are due): the bridge's watchdog first lets the servo run what
    is due, and its hold keeps the torque coming, so no damped hold (a fresh-clone suite once
    took it, the order of the two timers deciding). A servo that stays silent gets it."""
    from hrp2_suspension.nodes.mujoco_bridge import MujocoBridgeNode

    bridge = ros.add(MujocoBridgeNode(context=ros.ctx, parameter_overrides=[
        Parameter("run_spec", value=RUN_SPEC)]))

    class ServoBeside:
        polls = 0
        answers = True

        def poll(self) -> None:
            self.polls += 1
            if self.answers:  # its patience ran out: it holds and hands over a torque
                bridge._heard_servo(bridge.step_index * bridge.dt_ns)

    servo = ServoBeside()
    bridge.servo_link = servo
    bridge.servo_watch.seen = True
    bridge.servo_watch.last_wall = time.monotonic() - 2 * bridge.servo_watch.patience_s
    bridge._watchdog()
    assert servo.polls == 1 and bridge.hold is None
    servo.answers = False
    bridge.servo_watch.last_wall = time.monotonic() - 2 * bridge.servo_watch.patience_s
    bridge._watchdog()
    assert servo.polls == 2 and bridge.hold is not None
    assert bridge.watchdog["action"] == "damped_hold"


def test_sros2_policy_is_the_graph_contract(fuzz_nodes) -> None:
    """The shipped SROS2 policy is generated from security.NODE_IO, and NODE_IO is what each
    node really publishes and subscribes (/clock aside: use_sim_time subscribes it)."""
    from hrp2_suspension.security import NODE_IO, NODE_SERVICES, OPERATOR, policy_xml

    shipped = Path(__file__).resolve().parent.parent / "config/sros2/hrp2_suspension.policy.xml"
    assert shipped.read_text() == policy_xml()

    def absolute(names) -> set[str]:
        return {n if n.startswith("/") else "/" + n for n in names}

    for name, node in fuzz_nodes.items():
        io = NODE_IO[name]
        if name == "motion_suspension":  # zmp: subscribed while its markers are heard
            assert "/zmp" not in {s.topic_name for s in node.subscriptions}
            node._follow_zmp(True)
        published = {p.topic_name for p in node.publishers} - {"/parameter_events", "/rosout"}
        subscribed = {s.topic_name for s in node.subscriptions} - {"/parameter_events"}
        assert published == absolute(io.publish), name
        assert subscribed - {"/clock"} == absolute(io.subscribe) - {"/clock"}, name
        own = {f"/{name}/{s}" for s in NODE_SERVICES}
        served = absolute(s.srv_name for s in node.services)
        assert own <= served, name
        assert served - own == absolute(io.reply), name
    assert NODE_IO[OPERATOR].request == (topics.SUSPEND_SERVICE, topics.RELEASE_SERVICE)
    assert NODE_IO[OPERATOR].publish == NODE_IO[OPERATOR].subscribe == ()


def test_a_missing_stream_does_not_make_the_others_look_stale(ros) -> None:
    """Lockstep, IMU gone: the tick's reading carries the IMU's last sample (stale to the
    monitors) but the time of the tick, so the foot sensors that did send are not stale."""
    from hrp2_suspension.nodes.stabilizer import StabilizerNode

    node = ros.add(StabilizerNode(context=ros.ctx))
    cache = node.sensors
    rng = np.random.default_rng(0)
    for k in range(8):
        t = k * 0.005
        cache.take(topics.JOINT_STATES,
                   convert.joint_state_msg(t, rng.normal(size=12), rng.normal(size=12)))
        if k < 2:  # the IMU stops after 5 ms
            cache.take(topics.IMU, convert.imu_msg(t, rng.normal(size=3), rng.normal(size=3) + 9.8))
        for side in SIDES:
            cache.take(topics.WRENCH[side], convert.wrench_msg(t, side, FootWrench(
                rng.normal(size=3) + [0, 0, 280], rng.normal(size=3))))
    ns = 2 * 5_000_000
    assert cache.reached(ns) and not cache.complete_at(ns)
    assert cache.missing_at(ns) == ["imu"]
    assert cache.give_up_at(ns) == ["imu"] and cache.complete_at(7 * 5_000_000)
    from hrp2_suspension.core.units import sensor_streams

    monitor = node.unit.monitor
    for k in range(1, 8):  # the stabilizer's monitor, tick by tick
        reading = cache.reading_at(k * 5_000_000)
        assert reading.t == pytest.approx(k * 0.005)
        streams = sensor_streams(reading)
        monitor.check({name: v for name, v in streams.items() if name != "joint_states"})
        assert not any(name.startswith("foot/") for name in monitor.faults), (k, monitor.faults)
    np.testing.assert_array_equal(reading.gyro, cache.history["imu"][5_000_000][0])
    assert "imu" in monitor.faults  # the IMU, and only it, is stale
    ns = 7 * 5_000_000
    assert not cache.reached(ns + 5_000_000)  # nothing is there yet: nothing to give up on


def test_a_sample_by_call_is_stored_as_its_bytes_would_be(ros) -> None:
    """The bridge in this process hands each sensor sample over by a call (take_sample): a
    sane one goes on without its bytes, a corrupt one through the decoder; either way each
    stream's history holds what take() of the message's bytes gives, and the same samples are
    rejected. The ticks are tried once a step's samples are in (after its joint sample)."""
    from hrp2_suspension.nodes.stabilizer import StabilizerNode
    from hrp2_suspension.wire import cdr

    by_call = ros.add(StabilizerNode(context=ros.ctx)).sensors
    by_bytes = ros.add(StabilizerNode(context=ros.ctx)).sensors
    rejected = {id(c): [] for c in (by_call, by_bytes)}
    tried = {id(c): 0 for c in (by_call, by_bytes)}  # the ticks tried after a sample
    for c in (by_call, by_bytes):
        c._on_reject = lambda topic, exc, c=c: rejected[id(c)].append(topic)
        c._on_any = lambda c=c: tried.__setitem__(id(c), tried[id(c)] + 1)
    encoded: list[str] = []
    rng = np.random.default_rng(3)
    for k in range(6):
        t = k * 0.001
        pos, vel = rng.normal(size=12), rng.normal(size=12)
        gyro, accel = rng.normal(size=3), rng.normal(size=3) + 9.8
        wrench = FootWrench(rng.normal(size=3) + [0, 0, 280], rng.normal(size=3))
        if k == 2:
            vel[4] = np.nan  # an encoder's NaN: kept, for the monitors to see
        if k == 3:
            accel[2] = np.inf  # kept too: non-finite is the monitors' to judge
        if k == 4:
            wrench.force[0] = 1e9  # implausible: refused
        samples = [
            (topics.IMU, (gyro, accel), lambda t=t, g=gyro, a=accel: cdr.imu_cdr(t, g, a)),
            (topics.WRENCH["right"], wrench,
             lambda t=t, w=wrench: cdr.wrench_cdr(t, "right", w)),
            (topics.JOINT_STATES, (pos, vel),
             lambda t=t, p=pos, v=vel: cdr.joint_state_cdr(t, p, v)),
        ]
        for topic, sample, encode in samples:
            by_bytes.take(topic, encode())

            def counted(topic=topic, encode=encode) -> bytes:
                encoded.append(topic)
                return encode()

            by_call.take_sample(topic, convert.to_ns(t), sample, counted)
    assert encoded == [topics.JOINT_STATES, topics.IMU, topics.WRENCH["right"]]
    assert rejected[id(by_call)] == rejected[id(by_bytes)] == [topics.WRENCH["right"]]
    # by a call after each step's joint sample (the last a step hands over) and after the IMU
    # sample that went through the decoder (the implausible wrench was refused); from a topic
    # after every sample taken
    assert tried[id(by_bytes)] == 6 * 3 - 1
    assert tried[id(by_call)] == 6 + 1
    for stream in ("joints", "imu", "right"):
        mine, theirs = by_call.history[stream], by_bytes.history[stream]
        assert list(mine) == list(theirs) and len(mine) >= 5, stream
        for ns in mine:
            a, b = mine[ns], theirs[ns]
            pairs = ([(a.force, b.force), (a.torque, b.torque)] if stream == "right"
                     else list(zip(a, b, strict=True)))
            for x, y in pairs:
                np.testing.assert_array_equal(x, y)
    assert np.isnan(by_call.history["joints"][2_000_000][1][4])
    assert np.isinf(by_call.history["imu"][3_000_000][1][2])


def _step_sensors(cache: object, t: float, joints: np.ndarray, gyro: np.ndarray) -> None:
    """A physics step's samples at ``t`` s into a node's sensor cache, as the bridge sends
    them: the IMU (``gyro``, gravity), both wrenches (280 N), the joint states last."""
    cache.take(topics.IMU, convert.imu_msg(t, gyro, np.array([0.0, 0.0, 9.81])))
    for side in SIDES:
        cache.take(topics.WRENCH[side], convert.wrench_msg(
            t, side, FootWrench(np.array([0.0, 0.0, 280.0]), np.zeros(3))))
    cache.take(topics.JOINT_STATES, convert.joint_state_msg(t, joints, np.zeros(12)))


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_a_stabilizer_behind_runs_only_the_newest_ready_tick_in_realtime(
        ros, first_reference, mode: str) -> None:
    """Five references whose sensors are all there at once (the process got no CPU for 20 ms):
    in realtime the stabilizer runs the newest and counts four skipped, as ros2_control skips
    an overrun's cycles; in lockstep it runs all five, each on its own samples. A reference
    whose sensors have not come waits in both (a tick uses the samples one period before)."""
    from hrp2_suspension.nodes.stabilizer import StabilizerNode

    node = ros.add(StabilizerNode(context=ros.ctx,
                                  parameter_overrides=[Parameter("mode", value=mode)]))
    sent: list[int] = []
    node.command_to = lambda t_ns, q: sent.append(t_ns)
    rng = np.random.default_rng(0)
    for k in range(21):  # samples at 0 .. 20 ms
        _step_sensors(node.sensors, k * 0.001, first_reference.joints,
                      rng.normal(size=3) * 0.01)
    refs = [dataclasses.replace(first_reference, t=round(0.005 * k, 3)) for k in range(1, 7)]
    node.on_references(refs)  # the last one's samples (at 25 ms) are not there yet
    ms = 1_000_000
    if mode == "realtime":
        assert sent == [25 * ms] and node.skipped_ticks == 4
    else:
        assert sent == [5 * ms, 10 * ms, 15 * ms, 20 * ms, 25 * ms] and node.skipped_ticks == 0
    assert [r.t for r in node.pending] == [0.03]
    assert MotionSuspensionNode.skip_missed is False  # the judge's counters need every tick


@pytest.mark.parametrize("how", ["a later one came", "made beside it", "timeout"])
def test_a_realtime_judge_runs_a_lost_references_tick_at_its_instant(
        ros, first_reference, how: str) -> None:
    """Realtime, the judge runs a tick without its reference (base.ControllerNode) at the
    instant of its sensors when the reference is lost for sure: a later one has come, or the
    pattern generator beside it has made references past it (references_made); otherwise
    once the sensors are watchdog.reference_timeout (4 ms) ahead, within the tick. It had
    waited for the timeout in every case, and run a later reference first, the lost one's
    tick skipped."""
    node = ros.add(MotionSuspensionNode(context=ros.ctx, parameter_overrides=[
        Parameter("mode", value="realtime")]))
    ticks: list[tuple[float | None, int]] = []
    node.process = lambda ref, t_ns: ticks.append((None if ref is None else ref.t, t_ns))
    ms = 1_000_000

    def sensors_at(k: int) -> None:
        _step_sensors(node.sensors, k * 0.001, first_reference.joints, np.full(3, 0.001 * k))

    def ref(ms_: int) -> References:
        return dataclasses.replace(first_reference, t=ms_ / 1000)

    node.on_references([ref(5), ref(10)])
    for k in range(6):
        sensors_at(k)
    assert ticks == [(0.005, 5 * ms), (0.01, 10 * ms)]
    # the references of 15 and 20 ms are lost
    if how == "a later one came":
        node.on_references([ref(25)])
    elif how == "made beside it":
        node.references_made(25 * ms)
    timeout = node.reference_timeout_ns // ms
    assert timeout == 4  # the default: under the 5 ms period
    for k in range(6, 21):
        sensors_at(k)
        if k == 10:  # the instant of the first lost one's sensors
            expected = [] if how == "timeout" else [(None, 15 * ms)]
            assert ticks[2:] == expected
        if k == 10 + timeout - 1 and how == "timeout":  # not yet
            assert ticks[2:] == []
        if k == 10 + timeout and how == "timeout":  # within its tick
            assert ticks[2:] == [(None, 15 * ms)]
        if k == 15:
            expected = [(None, 15 * ms)] if how == "timeout" else [(None, 15 * ms),
                                                                  (None, 20 * ms)]
            assert ticks[2:] == expected
        if k == 15 + timeout - 1 and how == "timeout":
            assert ticks[2:] == [(None, 15 * ms)]
        if k == 15 + timeout and how == "timeout":
            assert ticks[2:] == [(None, 15 * ms), (None, 20 * ms)]
    if how == "timeout":  # the next one 4 ms after its sensors too (at 19 ms)
        assert ticks[2:] == [(None, 15 * ms), (None, 20 * ms)]
    else:  # and the one of 25 ms with its sensors (20 ms) if it came
        assert ticks[2:] == [(None, 15 * ms), (None, 20 * ms)] + (
            [(0.025, 25 * ms)] if how == "a later one came" else [(None, 25 * ms)])


@pytest.mark.parametrize("where", ["config_dir", "params_file"])
def test_a_node_reads_the_other_nodes_values_from_the_runs_files(ros, tmp_path, where) -> None:
    """The values a node takes from another node's section (the judge's z_c from the pattern's
    body height) come from the run's files (``config_dir``, ``params_file``: what bringup and
    the launch file give every node), not from the package's: a body height set for the
    pattern generator alone left the judge's stop (eqs 10-13) on the default's z_c."""
    import shutil

    from hrp2_suspension.params import settings_from_config
    from hrp2_suspension.run_setup import RunSetup

    height = 0.68
    if where == "config_dir":
        shutil.copytree(CONFIG, tmp_path / "config")
        path = tmp_path / "config" / "pattern_generator.yaml"
        data = yaml.safe_load(path.read_text())
        data["pattern_generator"]["ros__parameters"]["body_height"] = height
        path.write_text(yaml.safe_dump(data))
        given, settings = tmp_path / "config", settings_from_config(tmp_path / "config")
    else:
        given = tmp_path / "params.yaml"
        given.write_text(yaml.safe_dump(
            {"pattern_generator": {"ros__parameters": {"body_height": height}}}))
        settings = settings_from_config(params_file=given)
    assert settings.pattern.body_height == height
    robot = RobotModel()
    want = RunSetup.from_spec(RunSpec(), settings, robot).z_c
    default = RunSetup.from_spec(RunSpec(), settings_from_config(), robot).z_c
    assert abs(want - default) > 0.01
    node = ros.add(MotionSuspensionNode(context=ros.ctx, parameter_overrides=[
        Parameter(where, value=str(given))]))
    assert node.z_c == want and node.settings.pattern.body_height == height
    with pytest.raises(ParameterError, match=rf"^motion_suspension\.{where}: '.*none' is not a"):
        MotionSuspensionNode(context=ros.ctx, parameter_overrides=[
            Parameter(where, value=str(tmp_path / "none"))])


def test_reference_rejects_are_counted_by_kind_not_by_stamp(ros, first_reference) -> None:
    """Parts of references that never complete (a generator without one part) and references
    that cannot be read are counted under one key each: a key per stamp (in every status
    message, a warning each) grew without end, 200 a second."""
    from hrp2_suspension.wire.cdr import references_cdr

    node = ros.add(MotionSuspensionNode(context=ros.ctx))
    got: list[float] = []
    node.on_references = lambda refs: got.extend(r.t for r in refs)
    for k in range(1, 201):  # every part but the phase
        parts = references_cdr(dataclasses.replace(first_reference, t=k * 0.005))
        for part in topics.REFERENCE_PARTS[:-1]:
            node.refs._add(part, parts[part])
    bad = references_cdr(dataclasses.replace(first_reference, t=1.5,
                                              joints=np.full(12, np.nan)))
    for part in topics.REFERENCE_PARTS:
        node.refs._add(part, bad[part])
    assert got == []
    # 201 stamps came, the pending ones bounded: the oldest go as incomplete, the rest when
    # the later one completes (one writer, in order: they are lost)
    assert node.rejected == {"reference incomplete": 200, "reference unreadable": 1}


def test_an_unreadable_sensor_bundle_is_a_sensor_fault_for_the_judge(ros) -> None:
    """A ``sensors/tick`` bundle that cannot be read loses a tick of samples: the judge's
    sensor source counts it as it counts an unreadable sample of a stream (it was counted in
    the status only)."""
    node = ros.add(MotionSuspensionNode(context=ros.ctx))
    node.sensors.take(topics.IMU, b"\x00\x01\x00\x00garbage")
    node.sensors.take_bundle(b"\x00\x01\x00\x00garbage")
    assert node.rejected == {topics.IMU: 1, topics.SENSOR_BUNDLE: 1}
    assert node._sensor_rejects() == 2
    assert node._sensor_rejects() == 0  # since the last tick


def test_a_realtime_judge_counts_a_silent_or_unreadable_servo_as_failed(
        ros, first_reference) -> None:
    """Realtime, the judge's servo source gets the servo's latest error, unless the servo has
    been silent for more than watchdog.servo_error_timeout (20 ms) or its last word could not
    be read: then an unknown error, saturated (inf, True), as lockstep's absent servo. It had
    judged the last value for ever (a killed servo was seen by the posture source, later)."""
    node = ros.add(MotionSuspensionNode(context=ros.ctx, parameter_overrides=[
        Parameter("mode", value="realtime")]))
    seen: dict[int, tuple[float, bool]] = {}
    tick = node.unit.tick

    def spy(ref, reading, err, sat, **kwargs):
        seen[round(kwargs["t"] * 1000)] = (err, sat)
        return tick(ref, reading, err, sat, **kwargs)

    node.unit.tick = spy
    node.servo_errors_taken = ARM_AFTER - 2  # a servo that has run a while (armed at its 2nd)
    ms = 1_000_000
    node.on_references([dataclasses.replace(first_reference, t=k / 1000)
                        for k in range(5, 80, 5)])
    good = (0.002, False)
    for k in range(75):
        if k in (4, 9, 49, 64):  # the servo's error of the step before a tick
            node.take_servo_error(k * ms, *good)
        if k == 55:  # a garbled word, 6 ms after a good one
            msg = deserialize_message(servo_error_cdr(0.055, np.full(12, np.nan), np.zeros(12),
                                                      np.zeros(12, dtype=bool)), JointState)
            node.on_servo(msg)
        _step_sensors(node.sensors, k * 0.001, first_reference.joints, np.full(3, 0.001 * k))
    failed = (math.inf, True)
    assert node.servo_error_timeout_ns == 20 * ms
    # tick t uses the sensors of t - 5 ms, the servo's step of t - 6 ms
    assert [seen[t] for t in (10, 15, 20, 30, 35)] == [good] * 5  # 35 - 6 - 9 = 20: not yet
    assert [seen[t] for t in (40, 45, 50)] == [failed] * 3  # silent since 9 ms
    assert seen[55] == good  # its word of 49 ms
    # unreadable at 55 ms, the last good one 5 and 10 ms old: failing for that alone
    assert seen[60] == failed and seen[65] == failed
    assert seen[70] == good  # its word of 64 ms
    assert node.rejected[topics.SERVO_ERROR] == 1
    assert node.servo_errors == {}  # realtime keeps the latest only


@pytest.mark.parametrize("mode, timeout, warned", [
    ("realtime", 0.005, True), ("realtime", 0.0049, False), ("lockstep", 0.005, False)])
def test_a_reference_timeout_not_under_the_period_is_said_at_start(
        ros, capfd, mode: str, timeout: float, warned: bool) -> None:
    """A realtime judge whose watchdog.reference_timeout is not under its dt starts (a slow
    host may need it) but says that a stand-in command will then come a period late; lockstep
    never reads the timeout, and says nothing."""
    capfd.readouterr()
    ros.add(MotionSuspensionNode(context=ros.ctx, parameter_overrides=[
        Parameter("mode", value=mode), Parameter("watchdog.reference_timeout", value=timeout)]))
    err = capfd.readouterr().err
    said = f"watchdog.reference_timeout {timeout} s is not under dt 0.005 s" in err
    assert said == warned, err


def test_a_realtime_pattern_generator_sends_its_first_references_before_the_first_step(
        ros) -> None:
    """Realtime, another process to feed: the first 0.1 s of references go out once the node
    spins, with no /clock yet (the hardware has not stepped), and a reader that subscribes
    afterwards still gets them (transient-local); the first /clock then makes no more until
    time has caught up with the lead."""
    from hrp2_suspension.nodes.pattern_generator import PatternGeneratorNode

    node = ros.add(PatternGeneratorNode(
        context=ros.ctx, parameter_overrides=[Parameter("mode", value="realtime"),
                                              Parameter("run_spec", value=RUN_SPEC)]))
    assert ros.spin_until(lambda: node.next_ns > 0, timeout=5.0)
    made = node.next_ns
    assert made >= 100_000_000  # 0.1 s of them
    stamps: list[int] = []
    listener = ros.add(rclpy.create_node("listener", context=ros.ctx))
    subscription(listener, Header, f"{topics.PATTERN}/phase",
                 lambda m: stamps.append(convert.stamp_ns(m.stamp)))
    assert ros.spin_until(lambda: len(stamps) >= made // 5_000_000, timeout=10.0)
    assert stamps[0] == 5_000_000 and stamps == sorted(stamps)
    node.on_time(0)  # the first /clock
    assert node.next_ns == made


def _hardware_process(ros, layout: str, mode: str) -> list:
    """The nodes of ``layout``'s first process (the bridge's), made in its order and linked
    as :mod:`~hrp2_suspension.nodes.compose` links them."""
    from hrp2_suspension.nodes.compose import _node_classes, link

    classes = _node_classes()
    nodes = [ros.add(classes[name](context=ros.ctx, parameter_overrides=[
        Parameter("mode", value=mode), Parameter("run_spec", value=RUN_SPEC),
        *([Parameter("process_layout", value=layout)] if name == "mujoco_bridge" else [])]))
        for name in layout.split()[0].split("+")]
    link(nodes)
    return nodes


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_four_nodes_beside_a_killed_one_are_linked_by_calls(ros, mode: str) -> None:
    """The hardware's process of kill_pattern_generator (bridge, servo, motion_suspension,
    stabilizer): the command, the servo's error and the sensors go by calls (each tick inside
    its step; as topic callbacks the sensors cost that process most of its time and, in
    realtime, 58 % of its steps started late); what another process waits for is not deferred.
    Lockstep defers nothing and gives the executor a turn once a tick, realtime once a tick in
    a catch-up."""
    layout = "mujoco_bridge+joint_servo+motion_suspension+stabilizer pattern_generator"
    bridge, servo, suspension, stabilizer = _hardware_process(ros, layout, mode)
    assert stabilizer.command_to == servo.take_command
    assert servo.error_to == suspension.take_servo_error
    assert bridge._wanted_subscribers[topics.JOINT_COMMAND] == 0
    assert bridge._wanted_subscribers[topics.SERVO_ERROR] == 0
    # from the other process: the pattern generator's writers (its reader is in this one)
    assert bridge._wanted_subscribers[f"{topics.PATTERN}/phase"] == 0
    assert bridge.beside == {"joint_servo"}  # the rest of its process: from the layout
    assert {(n.node, n.kind) for n in graph_needs(layout, bridge.beside)} >= {
        ("pattern_generator", "node"), ("pattern_generator", "writer"),
        ("pattern_generator", "reader")}  # its /clock
    assert bridge.sensor_link is suspension.sensors
    if mode == "realtime":
        assert all(n.defer == bridge.defer for n in (suspension, stabilizer, servo))
        assert suspension.slack == bridge.defer  # its status and markers: no node waits
    else:
        assert "defer" not in vars(bridge)  # the class's defer: at once, no slack queue
    assert bridge._steps_per_turn == 5  # a tick of 1 ms steps per executor turn


def test_realtime_a_catch_up_gives_the_executor_a_turn_once_a_tick(ros) -> None:
    """kill_pattern_generator's hardware process 30 steps behind its time (a stall of the
    process): the steps run back to back a tick at a time, each tick followed by a turn of the
    executor (next_deadline: EXECUTOR_TURN), so the references the generator apart sends come
    in between. Run through at once, the sensors ran 10 ms past the references the judge had
    and it gave up on them: a 30 ms SIGSTOP of that process had the walk judged by the
    reference source at 5.01 s, before its fault. On time, a step needs no turn."""
    from hrp2_suspension.nodes.common import EXECUTOR_TURN

    layout = "mujoco_bridge+joint_servo+motion_suspension+stabilizer pattern_generator"
    bridge, _, _, _ = _hardware_process(ros, layout, "realtime")
    bridge.started = True
    behind = 30
    bridge.pacer.wall0 = time.perf_counter() - behind * bridge.settings.physics_dt
    turns = []  # the steps after which the executor had its turn
    bridge.on_deadline()
    while bridge.next_deadline() == EXECUTOR_TURN and len(turns) < 200:
        turns.append(bridge.step_index)
        bridge.on_deadline()  # after the turn, on from the spin loop
    assert behind // bridge._steps_per_turn <= len(turns) < 200  # caught up
    assert turns == [bridge._steps_per_turn * (k + 1) for k in range(len(turns))]
    assert bridge.next_deadline() == bridge.pacer.deadline(bridge.step_index)


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_all_five_in_one_loop_make_the_references_in_the_slack_in_realtime(
        ros, mode: str) -> None:
    """The default single layout: the pattern generator keeps time by the joint samples the
    bridge hands over. In realtime its tick waits for the slack after the step (at most
    SOON_STEPS steps: it works realtime.reference_lead ticks ahead), so the step that carries
    it is as short as the others (it took 0.84 ms against 0.33 ms, medians of a 20 s walk on
    a slow host); its first call runs at once, the first tick needs its references in the
    first step (made later, its command came a step late and the realtime run was no longer
    the one-process run). In lockstep it runs at once, within its step."""
    from hrp2_suspension.nodes.base import _at_once

    layout = "mujoco_bridge+joint_servo+pattern_generator+motion_suspension+stabilizer"
    bridge, _, pattern, _, _ = _hardware_process(ros, layout, mode)
    assert pattern.hand_to is not None
    bridge._begin_step()  # the first step's sensors out: its references at once
    first = pattern.next_ns
    assert first > 0 and not bridge.slack.soon
    bridge._advance(bridge.effort)  # the next step's
    if mode == "realtime":
        assert pattern.defer == bridge.defer_soon
        assert pattern.next_ns == first and len(bridge.slack.soon) == 1
        bridge._use_slack(drain=True)
    else:
        assert pattern.defer is _at_once and not bridge.slack.soon
    assert pattern.next_ns >= first


def test_the_judge_beside_the_bridge_sends_its_references_at_once_its_status_later(ros) -> None:
    """kill_stabilizer's hardware process in realtime: the stabilizer apart waits for the
    judge's references, so they go out within the step; the status, which no node waits for,
    goes into the bridge's slack (it was built and sent inside the tick's step)."""
    from hrp2_suspension.nodes.base import _at_once

    layout = "mujoco_bridge+joint_servo+pattern_generator+motion_suspension stabilizer"
    bridge, _, _, suspension = _hardware_process(ros, layout, "realtime")
    assert suspension.hand_to is None and suspension.defer is _at_once
    assert suspension.slack == bridge.defer


def test_a_pattern_generator_beside_the_bridge_without_the_judge_keeps_time_by_its_steps(
        ros) -> None:
    """kill_motion_suspension's hardware process: the pattern generator takes the bridge's
    step instants by a call (no /clock through DDS back into the process); its references
    still go out on topics, to the judge apart."""
    layout = "mujoco_bridge+joint_servo+pattern_generator+stabilizer motion_suspension"
    bridge, _, pattern, _ = _hardware_process(ros, layout, "lockstep")
    assert pattern.clock_sub not in pattern.subscriptions
    assert bridge._wanted_subscribers[topics.CLOCK] == 0
    assert bridge._wanted_subscribers[topics.PATTERN_TICK] == 1  # the judge's reader
    assert pattern.hand_to is None and pattern.next_ns == 0
    (listener,) = bridge.step_listeners
    listener(0)  # the first step's sensors going out: the references of the first tick
    assert pattern.next_ns == 2 * pattern.dt_ns  # lockstep: a tick ahead


def test_realtime_the_pattern_beside_the_bridge_ticks_within_a_few_steps_without_slack(
        ros) -> None:
    """kill_motion_suspension's hardware process in realtime, the loop overloaded (no slack):
    the pattern generator's tick, which the judge apart waits for, runs SOON_STEPS steps after
    its step at the latest, ahead of the other deferred work; that waits for slack (or for
    more than LATER_MAX jobs). Behind them, a reference made 15 ms ahead reached the judge
    after it had given up on it."""
    from hrp2_suspension.sim.realtime import SOON_STEPS

    layout = "mujoco_bridge+joint_servo+pattern_generator+stabilizer motion_suspension"
    bridge, _, pattern, _ = _hardware_process(ros, layout, "realtime")
    bridge.pacer.wall0 = time.perf_counter() - 10.0  # every step 10 s late: no slack at all
    other: list[int] = []
    (listener,) = bridge.step_listeners
    for step in range(SOON_STEPS + 1):
        bridge.step_index = step
        listener(step * 1_000_000)
        bridge.defer(lambda step=step: other.append(step))
        bridge._use_slack()
        made = pattern.next_ns > 0
        assert made == (step >= SOON_STEPS), step
    assert other == [] and len(bridge.slack.later) == SOON_STEPS + 1
    bridge._use_slack(drain=True)  # the end of the run: everything
    assert other == list(range(SOON_STEPS + 1)) and not bridge.slack.soon


def test_realtime_a_catch_up_runs_the_pattern_within_a_few_steps_of_each_of_its_steps(
        ros) -> None:
    """The same process 30 steps behind its time: the steps run back to back, and the pattern
    generator's tick for each of them still runs within SOON_STEPS steps, between the steps of
    the catch-up. Run after the whole catch-up (up to RESYNC_STEPS steps), the references,
    made 15 ms ahead, ran out and the judge apart gave up on them."""
    from hrp2_suspension.sim.realtime import SOON_STEPS

    layout = "mujoco_bridge+joint_servo+pattern_generator+stabilizer motion_suspension"
    bridge, _, pattern, _ = _hardware_process(ros, layout, "realtime")
    made: list[tuple[int, int]] = []  # (the bridge's step, the step instant of the tick)
    on_time = pattern.on_time
    pattern.on_time = lambda ns: (made.append((bridge.step_index, ns)), on_time(ns))[-1]
    from hrp2_suspension.nodes.common import EXECUTOR_TURN

    behind = 30
    bridge.pacer.wall0 = time.perf_counter() - behind * bridge.settings.physics_dt
    bridge.on_deadline()
    while bridge.next_deadline() == EXECUTOR_TURN:  # a tick of steps per call, then a turn
        bridge.on_deadline()
    assert bridge.step_index > behind
    assert len(made) >= bridge.step_index - SOON_STEPS
    for step, ns in made:
        assert step - ns // 1_000_000 <= SOON_STEPS, (step, ns)


def test_imu_samples_dropped_from_the_history_before_a_tick_are_counted_not_a_crash(
        ros, monkeypatch: pytest.MonkeyPatch) -> None:
    """Lockstep, ticks held up while the sensors stream on (a bag played into a node waiting for
    a reference): the IMU samples the history dropped before the filters got to them are
    rejected by name, and the filters step once over the gap (the node used to die of a
    KeyError)."""
    from hrp2_suspension.nodes.base import SensorCache
    from hrp2_suspension.nodes.stabilizer import StabilizerNode

    monkeypatch.setattr(SensorCache, "HISTORY", 10)
    node = ros.add(StabilizerNode(context=ros.ctx))
    cache = node.sensors
    steps: list[float] = []
    cache._on_imu = lambda dt, gyro, accel: steps.append(dt)
    for k in range(25):  # 25 ms of IMU samples, no tick
        cache.take(topics.IMU, convert.imu_msg(k * 0.001, np.zeros(3), np.array([0, 0, 9.8])))
    cache.advance_filters(24_000_000)
    assert node.rejected[topics.IMU] == 15  # samples 0-14 ms gone, none filtered
    assert steps == pytest.approx([0.001] * 9)  # 15 ms starts the clock, then 16 ... 24 ms
    assert cache.filtered_ns == 24_000_000


def test_the_steal_meter_puts_late_steps_beside_the_seconds_the_hypervisor_took(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from hrp2_suspension.sim.realtime import StealMeter

    readings = iter([1000, 1000, 1040, 1040])  # steal ticks: none, 40 (0.4 s at 100 Hz), none
    monkeypatch.setattr(StealMeter, "_read", staticmethod(lambda: next(readings)))
    meter = StealMeter()
    meter.hz = 100
    for late in (0, 30, 31):
        meter.second(late)
    assert meter.figures() == {"cpu_steal_s": 0.4, "seconds_with_cpu_steal": 1,
                               "seconds_measured": 3,
                               "late_start_steps_in_seconds_with_steal": 30}
    # counted at each whole second of physics steps, also when a call covers several steps
    readings = iter([1000, 1003, 1003])
    meter = StealMeter(1000)
    meter.hz = 100
    for step, late in ((999, 1), (1000, 2), (1500, 4), (2003, 7)):
        meter.at_step(step, late)
    assert list(meter.recent) == [(3, 2), (0, 5)]
    # a kernel that stops reporting it: those seconds are not counted, nothing raises
    readings = iter([1000, None, 1010])
    meter = StealMeter()
    for late in (5, 9):
        meter.second(late)
    assert meter.figures()["seconds_measured"] == 0


def test_steps_due_counts_the_late_steps_and_resyncs_far_behind(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from hrp2_suspension.nodes import mujoco_bridge
    from hrp2_suspension.sim.realtime import RESYNC_STEPS, steps_due

    now = [10.0]
    monkeypatch.setattr(mujoco_bridge.time, "perf_counter", lambda: now[0])
    # step 3 due at 10.003 s: on time one step, 2.5 ms later three (the late ones back to back)
    assert steps_due(10.0 - 0.003, 3, 0.001) == (1, None)
    now[0] = 10.0025
    assert steps_due(10.0 - 0.003, 3, 0.001) == (3, None)
    # more than RESYNC_STEPS behind: one step, the instants counted again from now
    now[0] = 10.0 + (RESYNC_STEPS + 1) * 0.001
    due, wall0 = steps_due(10.0 - 0.003, 3, 0.001)
    assert due == 1 and wall0 == pytest.approx(now[0] - 0.003)


def test_step_durations_keep_the_ticks_steps_apart_and_refuse_no_tick() -> None:
    from hrp2_suspension.sim.realtime import StepDurations

    durations = StepDurations(5)
    # steps 4 and 9 end at a tick's instant, whose tick they carry: 0.8 and 1.2 ms; the
    # others 0.2 ms, one of 3 ms
    for step in range(10):
        durations.add(step, (0.0008 if step == 4 else 0.0012) if step in (4, 9)
                      else (0.003 if step == 7 else 0.0002))
    figures = durations.figures()
    assert figures["tick"] == {"steps": 2, "median": 1.0, "p99": pytest.approx(1.196),
                               "max": 1.2}
    assert figures["other"]["steps"] == 8
    assert figures["other"]["median"] == pytest.approx(0.2)
    assert figures["other"]["max"] == pytest.approx(3.0)
    assert StepDurations(5).figures() == {}  # no step: no figures, nothing raises
    with pytest.raises(ValueError, match="steps_per_tick"):
        StepDurations(0)


def test_the_realtime_summary_line_says_late_starts_steal_and_step_durations() -> None:
    from hrp2_suspension.cli import summary

    record = {"scenario": "walk", "speed_kmh": 1.35, "seed": 0, "mode": "realtime",
              "sim_time_s": 2.0, "wall_time_s": 2.0, "real_time_factor": 1.0, "fell": False,
              "distance_m": 0.1, "commanded_distance_m": 0.1, "steps": 0,
              "zmp_inside_ratio": 1.0, "suspended": False, "trigger": None,
              "physics_steps": 2000, "late_start_steps": 3, "resyncs": 0, "cpu_steal_s": 0.05,
              "seconds_with_cpu_steal": 1, "seconds_measured": 2,
              "late_start_steps_in_seconds_with_steal": 2,
              "step_duration_ms": {"tick": {"steps": 400, "median": 0.83, "p99": 1.05,
                                            "max": 2.4},
                                   "other": {"steps": 1600, "median": 0.21, "p99": 0.3,
                                             "max": 1.1}}}
    line = summary(record).splitlines()[2]
    assert line.startswith("  realtime: 3 of 2000 steps started > 1 ms late (0.15 %)")
    assert "0.05 s of CPU stolen by the hypervisor in 1 of 2 s, 2 of the late starts" in line
    assert "0.83 ms median with a 5 ms tick (p99 1.05, max 2.4 ms)" in line
    assert "0.21 ms median without (p99 0.30, max 1.1 ms)" in line
    record["mode"] = "lockstep"  # lockstep paces nothing: no such line
    assert "realtime:" not in summary(record)


def test_the_cpu_latency_request_is_written_held_and_refused_aloud(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``cpu_latency_us``: the limit goes to the device as the kernel reads it (a 32-bit int)
    and stays asked while the file is open; -1 asks nothing; a device that cannot be opened
    (not root, no such device) is a warning and the kernel's idle states, not a crash."""
    import struct

    from hrp2_suspension.nodes.common import hold_cpu_latency

    assert hold_cpu_latency(-1, str(tmp_path / "never")) == (None, "CPU latency: the kernel's")
    assert not (tmp_path / "never").exists()
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    fd, what = hold_cpu_latency(0, str(device))
    try:
        assert what == "CPU latency <= 0 us"
        assert struct.unpack("i", device.read_bytes()) == (0,)
    finally:
        os.close(fd)
    fd, what = hold_cpu_latency(20, str(tmp_path / "missing" / "device"))
    assert fd is None and what == "CPU latency: the kernel's (20 us refused)"
    assert "cpu_latency_us 20" in capsys.readouterr().err


def test_realtime_commands_are_best_effort_as_the_sensors_lockstep_keeps_every_sample() -> None:
    """docs/contracts.md, "Topics and QoS": in realtime a joint command is superseded by the
    next one, so a lost one is not repaired (a reliable one held every later command back
    until the writer's next heartbeat); lockstep loses nothing."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    for topic in (topics.JOINT_COMMAND, topics.SERVO_SETPOINT, topics.JOINT_STATES):
        rt = qos_for(topic, realtime=True)
        assert (rt.reliability, rt.durability, rt.depth) == (
            ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE, 5)
        lock = qos_for(topic)
        assert (lock.reliability, lock.durability) == (
            ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    # what is not superseded every tick stays reliable in realtime too
    for topic in (topics.SERVO_LAW, topics.SERVO_ERROR, f"{topics.PATTERN}/joint_reference"):
        assert qos_for(topic, realtime=True).reliability == ReliabilityPolicy.RELIABLE


def test_the_measured_zmp_is_built_only_for_a_listener_and_read_only_for_heard_markers(
        ros) -> None:
    """docs/contracts.md, "Processes": the stabilizer builds ``zmp`` only while someone
    subscribes (the judge beside it takes it by a call), and the judge apart subscribes it
    only while its markers are heard (it is read for them alone), and drops it after."""
    from hrp2_suspension.nodes.common import heard
    from hrp2_suspension.nodes.motion_suspension import MotionSuspensionNode
    from hrp2_suspension.nodes.stabilizer import StabilizerNode

    node = ros.add(StabilizerNode(context=ros.ctx))
    sent: list[object] = []
    node.zmp_pub.publish = sent.append  # type: ignore[method-assign]
    q_cmd, zmp = np.zeros(12), np.array([0.01, -0.02])
    node._publish(0.005, q_cmd, zmp)
    assert sent == []  # no one listens: not built
    judge = ros.add(MotionSuspensionNode(context=ros.ctx))
    assert judge.zmp_sub is None
    assert judge._follow_zmp(True)  # a viewer hears the markers: the judge reads zmp
    # heard() counts the readers its publisher matched, as the executor delivers the event
    assert ros.spin_until(lambda: heard(node.zmp_pub))
    node._publish(0.010, q_cmd, zmp)
    assert len(sent) == 1
    assert not judge._follow_zmp(False)
    assert judge.zmp_sub is None
    assert ros.spin_until(lambda: not heard(node.zmp_pub))
    node._publish(0.015, q_cmd, zmp)
    assert len(sent) == 1
    judge.zmp_by_call = True  # the stabilizer beside it (compose): never a subscription
    judge._follow_zmp(True)
    assert judge.zmp_sub is None


def test_a_bundle_of_a_ticks_samples_is_stored_as_its_streams_would_be(ros) -> None:
    """The 5 ms nodes of another process read ``sensors/tick`` (wire.bundle): each of its
    samples is stored, rejected and filtered as the same sample from its own topic; a sample
    that a stream brought before the first bundle is not taken twice, and the first bundle
    ends the four streams' subscriptions (the bridge then sends them only to others)."""
    from hrp2_suspension.nodes.stabilizer import StabilizerNode
    from hrp2_suspension.wire import cdr
    from hrp2_suspension.wire.bundle import StepSamples, bundle_cdr, bundle_row

    by_bundle = ros.add(StabilizerNode(context=ros.ctx)).sensors
    by_topic = ros.add(StabilizerNode(context=ros.ctx)).sensors
    rejected = {id(c): [] for c in (by_bundle, by_topic)}
    filtered = {id(c): [] for c in (by_bundle, by_topic)}
    for c in (by_bundle, by_topic):
        c._on_reject = lambda topic, exc, c=c: rejected[id(c)].append(topic)
        c._on_imu = lambda dt, g, a, c=c: filtered[id(c)].append((dt, g.copy(), a.copy()))
    assert len(by_bundle.subscriptions) == 5 and not by_bundle.bundled
    rng = np.random.default_rng(5)
    rows = []
    for k in range(11):
        t = k * 0.001
        ns = convert.to_ns(t)
        pos, vel = rng.normal(size=12), rng.normal(size=12)
        imu = None if k == 7 else (rng.normal(size=3), rng.normal(size=3) + 9.8)  # dropped
        wrenches = {side: FootWrench(rng.normal(size=3) + [0, 0, 280], rng.normal(size=3))
                    for side in SIDES}
        if k == 3:
            vel[4] = np.nan  # kept, for the monitors
        if k == 8:
            wrenches["left"].force[0] = 1e9  # implausible: refused
        step = StepSamples(ns, imu, wrenches, (pos, vel))
        if imu is not None:
            by_topic.take(topics.IMU, cdr.imu_cdr(t, *imu))
        for side in SIDES:
            by_topic.take(topics.WRENCH[side], cdr.wrench_cdr(t, side, wrenches[side]))
        by_topic.take(topics.JOINT_STATES, cdr.joint_state_cdr(t, pos, vel))
        if k == 0:  # the first step came by the streams before any bundle
            by_bundle.take(topics.IMU, cdr.imu_cdr(t, *imu))
            for side in SIDES:
                by_bundle.take(topics.WRENCH[side], cdr.wrench_cdr(t, side, wrenches[side]))
            by_bundle.take(topics.JOINT_STATES, cdr.joint_state_cdr(t, pos, vel))
        rows.append(bundle_row(step))
        if k % 5 == 0:  # a bundle at each tick's instant: the steps since the last one
            by_bundle.take_bundle(bundle_cdr(rows))
            rows = []
            for c in (by_bundle, by_topic):
                c.advance_filters(ns)
    assert by_bundle.bundled and len(by_bundle.subscriptions) == 1
    by_bundle._from_stream(topics.IMU, cdr.imu_cdr(0.02, np.zeros(3), np.ones(3)))
    assert 20_000_000 not in by_bundle.history["imu"]  # a stream's straggler is not taken
    assert rejected[id(by_bundle)] == rejected[id(by_topic)] == [topics.WRENCH["left"]]
    for stream in ("joints", "imu", "right", "left"):
        mine, theirs = by_bundle.history[stream], by_topic.history[stream]
        assert list(mine) == list(theirs) and len(mine) >= 10, stream
        for ns in mine:
            a, b = mine[ns], theirs[ns]
            pairs = ([(a.force, b.force), (a.torque, b.torque)] if stream in SIDES
                     else list(zip(a, b, strict=True)))
            for x, y in pairs:
                np.testing.assert_array_equal(x, y)
    assert 7_000_000 not in by_bundle.history["imu"]
    assert np.isnan(by_bundle.history["joints"][3_000_000][1][4])
    mine, theirs = filtered[id(by_bundle)], filtered[id(by_topic)]
    assert len(mine) == len(theirs) == 9
    for (dt1, g1, a1), (dt2, g2, a2) in zip(mine, theirs, strict=True):
        assert dt1 == dt2
        np.testing.assert_array_equal(g1, g2)
        np.testing.assert_array_equal(a1, a2)
    by_bundle.take_bundle(b"\x00\x01\x00\x00garbage")  # no bundle: refused, counted
    assert rejected[id(by_bundle)][-1] == topics.SENSOR_BUNDLE


def test_a_realtime_reader_busy_for_twelve_ticks_loses_no_bundle(ros) -> None:
    """wire.qos.BUNDLE_DEPTH: in realtime ``sensors/tick`` is best-effort, and a reader busy
    for a while (a judge apart in its first tick took ~35 ms) still finds every bundle sent
    meanwhile; at the streams' depth of 5 it lost them and was judged by the sensor source."""
    from std_msgs.msg import Float64MultiArray

    from hrp2_suspension.nodes.stabilizer import StabilizerNode
    from hrp2_suspension.wire.bundle import StepSamples, bundle_cdr, bundle_row
    from hrp2_suspension.wire.qos import BUNDLE_DEPTH

    node = ros.add(StabilizerNode(context=ros.ctx, parameter_overrides=[
        Parameter("mode", value="realtime")]))
    cache = node.sensors
    bridge = ros.add(rclpy.create_node("test_bundle_writer", context=ros.ctx))
    pub = publisher(bridge, Float64MultiArray, topics.SENSOR_BUNDLE, realtime=True)
    assert ros.spin_until(lambda: pub.get_subscription_count() == 1)
    ticks = 12
    assert ticks <= BUNDLE_DEPTH
    wrench = FootWrench(np.array([0.0, 0.0, 280.0]), np.zeros(3))
    for tick in range(ticks):  # sent while the reader's executor does not run
        rows = [bundle_row(StepSamples(convert.to_ns((5 * tick + k) * 0.001),
                                       (np.zeros(3), np.array([0.0, 0.0, 9.8])),
                                       {side: wrench for side in SIDES},
                                       (np.full(12, 0.01 * k), np.zeros(12))))
                for k in range(5)]
        pub.publish(bundle_cdr(rows))
    ros.spin_until(lambda: len(cache.history["joints"]) == 5 * ticks, timeout=3.0)
    assert list(cache.history["joints"]) == [convert.to_ns(k * 0.001) for k in range(5 * ticks)]


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_a_realtime_sensor_history_is_half_a_second_lockstep_keeps_four(ros, mode: str) -> None:
    """Realtime keeps 0.5 s per stream (SensorCache.REALTIME_HISTORY: its dicts rebuild their
    tables a tenth as long, see there), lockstep 4 s for ticks held up; the oldest go first."""
    from hrp2_suspension.nodes.base import SensorCache
    from hrp2_suspension.nodes.stabilizer import StabilizerNode

    node = ros.add(StabilizerNode(context=ros.ctx, parameter_overrides=[
        Parameter("mode", value=mode)]))
    cache = node.sensors
    keep = SensorCache.REALTIME_HISTORY if mode == "realtime" else SensorCache.HISTORY
    assert cache.history_limit == keep
    for k in range(keep + 100):
        cache.take(topics.IMU, convert.imu_msg(k * 0.001, np.zeros(3), np.array([0, 0, 9.8])))
    history = cache.history["imu"]
    assert len(history) == keep
    assert next(iter(history)) == 100 * 1_000_000
    assert node.rejected.get(topics.IMU, 0) == 0


HANGING_NODE = """
import sys, time
from rclpy.node import Node
from hrp2_suspension.nodes.common import exit_process, run_node

class Hanging(Node):
    def __init__(self):
        super().__init__("hanging_at_close")
        print("spinning", flush=True)

    def close(self):
        time.sleep(60)  # a clean-up that never ends

exit_process(run_node(Hanging))
"""


def test_a_node_that_does_not_stop_writes_its_stacks_before_it_is_killed(tmp_path) -> None:
    """A node process still running after its grace gets SIGUSR1 and writes the stack of each
    thread to its log (faulthandler, from C), then SIGKILL: where it hung is in the log."""
    from hrp2_suspension.graph import Child, stop_children

    log = tmp_path / "hanging.log"
    env = default_ros_env(domain_id=DOMAIN_IN_PROCESS)
    child = Child.spawn("hanging", [sys.executable, "-c", HANGING_NODE], env, log)
    try:
        deadline = time.monotonic() + 60
        while "spinning" not in log.read_text():
            assert child.process.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        time.sleep(0.3)  # into the spin loop
        codes = stop_children([child], grace=1.0)
    finally:
        if child.process.poll() is None:
            child.process.kill()
            child.process.wait()
    assert codes == {"hanging": -signal.SIGKILL}
    text = log.read_text()
    assert "most recent call first" in text and "in close" in text, text


def test_references_switch_from_their_parts_to_the_tick_bundle(ros, first_reference) -> None:
    """A judge reads pattern/tick: the parts' subscriptions go at the first bundle (a bag
    player that sends only the parts is read from them), a reference that came as parts is not
    taken again from its bundle, and an unreadable bundle is counted."""
    from hrp2_suspension.wire.cdr import references_cdr
    from hrp2_suspension.wire.reference_tick import reference_tick_cdr

    node = ros.add(MotionSuspensionNode(context=ros.ctx))
    got: list[float] = []
    node.on_references = lambda refs: got.extend(r.t for r in refs)
    refs = node.refs
    assert len(refs.subscriptions) == 6 and not refs.bundled
    parts = {k: references_cdr(dataclasses.replace(first_reference, t=k * 0.005))
             for k in (1, 2, 3)}
    for part in topics.REFERENCE_PARTS:
        refs._add(part, parts[1][part])
    refs.take_tick(reference_tick_cdr(parts[1]))  # the same reference again: not taken twice
    refs.take_tick(reference_tick_cdr(parts[2]))
    assert refs.bundled and refs.subscriptions == [refs._tick_subscription]
    refs.take_tick(b"\x00\x01\x00\x00garbage")
    refs.take_tick(reference_tick_cdr(parts[3]))
    assert got == pytest.approx([0.005, 0.010, 0.015])
    assert node.rejected == {"reference tick": 1}
