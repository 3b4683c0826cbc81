"""``joint_servo`` node: the 1 kHz PD servo on ``stabilizer/joint_command``, stepping on every
``joint_states`` sample; publishes ``servo/setpoint``, ``servo/law``, ``servo/error`` (and
``servo/effort_command`` for whoever listens).

In one process with the bridge (:mod:`hrp2_suspension.nodes.compose`, the graph's default) the
bridge hands each step's joint sample to :meth:`JointServoNode.push` and gets the torque back by
a call (:meth:`attach`), as a motor driver shares memory with its servo loop. In a process of
its own, the law is evaluated where the motors are, as legged robots with a high-rate driver do
(a per-joint position target, gains and limits sent down; the PD at every driver step): the
servo sends each joint command it takes as a setpoint (``servo/setpoint``, stamped with the step
it takes effect at) and its gains and limits (``servo/law``), and the bridge runs the same law,
:class:`~hrp2_suspension.core.servo.JointServo`, on every step from them. A late command then
holds the target a little longer, never the step. The servo still owns the law: its
parameters, its waits and watchdog, and the error and saturation flags, which it computes by
stepping its own copy on the same joint samples (the two copies take the same commands at the
same steps, so they agree).

Lockstep applies each tick's command from the step of the sensors it was made from, as the
one-process loop does; apart from the bridge the servo answers every tick with a setpoint, a
hold (no positions) when it has no command to give, so the bridge knows when to step on.
Realtime cannot (the command is computed after those sensors went out): a command takes effect
``realtime.command_delay`` (4 ms) after that instant, whenever it came before; a constant
latency, because one that varies from tick to tick (1 or 2 steps, as the controllers' work
varies) drives the servo with setpoints held for uneven times, which shook a 2.8 km/h walk into
a posture suspension where a constant 2 to 5 steps did not. Apart from the bridge each command
goes out as it comes, stamped with that step. With the stabilizer in this process (all five
nodes, :func:`~.compose.link`) the delay is 0: its tick runs inside the step of its sensors.

Watchdog on the command's age: when the stabilizer (or what feeds it) is gone the servo stops
the robot by itself instead of passing zero torque (``watchdog.stop_on_command_loss``,
:mod:`hrp2_suspension.core.servo_stop`): ``land_and_hold`` lowers a lifted foot onto the
support sole's plane and then holds with more damping, ``hold_last`` holds the last command.
Lockstep notices after ``watchdog.lockstep_patience`` wall seconds without the tick's command
(once commands have flowed) and then stops waiting for commands until one comes again; realtime
once the newest command is ``watchdog.command_timeout`` sim seconds old. The stop's commands go
to the motor driver as setpoints, and the damped hold's gains as ``servo/law``. The stop is
logged (an error when it starts, naming what it does; on ``/rosout`` too) and kept in
:attr:`JointServoNode.stop_report` for the result record of a bridge in this process. Any joint
command, even a late one, ends it. Apart from the bridge, a tick without a new command is
answered by a setpoint of the stop or a hold in either mode, so the bridge's watchdog sees a
live servo.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..core.robot import RobotModel
from ..core.servo import JointServo, ServoConfig
from ..core.servo_stop import STOP_LOG_MARK, ServoStop, ServoStopConfig
from ..run_setup import RunSetup
from ..spec import Settings
from ..startup import ARM_AFTER
from ..wire import topics
from ..wire.bundle import bundle_from_cdr
from ..wire.cdr import (
    as_cdr,
    effort_cdr,
    joints_from_cdr,
    leading_stamp_ns,
    servo_error_cdr,
    setpoint_cdr,
)
from ..wire.convert import (
    MessageError,
    joints_from_msg,
    servo_law_msg,
    stamp_ns,
    to_ns,
)
from ..wire.qos import publisher, subscription
from .base import ControllerNode, Patience, steady_timer
from .common import exit_process, heard, run_node


class JointServoNode(ControllerNode):
    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("joint_servo", **kwargs)
        settings, spec = self.settings, self.spec
        self.config: ServoConfig = settings.servo
        # the initial command is the pattern's first pose, as the bridge sets the robot
        self.robot = RobotModel(self.spec.robot)  # the servo stop's leg kinematics
        setup = RunSetup.from_spec(spec, settings, self.robot)
        self.servo = JointServo(self.config, setup.initial_joints)
        self.events = setup.events("servo_weak")
        self.tick_ns = to_ns(settings.pattern.dt)
        self.step_ns = to_ns(settings.servo.dt)
        self.commands: dict[int, np.ndarray] = {}
        # joint samples (stamp ns, q, dq; q None: a message that could not be read) to step on
        self.pending: list[tuple[int, np.ndarray | None, np.ndarray | None]] = []
        self.deliver: Callable[[int, np.ndarray], None] | None = None  # attach()
        self.rejected = 0
        self.patience = Patience(float(self.params["watchdog.lockstep_patience"]))
        self.command_timeout_ns = to_ns(float(self.params["watchdog.command_timeout"]))
        self.last_command_ns = 0  # stamp of the command in use
        self.commands_taken = 0  # joint commands come (realtime: the watchdog guards from the
        # ARM_AFTER-th on)
        self.holding = False  # the watchdog's stop is on (no commands)
        self.holds = 0  # times it started a stop
        self.stop_config = ServoStopConfig(
            mode=str(self.params["watchdog.stop_on_command_loss"]))
        self.stop: ServoStop | None = None  # the stop of the present command loss
        self.stop_report: dict[str, object] | None = None  # the last stop's, for the result
        self._stop_due: tuple[int, np.ndarray] | None = None  # realtime: (step ns, command)
        self._kd_factor = 1.0  # the damped hold's kd over the parameter's
        self.ticks = 0  # 5 ms ticks stepped into
        self.late_ticks = 0  # realtime: ticks without the previous tick's command
        self.command_delay_ns = to_ns(float(self.params["realtime.command_delay"]))
        self.late_commands = 0  # realtime: commands that took effect after their step
        self.patience_timer = steady_timer(self, 0.05, self._drain)
        # as bytes: a 1 kHz message read in place, not built field by field (wire.cdr)
        self.joints_sub = subscription(self, JointState, topics.JOINT_STATES, self.on_joints,
                                       realtime=not self.lockstep, raw=True)
        # the same samples a tick at a time from our bridge (wire.bundle): joint_states goes
        # at the first bundle (a delivery per sample cost this process most of its time)
        self.bundle_sub = subscription(self, Float64MultiArray, topics.SENSOR_BUNDLE,
                                       self.on_bundle, realtime=not self.lockstep, raw=True)
        self.bundled = False
        self.last_sample_ns = -1  # the newest joint sample taken
        self.command_sub = subscription(self, JointState, topics.JOINT_COMMAND, self.on_command,
                                        realtime=not self.lockstep)
        # the motion suspension node in this process takes servo/error by a call (compose):
        # error_to(stamp ns, max |error| rad, any joint saturated)
        self.error_to: Callable[[int, float, bool], None] | None = None
        self.effort_pub = publisher(self, JointState, topics.EFFORT_COMMAND)
        self.error_pub = publisher(self, JointState, topics.SERVO_ERROR)
        self.setpoint_pub = publisher(self, JointState, topics.SERVO_SETPOINT,
                                      realtime=not self.lockstep)
        self.law_pub = publisher(self, JointState, topics.SERVO_LAW)
        self.last_step_ns = 0  # the step of the last joint sample stepped on
        self._sent_in_tick = False  # realtime: a command went out as a setpoint this tick
        self._publish_law()

    def apply_settings(self, settings: Settings) -> None:
        """Live: the PD gains kp and kd (the torque limits are the plant's to weaken)."""
        self.config = settings.servo
        self._set_gains()

    def _set_gains(self, kd_factor: float | None = None) -> None:
        """The parameters' gains, kd times ``kd_factor`` (default: the present one), for this
        servo and its motor driver."""
        if kd_factor is not None:
            self._kd_factor = kd_factor
        self.servo.set_gains(self.config.kp,
                             tuple(v * self._kd_factor for v in self.config.kd))
        self._publish_law()

    def _publish_law(self) -> None:
        """``servo/law``: the gains and limits in force, for a motor driver that evaluates
        this law (latched: the latest only)."""
        servo = self.servo
        self.law_pub.publish(servo_law_msg(self.last_step_ns / 1e9, servo.kp, servo.kd,
                                           servo.limit, joints=self.joints))

    def _send_setpoint(self, t_ns: int, q: np.ndarray | None) -> None:
        """``servo/setpoint``: ``q`` takes effect at the step at ``t_ns`` (None: a hold). For
        the bridge when it is in another process; otherwise only for whoever listens."""
        if self.deliver is None or heard(self.setpoint_pub):
            self.setpoint_pub.publish(setpoint_cdr(t_ns / 1e9, q, joints=self.joints))

    def attach(self, deliver: Callable[[int, np.ndarray], None]) -> None:
        """In the bridge's process: joint samples come by :meth:`push` instead of
        ``joint_states`` and each step's torque goes to ``deliver(stamp_ns, torque)`` (and on
        ``servo/effort_command`` still, for bags and tools)."""
        self.deliver = deliver
        self.destroy_subscription(self.joints_sub)
        self.destroy_subscription(self.bundle_sub)

    def on_command(self, msg: JointState) -> None:
        try:
            _, q, _ = joints_from_msg(msg, "stabilizer/joint_command", joints=self.joints)
        except MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f"rejected joint command: {exc}",
                                      throttle_duration_sec=1.0)
            return
        self.take_command(stamp_ns(msg.header.stamp), q)

    def take_command(self, t_ns: int, q: np.ndarray) -> None:
        """The joint command (rad) for reference time ``t_ns``: from the topic, or by a call
        from the stabilizer in this process."""
        if t_ns <= self.last_command_ns:
            self.rejected += 1  # late or repeated: its tick has gone
            return
        self.commands[t_ns] = q  # realtime: takes effect at its step (_apply_due)
        self.commands_taken += 1
        if not self.lockstep:  # the driver applies it at the same step
            self._send_setpoint(t_ns - self.tick_ns + self.command_delay_ns, q)
            self._sent_in_tick = True
        self._drain()

    def on_joints(self, data: bytes | JointState) -> None:
        raw = as_cdr(data)
        try:
            # NaN/Inf in a joint is the servo's to handle (it dead-reckons that joint)
            t_ns, q, dq = joints_from_cdr(raw, joints=self.joints)
        except MessageError as exc:
            # no usable measurement (wrong names or lengths): the step holds the last torque
            # rather than guess (the judge sees the rejected joint states itself)
            self.rejected += 1
            self.get_logger().warning(f"rejected joint_states: {exc}", throttle_duration_sec=1.0)
            stamp = leading_stamp_ns(raw)
            if stamp is None:
                return  # not even a stamp: no step to hold the torque at
            t_ns, q, dq = stamp, None, None
        self.push(t_ns, q, dq)

    def on_bundle(self, data: bytes | Float64MultiArray) -> None:
        """``sensors/tick``: the joint samples of a tick's steps, in order; a step whose joint
        sample the hardware did not send is skipped, as a missing message would be."""
        try:
            steps = list(bundle_from_cdr(as_cdr(data)))
        except MessageError as exc:
            self.rejected += 1
            self.get_logger().warning(f"rejected {topics.SENSOR_BUNDLE}: {exc}",
                                      throttle_duration_sec=1.0)
            return
        if not self.bundled:
            self.bundled = True
            self.destroy_subscription(self.joints_sub)
            self.get_logger().info(f"joint samples from {topics.SENSOR_BUNDLE} "
                                   f"({topics.JOINT_STATES} unsubscribed)")
        for step in steps:
            if step.joints is not None and step.stamp_ns > self.last_sample_ns:
                self.push(step.stamp_ns, *step.joints)

    def push(self, t_ns: int, q: np.ndarray | None, dq: np.ndarray | None) -> None:
        """The joint sample of the physics step at ``t_ns`` (rad, rad/s)."""
        self.last_sample_ns = max(self.last_sample_ns, t_ns)
        self.pending.append((t_ns, q, dq))
        self._drain()

    def poll(self) -> None:
        """Run what is due now: the steps whose command is there, or the end of the wait for
        one (``watchdog.lockstep_patience``), as its own timer would."""
        self._drain()

    def _drain(self) -> None:
        while self.pending:
            t_ns, q, dq = self.pending[0]
            if t_ns % self.tick_ns == 0 and not self._take_command(t_ns + self.tick_ns):
                return  # lockstep: wait for the stabilizer's command of this tick
            self.pending.pop(0)
            self._step(t_ns, q, dq)

    def _take_command(self, key: int) -> bool:
        """Set the command for the tick ending at ``key`` (ns); False: wait for it. Lockstep:
        every tick answered is also a setpoint for its step (a hold when no command)."""
        if not self.lockstep:
            self.ticks += 1
            # realtime: each command takes effect at its own step (_apply_due); the previous
            # tick's should be in use by now, else it is more than one tick late
            self.late_ticks += self.last_command_ns < key - self.tick_ns
            # the silence of a stabilizer counts once it has run a while, not from the start
            # (startup.ARM_AFTER)
            if (not self.holding and self.commands_taken >= ARM_AFTER
                    and key - self.last_command_ns > self.command_timeout_ns):
                self._start_holding(key)
            q = self._stop_command(key) if self.holding else None
            if q is not None:  # the stop's, at the step a command of this tick would take
                step = key - self.tick_ns + self.command_delay_ns
                self._stop_due = (step, q)
                self._send_setpoint(step, q)
            elif not self._sent_in_tick:  # no new command this tick: the servo lives, and holds
                self._send_setpoint(key - self.tick_ns, None)
            self._sent_in_tick = False
            return True
        before = self.last_command_ns
        if not self._lockstep_command(key):
            return False
        self.ticks += 1
        new = self.last_command_ns != before
        q = self.servo.target if new else self._stop_command(key)
        if q is not None and not new:
            self.servo.set_command(q)
        self._send_setpoint(key - self.tick_ns, q)
        return True

    def _lockstep_command(self, key: int) -> bool:
        """Lockstep: :meth:`_take_command`'s choice of command."""
        if key in self.commands:
            self._use(key)
            return True
        # lockstep waits; patience only once commands have flowed (the first tick of a graph
        # that is still warming up can take longer than any patience)
        if not self.holding and (self.last_command_ns == 0 or not self.patience.expired(key)):
            return False
        newest = max((k for k in self.commands if k <= key), default=None)
        if newest is not None:
            # the newest there is; a late one still shows the stabilizer is alive, so it ends
            # a hold and lockstep waits for the next tick's command again (a hold that stopped
            # waiting for good would leave a merely slow graph running out of step)
            self._use(newest)
            return True
        if not self.holding:
            self._start_holding(key)
        return True

    def _start_holding(self, key: int) -> None:
        """No command for the tick ending at ``key`` (ns): the stop starts at its sensors'
        instant, from the joints measured and the command in effect."""
        self.holding = True
        self.holds += 1
        self.stop = ServoStop(self.robot, self.stop_config)
        report = self.stop.start((key - self.tick_ns) / 1e9, self.servo.measured,
                                 self.servo.command)
        self.stop_report = report.as_dict()
        if self.stop.damped:
            self._set_gains(self.stop_config.hold_damping)
        self.get_logger().error(
            f"no joint command for {key / 1e9:.3f} s (last {self.last_command_ns / 1e9:.3f}"
            f" s): {STOP_LOG_MARK} {report.text()}")

    def _stop_command(self, key: int) -> np.ndarray | None:
        """While the stop lowers a foot: its command for the tick ending at ``key`` (ns); None
        when it holds (the servo's target stays). The damped hold begins once it landed."""
        stop = self.stop
        if stop is None or not stop.landing:
            return None
        q = stop.command(key / 1e9)
        if stop.damped:
            self._set_gains(self.stop_config.hold_damping)
            self.get_logger().info(f"servo stop: landed at {key / 1e9:.3f} s, damped hold")
        return q

    def _end_stop(self) -> None:
        self.stop = None
        self._stop_due = None
        if self._kd_factor != 1.0:
            self._set_gains(1.0)

    def _apply_due(self, t_ns: int) -> None:
        """Realtime: the newest command whose step has come takes effect at step ``t_ns``: the
        step ``realtime.command_delay`` after the instant of the sensors it was made from (a
        tick before its reference time). One that came after its step counts as late."""
        due = [k for k in self.commands
               if k - self.tick_ns + self.command_delay_ns <= t_ns]
        if due:
            key = max(due)
            self.late_commands += key - self.tick_ns + self.command_delay_ns < t_ns
            self._use(key)

    def _use(self, key: int) -> None:
        self.servo.set_command(self.commands.pop(key))
        self.last_command_ns = key
        if self.holding:
            self.holding = False
            self._end_stop()
            self.get_logger().info(f"joint commands again at {key / 1e9:.3f} s")
        for old in [k for k in self.commands if k < key]:
            del self.commands[old]

    def _step(self, t_ns: int, q: np.ndarray | None, dq: np.ndarray | None) -> None:
        self.die_if_due(t_ns)
        if not self.lockstep:
            self._apply_due(t_ns)
            if self._stop_due is not None and self._stop_due[0] <= t_ns:
                self.servo.set_command(self._stop_due[1])
                self._stop_due = None
        t = t_ns / 1e9
        self.last_step_ns = t_ns
        while self.events and self.events[0].t <= t + 1e-9:
            e = self.events.pop(0)
            self.servo.set_torque_limit(e.joint, e.fraction * self.config.torque_limit[e.joint])
        torque = self.servo.torque if q is None else self.servo.step(q, dq)
        if (t_ns + self.step_ns) % self.tick_ns == 0:
            error, saturated = self.servo.error, self.servo.saturated
            if self.error_to is not None:
                self.error_to(t_ns, float(np.max(np.abs(error))), bool(np.any(saturated)))
            if self.error_to is None or heard(self.error_pub):
                # the message may be built later (defer): this step's values, copied
                args = (t, error.copy(), np.array(torque), saturated.copy())
                self.defer(lambda: self.error_pub.publish(
                    servo_error_cdr(*args, joints=self.joints)))
        # 1 kHz, its bytes packed directly; the motors get the torque by a call or from their
        # driver's copy of the law (setpoints): the topic is for whoever else listens (a bag, a
        # tool) and skipped when no one does
        if heard(self.effort_pub):
            self.effort_pub.publish(effort_cdr(t, torque, joints=self.joints))
        # last: a bridge in this process may step on at once (and push the next sample)
        if self.deliver is not None:
            self.deliver(t_ns, torque)


def main() -> None:
    exit_process(run_node(JointServoNode))


if __name__ == "__main__":
    main()
