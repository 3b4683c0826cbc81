"""``stabilizer`` node: posture/ZMP feedback on ``suspension/*`` -> ``stabilizer/joint_command``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import JointState

from ..core.robot import RobotModel
from ..core.types import References
from ..core.units import StabilizerUnit
from ..spec import Settings
from ..wire import topics
from ..wire.cdr import joint_command_cdr, zmp_cdr
from ..wire.convert import to_ns
from ..wire.qos import publisher
from .base import ControllerNode
from .common import exit_process, heard, run_node


class StabilizerNode(ControllerNode):
    skip_missed = True  # realtime: a feedback law on the newest reference (see ControllerNode)

    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("stabilizer", **kwargs)
        s = self.settings
        self.unit = StabilizerUnit(RobotModel(self.spec.robot), s.stabilizer, s.kalman,
                                   s.judge.stale_ticks)
        self.listen(topics.SUSPENSION)
        self.command_pub = publisher(self, JointState, topics.JOINT_COMMAND,
                                     realtime=not self.lockstep)
        self.zmp_pub = publisher(self, PointStamped, topics.ZMP)
        # the joint servo in this process takes each command by a call (compose):
        # command_to(reference time ns, joint angles rad)
        self.command_to: Callable[[int, np.ndarray], None] | None = None
        # the motion suspension node in this process takes the measured ZMP by a call:
        # zmp_to(reference time s, (x, y) m)
        self.zmp_to: Callable[[float, np.ndarray], None] | None = None

    def apply_settings(self, settings: Settings) -> None:
        """Live: every gain and limit of the stabilizer (not its period nor its filter)."""
        self.unit.reconfigure(settings.stabilizer)

    def process(self, ref: References | None, t_ns: int) -> None:  # noqa: ARG002
        assert ref is not None  # the stabilizer always has its reference (no stand-in)
        q_cmd = self.unit.tick(ref, self.tick_reading(ref))
        if self.command_to is not None:  # first: the servo's next step waits for it
            self.command_to(to_ns(ref.t), q_cmd.copy())
        zmp = self.unit.stabilizer.act_zmp
        if self.zmp_to is not None and zmp is not None:
            self.zmp_to(ref.t, zmp)
        self.defer(lambda: self._publish(ref.t, q_cmd, zmp))

    def _publish(self, t: float, q_cmd: np.ndarray, zmp: np.ndarray | None) -> None:
        if self.command_to is None or heard(self.command_pub):
            self.command_pub.publish(joint_command_cdr(t, q_cmd, joints=self.joints))
        # for listeners only (the judge reads it for its markers, and only while they are
        # heard; the judge beside it takes it by a call, zmp_to)
        if zmp is not None and heard(self.zmp_pub):
            self.zmp_pub.publish(zmp_cdr(t, zmp))


def main() -> None:
    exit_process(run_node(StabilizerNode))


if __name__ == "__main__":
    main()
