"""``mujoco_bridge`` node: the simulated hardware. Publishes the sensors every 1 ms step,
/clock every ``clock_period`` and, for the 5 ms nodes of another process, a tick's samples in
one message (``sensors/tick``, :mod:`~hrp2_suspension.wire.bundle`); applies the servo's
torque; scores the run (ground truth) and writes the result.

With the servo in this process (:meth:`MujocoBridgeNode.attach_servo`) each step's joint
sample goes to the servo and its torque comes back by a call. With the servo in another process
the bridge is also its motor driver: it evaluates the servo's law
(:class:`~hrp2_suspension.core.servo.JointServo`, with the gains and limits of ``servo/law``) on
every step from the latest ``servo/setpoint``, so no step waits for a 1 kHz round trip through
DDS and a late setpoint only holds the target longer (:mod:`hrp2_suspension.nodes.joint_servo`).

lockstep: a step is taken when the servo's torque for it (servo beside) or its setpoint for the
tick (servo apart) has arrived: deterministic, as the one-process loop. realtime: steps on the
wall clock with the latest command, catching up when a step started late (the result counts the
steps started more than 1 ms late and those whose servo torque was missing:
``deadline_misses``; more than 0.1 s behind, it re-syncs to the wall clock and counts it in
``resyncs``).

Watchdog: when the servo falls silent (lockstep: ``watchdog.lockstep_patience`` wall seconds;
realtime: ``watchdog.servo_timeout`` sim seconds) the bridge, as a motor driver would, switches
for the rest of the run to a damped hold about the joint angles of that instant and reports it
in the result record (``watchdog``). It never applies zero torque to every joint: the result
counts such steps (``zero_torque_steps``).
"""

from __future__ import annotations

import dataclasses
import json
import time
from array import array
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseArray, WrenchStamped
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, Header, String, UInt8MultiArray
from visualization_msgs.msg import MarkerArray

from ..core.robot import SIDES, RobotModel
from ..core.servo import JointServo
from ..core.types import SensorReading
from ..lifecycle import resident_mb
from ..params import ParameterError, noise_from_config
from ..run_setup import RunSetup
from ..sim.plant import GroundTruth, Plant
from ..sim.realtime import Pacer, ServoSilence, SlackQueue, StealMeter, StepDurations
from ..sim.scene import ShapePoser
from ..spec import complete_tick, run_spec_to_json
from ..startup import (
    GRAPH_NODES,
    Endpoint,
    GraphView,
    StartupWait,
    graph_needs,
    process_groups,
    readers_wanted,
)
from ..wire import topics
from ..wire.bundle import StepSamples, bundle_cdr, bundle_row, step_messages
from ..wire.cdr import (
    as_cdr,
    clock_cdr,
    ground_truth_cdr,
    leading_stamp_ns,
    message_from_cdr,
    valid_stamp_ns,
)
from ..wire.convert import (
    MessageError,
    ReleaseWatch,
    health_msg,
    judge_summary_from_status,
    servo_law_from_msg,
    setpoint_from_msg,
    status_values,
    to_ns,
)
from ..wire.joints import joint_order
from ..wire.markers import MARKER_PERIOD_S, RobotMarkersEncoder
from ..wire.qos import REALTIME_STREAMS, publisher, subscription
from ..wire.reference_tick import KEPT_PARTS, reference_tick_parts, tick_topic
from .base import steady_timer
from .common import (
    EXECUTOR_TURN,
    CountingNode,
    declare_node_parameters,
    exit_process,
    heard,
    node_run_spec,
    node_settings,
    own_values,
    run_node,
)

# lockstep: the ticks whose round trip (sensors out -> torque back) the record's
# tick_round_trip_ms covers: the first 500 s of ticks
ROUND_TRIPS_KEPT = 100_000
HEALTH_NS = 1_000_000_000  # /diagnostics once a second of sim time
# s of sim time after a tick before its controllers' outputs go into the log (they come within
# a tick or two; one not come by then leaves its fields empty)
FOLD_LAG_S = 0.1
FOLD_LAG_NS = to_ns(FOLD_LAG_S)
# the message type of each kept controller output (_take_kept)
KEPT_TYPES = {"status": DiagnosticArray, "zmp": PointStamped, "body": PoseArray, "phase": Header}


def _check_status(values: dict[str, str]) -> None:
    """MessageError unless the result record and the run log (:meth:`MujocoBridgeNode._finish`)
    can read ``values``: a bad status is rejected rather than crashing the end of the run."""
    judge_summary_from_status(values)
    for key, value in values.items():
        try:
            if key.endswith(".count"):
                int(value)
            elif key.endswith(".value"):
                float(value)
        except ValueError as exc:
            raise MessageError(f"status: {key} = {value[:40]!r} is not a number") from exc


