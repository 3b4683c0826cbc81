"""``pattern_generator`` node: one Pattern Generator tick per 5 ms of sim time (/clock)."""

from __future__ import annotations

import sys
from typing import Any

from rosgraph_msgs.msg import Clock

from ..core.pattern import PatternGenerator
from ..core.robot import RobotModel
from ..sim.plant import gait_parameters
from . import topics
from .base import ControllerNode, part_types
from .common import CLOCK_QOS, PUB_COMMAND_QOS, run_node
from .convert import references_to_msgs, stamp_ns, to_ns


class PatternGeneratorNode(ControllerNode):
    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("pattern_generator", **kwargs)
        self.pattern = PatternGenerator(RobotModel(), gait_parameters(self.spec),
                                        self.settings.pattern)
        self.dt_ns = to_ns(self.settings.pattern.dt)
        self.next_ns = 0
        self.pubs = {part: self.create_publisher(t, f"{topics.PATTERN}/{part}", PUB_COMMAND_QOS)
                     for part, t in part_types().items()}
        self.create_subscription(Clock, topics.CLOCK, self.on_clock, CLOCK_QOS)

    def on_clock(self, msg: Clock) -> None:
        """One tick per 5 ms of sim time reached (several if /clock jumped)."""
        now = stamp_ns(msg.clock)
        while self.next_ns <= now:
            ref = self.pattern.tick()
            for part, m in references_to_msgs(ref).items():
                self.pubs[part].publish(m)
            self.next_ns += self.dt_ns


def main() -> None:
    sys.exit(run_node(PatternGeneratorNode))


if __name__ == "__main__":
    main()
