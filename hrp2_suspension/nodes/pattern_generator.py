"""``pattern_generator`` node: one Pattern Generator tick per 5 ms of sim time (/clock)."""

from __future__ import annotations

import sys
from typing import Any

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ..core.pattern import PatternGenerator
from ..core.robot import RobotModel
from ..params import settings_from_config
from ..sim.plant import gait_parameters
from . import topics
from .common import (
    CLOCK_QOS,
    MODE,
    PUB_COMMAND_QOS,
    RUN_SPEC,
    declare_node_parameters,
    run_node,
    run_spec_from_json,
)
from .convert import references_to_msgs, stamp_ns, to_ns


def _part_types() -> dict[str, type]:
    from .base import _part_types as types

    return types()


class PatternGeneratorNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("pattern_generator", **kwargs)
        values = declare_node_parameters(self, "pattern_generator", (RUN_SPEC, MODE))
        spec = run_spec_from_json(values["run_spec"])
        settings = settings_from_config(overrides={"pattern_generator": {
            k: v for k, v in values.items() if k not in ("run_spec", "mode")}})
        self.pattern = PatternGenerator(RobotModel(), gait_parameters(spec), settings.pattern)
        self.dt_ns = to_ns(settings.pattern.dt)
        self.next_ns = 0
        self.pubs = {part: self.create_publisher(t, f"{topics.PATTERN}/{part}", PUB_COMMAND_QOS)
                     for part, t in _part_types().items()}
        self.create_subscription(Clock, topics.CLOCK, self.on_clock, CLOCK_QOS)

    def on_clock(self, msg: Clock) -> None:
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