class MujocoBridgeNode(CountingNode):
    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("mujoco_bridge", **kwargs)
        values = declare_node_parameters(self, "mujoco_bridge")
        self.mode = values["mode"]
        if values["realtime"] and self.mode != "realtime":
            # mode chooses on every node; the bridge's old bool alone would leave its peers
            # (and its own QoS) in lockstep
            raise ParameterError("mujoco_bridge.realtime is true but mujoco_bridge.mode is "
                                 f"'{self.mode}': give every node -p mode:=realtime (mode "
                                 "chooses lockstep or realtime; realtime is kept for older "
                                 "parameter files)")
        self.realtime_priority = int(values["realtime_priority"])
        self.cpu_latency_us = int(values["cpu_latency_us"])
        self.scheduling = "SCHED_OTHER"  # set by run_nodes once spinning
        spec = node_run_spec("mujoco_bridge", values)
        self.spec = spec
        self.joints = joint_order(spec.robot)  # the names of its JointState messages
        own = own_values("mujoco_bridge", values)
        self.extra = int(values["extra_subscribers"])
        settings = node_settings("mujoco_bridge", values, own)
        noise = noise_from_config(overrides={"mujoco_bridge": own})
        self.settings = settings
        robot = RobotModel(spec.robot)
        setup = RunSetup.from_spec(spec, settings, robot)
        self.plant = Plant(setup, robot, noise=noise, log_window=float(values["log_window"]))
        settle_servo = JointServo(settings.servo, setup.initial_joints)
        self.plant.settle(settle_servo)
        self.hw = self.plant.hw
        self.result_path = values["result_path"]
        # the watchdog on the servo's silence (sim/realtime.py)
        self.servo_watch = ServoSilence(to_ns(float(values["watchdog.servo_timeout"])),
                                        float(values["watchdog.lockstep_patience"]))
        # the damped hold is the servo's own PD law on a fixed command, with more damping
        self.hold_config = dataclasses.replace(settings.servo, kd=tuple(
            float(v) * float(values["watchdog.hold_damping"]) for v in settings.servo.kd))
        self.hold: JointServo | None = None  # the damped hold, once it is on
        self.watchdog: dict | None = None  # what the watchdog did (result record)
        self.zero_torque_steps = 0
        self.dt_ns = to_ns(settings.physics_dt)
        self.tick_ns = to_ns(settings.pattern.dt)
        self.n_steps = int(round(spec.duration / settings.physics_dt))
        self.step_index = 0
        # the torque the robot stood on at the end of settling: a step before the servo's
        # first command (realtime) never runs on zero torque
        self.effort: np.ndarray = settle_servo.torque.copy()
        self.efforts: dict[int, np.ndarray] = {}
        self.missed = 0
        # lockstep, servo apart: wall s from a tick's sensors out to its setpoint in
        self.round_trips = array("d")  # s, at most ROUND_TRIPS_KEPT (0.8 MB)
        self._sent_at = 0.0
        self.rejected = 0
        self.finished = False
        self.exit_code = 0
        self.started = False
        self.pacer = Pacer(settings.physics_dt)  # realtime: the steps on the wall clock
        self.last_progress = time.monotonic()
        rt = self.mode == "realtime"  # sensor streams best-effort then (wire.qos)
        self.pub_joints = publisher(self, JointState, topics.JOINT_STATES, rt)
        self.pub_imu = publisher(self, Imu, topics.IMU, rt)
        self.pub_wrench = {s: publisher(self, WrenchStamped, topics.WRENCH[s], rt)
                           for s in SIDES}
        self.stream_pubs = {topics.IMU: self.pub_imu, topics.JOINT_STATES: self.pub_joints,
                            **{topics.WRENCH[s]: self.pub_wrench[s] for s in SIDES}}
        self.pub_clock = publisher(self, Clock, topics.CLOCK, rt)
        self.clock_ns = to_ns(float(values["clock_period"]))
        self.pub_bundle = publisher(self, Float64MultiArray, topics.SENSOR_BUNDLE, rt)
        self.bundle_rows: list[np.ndarray] = []  # the steps since the last tick's instant
        self.pub_truth = publisher(self, JointState, topics.GROUND_TRUTH)
        self.pub_spec = publisher(self, String, topics.RUN_SPEC)
        self.pub_markers = publisher(self, MarkerArray, topics.ROBOT_MARKERS)
        self.pub_health = publisher(self, DiagnosticArray, topics.DIAGNOSTICS)
        self.poser = ShapePoser(self.hw.model)
        self.markers_encoder = RobotMarkersEncoder(self.poser.shapes)
        self.marker_ns = to_ns(MARKER_PERIOD_S)
        self.pub_spec.publish(String(data=run_spec_to_json(spec)))
        # the servo in another process: its law, run here on every step (attach_servo drops it
        # when the servo is beside), from its setpoints (step ns: joint command, None a hold)
        self.driver: JointServo | None = JointServo(settings.servo, setup.initial_joints)
        self.setpoints: dict[int, np.ndarray | None] = {}
        self.command_step_ns = 0  # the step at which the driver's newest command took effect
        self.setpoint_ticks = 0  # realtime: ticks stepped by the driver
        self.late_setpoint_ticks = 0  # ... more than one tick after the last command's step
        self.late_setpoints = 0  # realtime: setpoints taken after their step
        self.driver_subs = [
            subscription(self, JointState, topics.SERVO_SETPOINT, self.on_setpoint,
                         realtime=self.mode == "realtime"),
            subscription(self, JointState, topics.SERVO_LAW, self.on_servo_law)]
        # what the controllers did, kept by stamp as it came (CDR bytes; a message when handed
        # over by a call) until its tick goes into the run's log (plots, report) FOLD_LAG_S
        # later, decoded in the work deferred after a tick (_fold_kept): kept to the end, an
        # hour's statuses were gigabytes and minutes of decoding
        self.by_stamp: dict[str, dict[int, object]] = {"status": {}, "zmp": {}, "body": {},
                                                        "phase": {}}
        self._last_status: tuple[int, dict[str, str]] = (-1, {})  # the newest read, by stamp
        self.releases = ReleaseWatch()  # the operator's released stops, for the result record
        self.kept_subs = [subscription(self, DiagnosticArray, topics.STATUS, self.on_status,
                                       raw=True)]
        # the stop's references it logs, a tick's parts in one message (wire.reference_tick)
        self.kept_subs.append(subscription(self, UInt8MultiArray, tick_topic(topics.SUSPENSION),
                                           self.on_suspension_tick, raw=True))
        self.sensors = self.plant.read_sensors()
        self.servo_link: Any = None  # the JointServoNode of this process (attach_servo)
        self.sensor_link: Any = None  # the controllers' SensorCache here (hand_sensors_to)
        # called with each step's instant (ns) as its sensors go out, as /clock carries it
        self.step_listeners: list[Callable[[int], None]] = []
        # realtime, one loop: work that can wait for the slack between steps (defer)
        self.slack = SlackQueue()
        # start-up (startup.py): what the first step waits for follows from the layout and
        # the nodes linked to this one by calls (attach_servo, attach_controllers)
        self.layout = values["process_layout"]
        try:
            process_groups(self.layout)
        except ValueError as exc:
            raise ParameterError(f"mujoco_bridge.process_layout: {exc}") from exc
        self.beside: set[str] = set()
        self.heard_topics: set[str] = set()  # what the nodes apart sent before the first step
        self.startup_timeout = float(values["startup_timeout"])
        self.startup: StartupWait | None = None  # made at the first look, once linked
        self._stepping = False  # inside _run_lockstep
        # with the sensors handed by call, lockstep: the steps run inside the controllers' calls
        # and give the executor a turn once a tick, then go on from the spin loop
        # (next_deadline: a timer or a guard condition to go on from would starve the other
        # events, the events executor running a timer that is due again before them);
        # realtime: a catch-up of more than a tick of steps gives it a turn once a tick
        self._steps_per_turn: int | None = None  # steps between such turns (None: no limit)
        self._turn_taken = False  # stopped for the executor's turn, to go on after it
        self.deadline_missed = 0  # realtime: steps late or without the servo's torque
        # realtime: the hypervisor's stolen time, per second of steps
        self.steal = StealMeter(int(round(1.0 / self.settings.physics_dt)))
        # realtime: each step's own duration, the tick's steps apart
        self.durations = StepDurations(self.tick_ns // self.dt_ns)
        # on the wall clock, also under use_sim_time: /clock comes from this node's steps
        self.wait_timer = steady_timer(self, 0.05, self._wait_for_graph)
        self.step_timer = None  # lockstep: the watchdog's

    def attach_servo(self, servo: Any) -> None:
        """The joint servo runs in this process: each step's joint sample goes to
        ``servo.push`` and its torque comes back through :meth:`_on_torque`."""
        self.servo_link = servo
        servo.attach(self._on_torque)
        for sub in self.driver_subs:  # the torque comes by the call
            self.destroy_subscription(sub)
        self.driver_subs = []
        self.driver = None
        self.beside.add("joint_servo")

    def attach_controllers(self) -> None:
        """Every node runs in this process: their commands and servo errors pass by calls
        (:func:`~.compose.link`), so no topic between them needs a reader."""
        self.beside.update(GRAPH_NODES)
        for sub in self.kept_subs:  # the judge's outputs come by keep()
            self.destroy_subscription(sub)
        self.kept_subs = []

    def hand_sensors_to(self, cache: Any) -> None:
        """The 5 ms nodes are in this process: each step's sensor samples go to ``cache.take``
        as they are published (its subscriptions are dropped), and the controllers' tick runs
        inside the step, as ros2_control runs read -> update -> write in one thread. Realtime:
        work that can wait goes into the slack between steps (:meth:`defer`). Lockstep: the
        steps go back to the executor once a tick (services, parameters, timers), as they did
        when the sensors came through it."""
        self.sensor_link = cache
        cache.unsubscribe()
        if self.mode == "realtime":
            self.defer = self.slack.defer
            self.defer_soon = self._defer_soon
        self._steps_per_turn = self.tick_ns // self.dt_ns

    # ------------------------------------------------------------------ start-up
    @property
    def _wanted_subscribers(self) -> dict[str, int]:
        """Topic -> the readers of the graph's nodes in other processes that the first step
        waits for (0 for any other topic)."""
        return Counter(readers_wanted(graph_needs(self.layout, self.beside, self.extra)))

    def _graph_view(self, wait: StartupWait) -> GraphView:
        """What the graph shows now of what ``wait`` looks for."""
        def endpoints(infos: list) -> tuple[Endpoint, ...]:
            return tuple(Endpoint(i.node_name, i.qos_profile.reliability
                                  == ReliabilityPolicy.RELIABLE) for i in infos)

        readers, writers = wait.lookups()
        return GraphView(
            nodes=frozenset(name for name, _ in self.get_node_names_and_namespaces()),
            readers={t: endpoints(self.get_subscriptions_info_by_topic(t)) for t in readers},
            writers={t: endpoints(self.get_publishers_info_by_topic(t)) for t in writers},
            heard=frozenset(self.heard_topics))

    def _wait_for_graph(self) -> None:
        """Every 50 ms (steady clock) until the run starts: one look at the graph."""
        if self.started or self.finished:
            return
        if self.startup is None:  # the first look: the nodes of this process are linked
            self.startup = StartupWait(graph_needs(self.layout, self.beside, self.extra),
                                       self.startup_timeout, self.mode, REALTIME_STREAMS)
        verdict = self.startup.update(self._graph_view(self.startup), time.monotonic())
        if verdict.info is not None:
            self.get_logger().info(verdict.info)
        if verdict.error is not None:
            self.get_logger().error(verdict.error)
            self.destroy_timer(self.wait_timer)
            self.exit_code = verdict.exit_code
            self.finished = True  # run_nodes ends the process: no step, no result record
            return
        if not verdict.start:
            return
        self.started = True
        self.destroy_timer(self.wait_timer)
        self.get_logger().info(f"graph connected; {self.mode} run of {self.spec.duration} s")
        self.pacer.start(time.perf_counter())
        self.servo_watch.restart_wall()
        self._begin_step()
        if self.mode == "realtime":
            # stepped by the spin loop at each step's instant (next_deadline), the first one
            # period from now: counted from before the first sensors went out, every step
            # would start that much late, half the 1 ms of slack gone before any jitter
            self.pacer.start(time.perf_counter() + self.settings.physics_dt)
            self.steal = StealMeter(self.steal.steps_per_second)  # from the first step
        else:
            # the watchdog's patience is wall seconds: a steady timer (use_sim_time or not)
            self.step_timer = steady_timer(self, 0.05, self._watchdog)

    # ------------------------------------------------------------------ stepping
    def _begin_step(self) -> None:
        """Sensors of the current step out: events, record, publish."""
        plant, s = self.plant, self.sensors
        if plant.has_events:
            plant.apply_events(s, self._on_event)
        t_ns = self.step_index * self.dt_ns
        t = t_ns / 1e9
        if t_ns % self.tick_ns == 0:
            truth, scored = plant.take_truth(s)
            self.defer(lambda: self._score(truth, scored))
            if self.finished:  # a fall, noticed at once
                return
            if t_ns % self.marker_ns == 0 and heard(self.pub_markers):
                self.defer(lambda: self._publish_markers(t, truth.qpos))
            if t_ns % HEALTH_NS == 0 and heard(self.pub_health):
                self.defer(lambda: self._publish_health(t))
        if t_ns % self.clock_ns == 0 and heard(self.pub_clock):  # not made for no one
            self.pub_clock.publish(clock_cdr(t))
        for listener in self.step_listeners:
            listener(t_ns)
        # the 1 kHz sensors as CDR bytes (wire.cdr: the same messages, packed directly)
        imu = None if "imu" in plant.sensor_faults.dropped else (s.gyro, s.accel)
        step = StepSamples(to_ns(t), imu, dict(s.wrenches), (s.joint_pos, s.joint_vel))
        link = self.sensor_link
        pubs = self.stream_pubs
        for topic, sample, encode in step_messages(step, self.effort, joints=self.joints):
            pub = pubs[topic]
            if heard(pub):
                pub.publish(encode())
            if link is not None:  # the controllers of this process take it by a call
                link.take_sample(topic, step.stamp_ns, sample, encode)
        if heard(self.pub_bundle):  # the 5 ms nodes of another process: once a tick
            self.bundle_rows.append(bundle_row(step))
            if t_ns % self.tick_ns == 0:
                self.pub_bundle.publish(bundle_cdr(self.bundle_rows))
                self.bundle_rows = []
        elif self.bundle_rows:
            self.bundle_rows = []
        self._sent_at = time.perf_counter()
        if self.servo_link is not None:  # its torque may come back at once (_on_torque)
            self.servo_link.push(t_ns, s.joint_pos.copy(), s.joint_vel.copy())

    def defer(self, job: Callable[[], None]) -> None:
        """Work that is not the step's own (scoring, publishing for others): done at once, or,
        in one realtime loop with the controllers (hand_sensors_to), in the slack before a
        later step (:meth:`_use_slack`), as ros2_control leaves logging to a thread of its
        own: the step after a tick then starts on time."""
        job()

    def defer_soon(self, job: Callable[[], None]) -> None:
        """Work that another process waits for: like :meth:`defer`, but in one realtime loop
        run first in the slack, and at most ``SOON_STEPS`` steps after it was deferred
        whatever the slack."""
        job()

    def _defer_soon(self, job: Callable[[], None]) -> None:
        self.slack.defer_soon(self.step_index, job)

    def _use_slack(self, drain: bool = False) -> None:
        """The deferred jobs that fit before the next step (:class:`~..sim.realtime.SlackQueue`)."""
        self.slack.run(self.step_index, self.pacer.deadline(self.step_index), drain)

    def _score(self, truth: GroundTruth, scored: SensorReading) -> None:
        self.plant.score(truth, scored)
        self._fold_kept()
        if heard(self.pub_truth):  # scored here: the topic is for bags and tools
            self.pub_truth.publish(ground_truth_cdr(truth))
        if self.plant.fell:
            self._finish()

    def _publish_health(self, t: float) -> None:
        """``/diagnostics``: the run's timing so far and this process's memory (a soak reads
        them a minute apart: bench/bench_soak.py)."""
        if self.servo_link is not None:
            late, ticks = self.servo_link.late_ticks, self.servo_link.ticks
        else:
            late, ticks = self.late_setpoint_ticks, self.setpoint_ticks
        values = {
            "mode": self.mode, "sim_time_s": f"{t:.3f}",
            "wall_time_s": f"{time.perf_counter() - self.pacer.wall0:.3f}",
            "physics_steps": str(self.step_index), "late_start_steps": str(self.pacer.late_starts),
            "resyncs": str(self.pacer.resyncs), "command_ticks": str(ticks),
            "late_command_ticks": str(late),
            "cpu_steal_s": f"{self.steal.stolen_ticks / self.steal.hz:.2f}",
            # the late steps of the seconds the hypervisor stole from (not the loop's own)
            "late_start_steps_in_seconds_with_steal": str(self.steal.late_in_stolen_seconds),
            "rss_mb": f"{resident_mb() or 0.0:.1f}",
        }
        self.pub_health.publish(health_msg(t, values))

    def _publish_markers(self, t: float, qpos: np.ndarray) -> None:
        """``viz/robot`` for the state ``qpos`` at sim time ``t`` (the ground truth's)."""
        pos, quat = self.poser.poses(qpos)
        self.pub_markers.publish(self.markers_encoder.encode(t, pos, quat))

    def _advance(self, torque: np.ndarray) -> None:
        # any() of plain floats, as the one-process loop (np.any costs several us per step)
        if not any(torque.tolist()) and self.plant.fell is None:
            self.zero_torque_steps += 1  # the robot would go limp: must stay 0
        self.effort = torque
        self.hw.step(torque)
        self.step_index += 1
        self.sensors = self.plant.read_sensors()
        if self.step_index >= self.n_steps:
            self._finish()
            return
        self._begin_step()
        now = time.monotonic()
        if now - self.last_progress > 5.0:
            self.last_progress = now
            self.get_logger().info(f"sim time {self.step_index * self.dt_ns * 1e-9:.2f} s")

    def _on_event(self, event: Any) -> None:
        """A scenario event the plant leaves to its caller: a weakened motor is the driver's
        (the servo weakens its own copy of the law at the same step)."""
        if event.kind == "servo_weak" and self.driver is not None:
            self.driver.set_torque_limit(
                event.joint, event.fraction * self.settings.servo.torque_limit[event.joint])

    def _heard_servo(self, t_ns: int, started: bool = True) -> bool:
        """The servo spoke (a torque or a setpoint for ``t_ns``): feeds the watchdog, which
        guards it from its first torque or joint command on (``started``; the holds of a servo
        apart before the graph's first command are its start-up). False once the run is over
        or the hold is on (a servo that comes back is not trusted)."""
        if self.finished or self.hold is not None:
            return False
        self.servo_watch.heard(t_ns, started)
        return True

    def _on_torque(self, t_ns: int, torque: np.ndarray) -> None:
        """The torque of the servo in this process for the step at ``t_ns`` (by a call)."""
        if not self._heard_servo(t_ns):
            return
        if self.mode == "lockstep" and t_ns != self.step_index * self.dt_ns:
            self.rejected += 1  # a stale or duplicate command: not for this step
            return
        self.efforts[t_ns] = torque
        if self.mode == "lockstep":
            self._run_lockstep()

    def on_setpoint(self, msg: JointState) -> None:
        try:
            t_ns, q = setpoint_from_msg(msg, joints=self.joints)
        except MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f"rejected servo setpoint: {exc}", throttle_duration_sec=1.0)
            return
        self.take_setpoint(t_ns, q)

    def take_setpoint(self, t_ns: int, q: np.ndarray | None) -> None:
        """The servo's setpoint for the step at ``t_ns``: the joint command its law moves to from
        then on (rad), or None, a hold (the last command stays)."""
        if self.driver is None or not self._heard_servo(t_ns, started=q is not None):
            return
        if self.mode == "realtime":
            if q is not None:  # a hold only says that the servo lives
                self.setpoints[t_ns] = q
            return
        if t_ns < self.step_index * self.dt_ns or t_ns % self.tick_ns:
            self.rejected += 1  # lockstep: one per tick, for a step still to come
            return
        if t_ns == self.step_index * self.dt_ns and len(self.round_trips) < ROUND_TRIPS_KEPT:
            self.round_trips.append(time.perf_counter() - self._sent_at)
        self.setpoints[t_ns] = q
        self._run_lockstep()

    def on_servo_law(self, msg: JointState) -> None:
        """``servo/law``: the servo's gains and limits, for the driver's copy of its law."""
        try:
            kp, kd, limit = servo_law_from_msg(msg, joints=self.joints)
        except MessageError as exc:
            self.rejected += 1
            self.get_logger().error(f"rejected servo law: {exc}")
            return
        self.heard_topics.add(topics.SERVO_LAW)  # the servo apart is up (start-up)
        if self.driver is not None:
            self.driver.set_law(kp, kd, limit)

    def _driver_torque(self, t_ns: int) -> np.ndarray | None:
        """The driver's torque for the step at ``t_ns``: its law on this step's joint sample,
        after the setpoint of this step (lockstep: None while the tick's has not come) or the
        newest due one (realtime)."""
        driver = self.driver
        if self.mode == "lockstep":
            if t_ns % self.tick_ns == 0:
                if t_ns not in self.setpoints:
                    return None
                q = self.setpoints.pop(t_ns)
                if q is not None:
                    driver.set_command(q)
        else:
            due = [k for k in self.setpoints if k <= t_ns]
            if due:
                key = max(due)
                driver.set_command(self.setpoints[key])
                self.late_setpoints += key < t_ns
                self.command_step_ns = t_ns
                self.setpoints = {k: v for k, v in self.setpoints.items() if k > key}
            if t_ns % self.tick_ns == 0:
                self.setpoint_ticks += 1
                self.late_setpoint_ticks += t_ns - self.command_step_ns > self.tick_ns
        return driver.step(self.sensors.joint_pos, self.sensors.joint_vel)

    def _run_lockstep(self) -> None:
        """Step while the torque of the step is there. One loop, not a call per step: a servo
        in this process hands the next torque back from inside :meth:`_advance`, a driver
        here steps on until the next tick's setpoint; with the sensors handed by call, a tick
        of steps at a time (then the executor's turn, :meth:`hand_sensors_to`)."""
        if self._stepping:
            return
        self._stepping = True
        try:
            stepped = 0
            while not self.finished and self.hold is None:
                if self._steps_per_turn is not None and stepped >= self._steps_per_turn:
                    self._turn_taken = True  # on from here after the executor's turn
                    return
                stepped += 1
                t_ns = self.step_index * self.dt_ns
                torque = (self.efforts.pop(t_ns, None) if self.driver is None
                          else self._driver_torque(t_ns))
                if torque is None:
                    return  # the servo waits for its command of this tick
                self._advance(torque)
        finally:
            self._stepping = False

    def next_deadline(self) -> float | None:
        """Realtime: the ``time.perf_counter()`` instant of the next step, at which the spin
        loop calls :meth:`on_deadline` (the executor waits for messages until then, in its
        own thread and priority: no 1 kHz timer to wake through the executor's timer thread).
        :data:`~.common.EXECUTOR_TURN` while the steps wait for the executor's turn (lockstep
        once a tick; realtime after each tick of a catch-up). None: nothing to pace."""
        if self._turn_taken and not self.finished:
            return EXECUTOR_TURN
        if self.mode != "realtime" or not self.started or self.finished:
            return None
        return self.pacer.deadline(self.step_index)

    def on_deadline(self) -> None:
        """The steps due by now on the wall clock (one, unless a step started late); lockstep:
        the next tick of steps."""
        self._turn_taken = False
        if self.mode != "realtime":
            self._run_lockstep()
            return
        due = self.pacer.due(self.step_index)
        if self._steps_per_turn is not None and due > self._steps_per_turn:
            # a catch-up gives the executor a turn once a tick of steps: what another process
            # sends (a pattern generator's references to the judge here) comes in meanwhile;
            # run through at once, the sensors ran 10 ms past the references the judge had and
            # it gave up on them (a stall of 30 ms of this process did it)
            due = self._steps_per_turn
            self._turn_taken = True
        for _ in range(due):
            if self.finished:
                return
            start, index = time.perf_counter(), self.step_index
            late = self.pacer.started_late(index, start)
            self.deadline_missed += late  # before the step: the last one writes the record
            missing = self._realtime_step()
            self.durations.add(index, time.perf_counter() - start)
            self.deadline_missed += missing and not late
            # after each step, a catch-up's too: behind its time only the jobs due whatever
            # the slack run (a reference made in the slack is due within SOON_STEPS steps,
            # and a catch-up of up to RESYNC_STEPS steps would run through the lead it has)
            self._use_slack()
        self.steal.at_step(self.step_index, self.pacer.late_starts)

    def _realtime_step(self) -> bool:
        """One step on the latest torque; True when the servo's torque for it was missing."""
        t_ns = self.step_index * self.dt_ns
        watch = self.servo_watch
        if self.hold is None and watch.silent_for_sim(t_ns):
            self._start_hold(f"nothing from the servo for {watch.timeout_ns / 1e6:.0f} ms "
                             "of sim time")
        if self.hold is not None:
            self._advance(self._hold_torque())
            return False
        if self.driver is not None:  # the law evaluated here: never without its torque
            self._advance(self._driver_torque(t_ns))
            return False
        torque = self.efforts.pop(t_ns, None)
        missing = torque is None
        if missing:
            self.missed += 1
            torque = self.effort  # the last one (the settled stance's before the first)
        self.efforts = {k: v for k, v in self.efforts.items() if k > t_ns}
        self._advance(torque)
        return missing

    def _watchdog(self) -> None:
        if self.finished or self.hold is not None:
            return
        watch = self.servo_watch
        if self.servo_link is not None and watch.wall_waited() > watch.patience_s:
            # a servo beside waiting for its command decides on its own, shorter patience first:
            # after a stall of this process both are due, and the order of the two timers would
            # otherwise decide which one acts (its hold then keeps the torque coming)
            self.servo_link.poll()
        if watch.silent_for_wall():
            self._start_hold(f"nothing from the servo for step "
                             f"{self.step_index * self.dt_ns * 1e-9:.3f} s in {watch.patience_s} s")
            self.hold_timer = self.create_timer(0.001, self._hold_steps)

    # ------------------------------------------------------------------ the damped hold
    def _start_hold(self, reason: str) -> None:
        q, _ = self.hw.joint_state()
        self.hold = JointServo(self.hold_config, q)
        t = self.step_index * self.dt_ns * 1e-9
        self.watchdog = {"action": "damped_hold", "t": t, "reason": reason}
        self.get_logger().error(f"servo watchdog at {t:.3f} s: {reason}; damped hold of every "
                                "joint about its present angle")

    def _hold_torque(self) -> np.ndarray:
        return self.hold.step(*self.hw.joint_state())

    def _hold_steps(self) -> None:
        """Lockstep after the watchdog: the bridge steps on its own, a few steps per call."""
        for _ in range(5):
            if self.finished:
                return
            self._advance(self._hold_torque())

    def on_status(self, data: bytes | DiagnosticArray) -> None:
        self.keep("status", data)

    def on_suspension_tick(self, data: bytes | object) -> None:
        """``suspension/tick``: the parts the run log keeps (zmp_reference, body, phase)."""
        try:
            parts = reference_tick_parts(as_cdr(data))
        except MessageError:
            self.rejected += 1
            return
        for part, key in KEPT_PARTS.items():
            self.keep(key, parts[part])

    def keep(self, key: str, data: bytes | object) -> None:
        """A tick's controller output ``key`` (status, zmp, body, phase): its CDR bytes, or the
        message (handed over by a call in this process, or given by a test)."""
        if isinstance(data, bytes):
            ns = leading_stamp_ns(data)
        else:
            st = getattr(data, "header", data).stamp  # a Header is its own
            ns = valid_stamp_ns(st.sec, st.nanosec)
        if ns is None:
            self.rejected += 1
            return
        self.by_stamp[key][ns] = data

    def _fold_kept(self, final: bool = False) -> None:
        """Complete the log's ticks with the controllers' outputs of their stamp (the tick at
        t is stamped t + one period), those FOLD_LAG_S old or more (``final``: all), and drop
        what was kept for them. An output that cannot be read, or a status the result record
        could not use, is counted as rejected and left out; one that never came leaves its
        tick's fields empty, as a bag's report does."""
        log = self.plant.log
        if not log.t:
            return
        first = log.truth_ticks - len(log.t)  # the tick of log.t[0]
        log.judge_ticks = max(log.judge_ticks, first)  # (a window never drops unfolded ticks)
        newest = to_ns(log.t[-1])
        while log.judge_ticks < log.truth_ticks:
            t_ns = to_ns(log.t[log.judge_ticks - first])
            if not final and t_ns + FOLD_LAG_NS > newest:
                break
            key = t_ns + self.tick_ns
            status = self._take_kept("status", key)
            complete_tick(log, status or {}, self._take_kept("zmp", key),
                          self._take_kept("body", key), self._take_kept("phase", key))
            for kept in self.by_stamp.values():  # older ones no logged tick will use
                while kept and next(iter(kept)) <= key:
                    del kept[next(iter(kept))]

    def _take_kept(self, key: str, ns: int) -> object | None:
        """The kept output ``key`` stamped ``ns``, decoded (statuses as their values), and
        gone from the store; None if none came or it cannot be read."""
        data = self.by_stamp[key].pop(ns, None)
        if data is None:
            return None
        try:
            msg = message_from_cdr(data, KEPT_TYPES[key]) if isinstance(data, bytes) else data
            if key == "status":
                msg = status_values(msg)
                _check_status(msg)
        except MessageError:
            self.rejected += 1
            return None
        if key == "status" and ns > self._last_status[0]:
            self._last_status = (ns, msg)
            if self.releases.see(ns, msg):  # a stop released: its steps, while the window has them
                stop = self.releases.released[-1]
                stop["steps_after_judge"] = self.plant.recorder.steps_between(
                    stop["t_judge"], stop["t_release"])
        return msg

    # ------------------------------------------------------------------ the end
    def _finish(self) -> None:
        if self.finished:
            return
        self.finished = True
        wall = time.perf_counter() - self.pacer.wall0
        self._use_slack(drain=True)
        self._fold_kept(final=True)
        for ns in sorted(self.by_stamp["status"], reverse=True):  # past the last logged tick
            if ns > self._last_status[0] and self._take_kept("status", ns) is not None:
                break
        judge = judge_summary_from_status(self._last_status[1])
        judge["released_stops"] = self.releases.released
        result = self.plant.result(judge, wall, self.mode)
        steps = max(self.step_index, 1)
        result["physics_steps"] = self.step_index
        result["torque_missing_steps"] = self.missed
        result["late_start_steps"] = self.pacer.late_starts
        result["resyncs"] = self.pacer.resyncs
        if self.mode == "realtime":
            self.steal.at_step(self.step_index, self.pacer.late_starts)  # the last second's end
            result.update(self.steal.figures())
            result["step_duration_ms"] = self.durations.figures()
        result["scheduling"] = self.scheduling
        result["deadline_misses"] = self.deadline_missed
        result["deadline_miss_ratio"] = self.deadline_missed / steps
        if self.servo_link is not None:
            result["late_command_ticks"] = self.servo_link.late_ticks
            result["late_command_ratio"] = self.servo_link.late_ticks / max(
                1, self.servo_link.ticks)
            result["commands_after_their_step"] = self.servo_link.late_commands
        elif self.mode == "realtime":  # the driver's view of the same
            result["late_command_ticks"] = self.late_setpoint_ticks
            result["late_command_ratio"] = self.late_setpoint_ticks / max(1, self.setpoint_ticks)
            result["commands_after_their_step"] = self.late_setpoints
        result["rejected_messages"] = self.rejected
        result["watchdog"] = self.watchdog
        # the servo's own stop when its commands stopped (core/servo_stop.py), when the servo
        # is in this process; apart, its log says it
        result["servo_stop"] = getattr(self.servo_link, "stop_report", None)
        result["zero_torque_steps"] = self.zero_torque_steps
        if self.round_trips:
            rt = np.asarray(self.round_trips) * 1e3
            result["tick_round_trip_ms"] = {  # sensors out -> controllers -> servo -> here
                "median": float(np.median(rt)), "p99": float(np.percentile(rt, 99))}
        if self.result_path:
            path = Path(self.result_path)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(result, indent=2) + "\n")
            import pickle

            with open(path.with_suffix(".log.pkl"), "wb") as f:
                pickle.dump(self.plant.log, f)
        self.get_logger().info(
            f"run ended at {result['sim_time_s']:.3f} s sim ({wall:.1f} s wall): "
            f"fell {result['fell']}, suspended {result['suspended']} ({result['trigger']})")


def main() -> None:
    exit_process(run_node(MujocoBridgeNode))


if __name__ == "__main__":
    main()
