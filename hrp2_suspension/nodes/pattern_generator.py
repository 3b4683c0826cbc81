"""``pattern_generator`` node: one Pattern Generator tick per 5 ms of sim time (/clock).

Reference faults (``ref_drop``, ``ref_delay``) are injected here, on the way out."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray
from rosgraph_msgs.msg import Clock

from ..core.pattern import PatternGenerator
from ..core.robot import RobotModel
from ..core.types import References
from ..run_setup import RunSetup
from ..sim.faults import REFERENCE_FAULTS
from ..wire import topics
from ..wire.convert import MessageError, restart_from_msg, stamp_ns, to_ns
from ..wire.qos import subscription
from .base import ControllerNode, ReferencePublisher, SensorCache, steady_timer
from .common import exit_process, run_node

MAX_CLOCK_JUMP_NS = 1_000_000_000
REALTIME_START_LEAD = 0.1  # s of references made at the first call in realtime


class PatternGeneratorNode(ControllerNode):
    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("pattern_generator", **kwargs)
        # one model for the setup and the generator, as the loop has
        robot = RobotModel(self.spec.robot)
        setup = RunSetup.from_spec(self.spec, self.settings, robot)
        self.pattern = PatternGenerator(robot, setup.gait, setup.settings.pattern)
        self.dt_ns = to_ns(self.settings.pattern.dt)
        # realtime: references made further ahead leave room for the latency of a process
        # boundary (a reference 1 tick ahead that crossed one came after the judge had given
        # up on it, 10 ms after its tick's sensors, at start-up and after stalls)
        lead = 1 if self.lockstep else int(self.params["realtime.reference_lead"])
        self.lead_ns = lead * self.dt_ns
        # realtime: the first call makes REALTIME_START_LEAD of references, then none until
        # time has caught up with the steady lead: the first ticks of a process that has just
        # started are slow (a killed-to-be generator alone in its process was given up on
        # 30 ms into a run with 15 ms of lead)
        self.start_lead_ns = self.lead_ns if self.lockstep else max(
            self.lead_ns, to_ns(REALTIME_START_LEAD))
        self.next_ns = 0
        self.out = ReferencePublisher(self, topics.PATTERN)  # pattern/tick and the parts
        self.fault = setup.fault_of(REFERENCE_FAULTS)
        self.delayed: list[tuple[int, References]] = []  # (publish at ns, reference)
        # the motion suspension node in this process takes each reference by a call
        self.hand_to: Callable[[list[References]], None] | None = None
        # and is told the latest reference time made, handed on or lost to a fault (follow)
        self.made_to: Callable[[int], None] | None = None
        self.dropped = 0
        self.clock_rejected = 0
        self.clock_sub = subscription(self, Clock, topics.CLOCK, self.on_clock,
                                      realtime=not self.lockstep)
        # an operator's release: (reference time ns after which to walk on, soles, body)
        self.restart: tuple[int, dict[str, np.ndarray], np.ndarray] | None = None
        self.restart_sub = subscription(self, PoseArray, topics.RESTART, self.on_restart)
        if not self.lockstep:
            self.start_timer = steady_timer(self, 0.01, self._send_start_lead)

    def _send_start_lead(self) -> None:
        """Realtime, references for another process: the first REALTIME_START_LEAD of them
        go out once the node spins, before the hardware's first step (transient-local: a
        reader that matches later still gets them). Made at the first /clock instead, the
        first one came too late across processes on a busy machine: the judge gave up on it
        15 ms into the run. A node in this process gets them by call, as it did."""
        self.destroy_timer(self.start_timer)
        if self.hand_to is None and self.next_ns == 0:
            self.on_time(0)

    def follow(self, sensors: SensorCache, hand_to: Callable[[list[References]], None],
               made_to: Callable[[int], None] | None = None) -> None:
        """In one process with the motion suspension node (:mod:`.compose`): keep time by its
        joint samples instead of /clock, and hand it the references of each call by a call
        (``hand_to(refs)``; they are still published on ``pattern/*`` for anyone listening),
        and after each call the reference time made up to (``made_to(ns)``): a reference not
        handed on by then is lost, and the judge need not wait for it."""
        self.destroy_subscription(self.clock_sub)
        # two steps behind the samples: its tick (the reference two ticks on) then falls in a
        # step of its own, neither the controllers' tick nor the step after it (late when the
        # tick ran long), and the reference of a tick is still made three steps before it;
        # in one realtime loop in the slack after that step (compose.link sets defer), but the
        # first ones at once: the first tick, in the first step, needs its own
        lag_ns = 2 * to_ns(self.settings.physics_dt)

        def on_joints(ns: int) -> None:
            if self.next_ns == 0:
                self.on_time(ns - lag_ns)
            else:
                self.defer(lambda: self.on_time(ns - lag_ns))

        sensors.on_joints_stored(on_joints)
        self.hand_to = hand_to
        self.made_to = made_to

    def keep_time_by(self, bridge: Any) -> None:
        """In the bridge's process without a motion_suspension node (a fault's layout, the judge
        apart): keep time by the bridge's steps, the instants /clock carries, instead of /clock
        through DDS back into this process, each tick's work in the bridge's slack, but at
        most a few steps late (``bridge.defer_soon``: made ``realtime.reference_lead`` ticks
        ahead, it can wait that long, not behind the rest of an overloaded loop's work)."""
        self.destroy_subscription(self.clock_sub)
        bridge.step_listeners.append(lambda ns: bridge.defer_soon(lambda: self.on_time(ns)))

    def on_restart(self, msg: PoseArray) -> None:
        """``motion_suspension/restart``: walk on from the stance with the references after
        its time (:meth:`_restart_if_due`)."""
        try:
            self.restart = restart_from_msg(msg)
        except MessageError as exc:
            self._reject(topics.RESTART, exc)
            return
        self.get_logger().info(f"restart from the stance after {self.restart[0] / 1e9:.3f} s")

    def _restart_if_due(self) -> None:
        """Before the tick that makes the reference after the restart's time: the generator
        walks on from the stance (core PatternGenerator.restart). One that came after those
        references were made is an error (the judge then keeps the robot stopped)."""
        t_ns, soles, body = self.restart
        if self.next_ns < t_ns:
            return
        self.restart = None
        if self.next_ns > t_ns:
            self.get_logger().error(
                f"restart after {t_ns / 1e9:.3f} s came with references made up to "
                f"{self.next_ns / 1e9:.3f} s: not restarted")
            return
        self.pattern.restart(soles, body)
        self.get_logger().info(f"walking on from the stance after {t_ns / 1e9:.3f} s")

    def on_clock(self, msg: Clock) -> None:
        self.on_time(stamp_ns(msg.clock))

    def on_time(self, now: int) -> None:
        """Sim time ``now`` (ns) reached: one tick per 5 ms, a tick ahead (realtime:
        ``realtime.reference_lead`` ticks; several at once if the time jumped a little; a jump
        of more than a second is a broken clock: rejected, and the references stop). The
        references depend on time alone: made early, they wait for the sensors of their
        instant at the suspension system instead of the other way round."""
        self.die_if_due(now)
        if now - self.next_ns > MAX_CLOCK_JUMP_NS:
            self.clock_rejected += 1
            self.get_logger().error(
                f"/clock jumped from {self.next_ns / 1e9:.3f} s to {now / 1e9:.3f} s: ignored",
                throttle_duration_sec=1.0)
            return
        due: list[References] = []  # handed on together once made: a node fed by a call
        lead = self.lead_ns if self.next_ns else self.start_lead_ns
        made: int | None = None
        while self.next_ns <= now + lead:  # sees the whole catch-up, not a gap in it
            if self.restart is not None:
                self._restart_if_due()
            ref = self.pattern.tick()
            made = to_ns(ref.t)
            f = self.fault
            if f is not None and f.active(self.next_ns / 1e9):
                if f.kind == "ref_drop":
                    self.dropped += 1
                else:
                    self.delayed.append((self.next_ns + to_ns(f.delay), ref))
            else:
                due.append(ref)
            self.next_ns += self.dt_ns
        while self.delayed and self.delayed[0][0] <= now:
            due.append(self.delayed.pop(0)[1])
        for ref in due:
            self._publish(ref)
        if self.hand_to is not None and due:
            self.hand_to(due)
        if self.made_to is not None and made is not None:
            self.made_to(made)

    def _publish(self, ref: References) -> None:
        # handed on by a call, the messages are for whoever else listens (a bag, a tool):
        # not built when no one does
        self.out.publish(ref, by_call=self.hand_to is not None)


def main() -> None:
    exit_process(run_node(PatternGeneratorNode))


if __name__ == "__main__":
    main()
