"""``stabilizer`` node: posture/ZMP feedback on ``suspension/*`` -> ``stabilizer/joint_command``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import JointState

from ..core.robot import RobotModel
from ..core.types import References
from ..core.units import StabilizerUnit
from ..wire import topics
from ..wire.convert import joint_command_msg, zmp_msg
from ..wire.qos import publisher
from .base import ControllerNode
from .common import exit_process, run_node


class StabilizerNode(ControllerNode):
    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("stabilizer", **kwargs)
        s = self.settings
        self.unit = StabilizerUnit(RobotModel(), s.stabilizer, s.kalman, s.judge.stale_ticks)
        self.listen(topics.SUSPENSION)
        self.command_pub = publisher(self, JointState, topics.JOINT_COMMAND)
        self.zmp_pub = publisher(self, PointStamped, topics.ZMP)
        # the joint servo in this process takes each command by a call (compose)
        self.command_to: Callable[[JointState], None] | None = None

    def process(self, ref: References | None, t_ns: int) -> None:  # noqa: ARG002
        assert ref is not None  # the stabilizer always has its reference (no stand-in)
        q_cmd = self.unit.tick(ref, self.tick_reading(ref))
        msg = joint_command_msg(ref.t, q_cmd)
        self.command_pub.publish(msg)
        if self.command_to is not None:
            self.command_to(msg)
        zmp = self.unit.stabilizer.act_zmp
        if zmp is not None:
            self.zmp_pub.publish(zmp_msg(ref.t, zmp))


def main() -> None:
    exit_process(run_node(StabilizerNode))


if __name__ == "__main__":
    main()
