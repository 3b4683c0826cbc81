"""``pattern_generator`` node: one Pattern Generator tick per 5 ms of sim time (/clock).

Reference faults (``ref_drop``, ``ref_delay``) are injected here, on the way out."""

from __future__ import annotations

from typing import Any

from rosgraph_msgs.msg import Clock

from ..core.pattern import PatternGenerator
from ..core.robot import RobotModel
from ..run_setup import RunSetup
from ..sim.faults import REFERENCE_FAULTS
from ..wire import topics
from ..wire.convert import references_to_msgs, stamp_ns, to_ns
from ..wire.qos import publisher, subscription
from .base import ControllerNode, part_types
from .common import exit_process, run_node

MAX_CLOCK_JUMP_NS = 1_000_000_000


class PatternGeneratorNode(ControllerNode):
    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("pattern_generator", **kwargs)
        robot = RobotModel()  # one model for the setup and the generator, as the loop has
        setup = RunSetup.from_spec(self.spec, self.settings, robot)
        self.pattern = PatternGenerator(robot, setup.gait, self.settings.pattern)
        self.dt_ns = to_ns(self.settings.pattern.dt)
        self.next_ns = 0
        self.pubs = {part: publisher(self, t, f"{topics.PATTERN}/{part}")
                     for part, t in part_types().items()}
        self.fault = setup.fault_of(REFERENCE_FAULTS)
        self.delayed: list[tuple[int, dict[str, object]]] = []  # (publish at ns, messages)
        self.dropped = 0
        self.clock_rejected = 0
        subscription(self, Clock, topics.CLOCK, self.on_clock, realtime=not self.lockstep)

    def on_clock(self, msg: Clock) -> None:
        """One tick per 5 ms of sim time reached, one tick ahead (several if /clock jumped a
        little; a jump of more than a second is a broken clock: rejected, and the references
        stop). The references depend on time alone: made a tick early, they wait for the
        sensors of their instant at the suspension system instead of the other way round."""
        now = stamp_ns(msg.clock)
        if now - self.next_ns > MAX_CLOCK_JUMP_NS:
            self.clock_rejected += 1
            self.get_logger().error(
                f"/clock jumped from {self.next_ns / 1e9:.3f} s to {now / 1e9:.3f} s: ignored",
                throttle_duration_sec=1.0)
            return
        while self.next_ns <= now + self.dt_ns:
            ref = self.pattern.tick()
            msgs = references_to_msgs(ref)
            f = self.fault
            if f is not None and f.active(self.next_ns / 1e9):
                if f.kind == "ref_drop":
                    self.dropped += 1
                else:
                    self.delayed.append((self.next_ns + to_ns(f.delay), msgs))
            else:
                self._publish(msgs)
            self.next_ns += self.dt_ns
        while self.delayed and self.delayed[0][0] <= now:
            self._publish(self.delayed.pop(0)[1])

    def _publish(self, msgs: dict[str, object]) -> None:
        for part, m in msgs.items():
            self.pubs[part].publish(m)


def main() -> None:
    exit_process(run_node(PatternGeneratorNode))


if __name__ == "__main__":
    main()
