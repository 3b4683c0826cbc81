"""``stabilizer`` node: posture/ZMP feedback on ``suspension/*`` -> ``stabilizer/joint_command``."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..core.robot import JOINT_NAMES, RobotModel
from ..core.types import References
from ..core.units import StabilizerUnit
from ..params import settings_from_config
from . import topics
from .base import ReferenceAssembler, SensorCache
from .common import COMMAND_QOS, MODE, RUN_SPEC, SENSOR_QOS, declare_node_parameters, run_node
from .convert import header, to_ns


class StabilizerNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("stabilizer", **kwargs)
        values = declare_node_parameters(self, "stabilizer", (RUN_SPEC, MODE))
        self.lockstep = values["mode"] == "lockstep"
        own = {k: v for k, v in values.items() if k not in ("run_spec", "mode")}
        settings = settings_from_config(overrides={"stabilizer": own})
        self.unit = StabilizerUnit(RobotModel(), settings.stabilizer, settings.kalman,
                                   settings.judge.stale_ticks)
        self.dt_ns = to_ns(settings.pattern.dt)
        self.rejected: dict[str, int] = {}
        self.pending: list[References] = []
        self.sensors = SensorCache(self, self.on_imu, self._try_tick, self._reject,
                                   immediate=not self.lockstep)
        self.refs = ReferenceAssembler(self, topics.SUSPENSION, self.on_reference, self._reject)
        self.command_pub = self.create_publisher(JointState, topics.JOINT_COMMAND, COMMAND_QOS)
        self.zmp_pub = self.create_publisher(PointStamped, topics.ZMP, SENSOR_QOS)

    def _reject(self, what: str, exc: Exception) -> None:
        self.rejected[what] = self.rejected.get(what, 0) + 1
        if self.rejected[what] in (1, 100, 10000):
            self.get_logger().warning(f"rejected {what} ({self.rejected[what]}x): {exc}")

    def on_imu(self, dt: float, gyro: np.ndarray, accel: np.ndarray) -> None:
        self.unit.on_imu(gyro, accel, dt)

    def on_reference(self, ref: References) -> None:
        self.pending.append(ref)
        self._try_tick()

    def _ready(self, ref: References) -> bool:
        if not self.lockstep:
            return self.sensors.have_any()
        return self.sensors.complete_at(to_ns(ref.t) - self.dt_ns)

    def _try_tick(self) -> None:
        while self.pending and self._ready(self.pending[0]):
            ref = self.pending.pop(0)
            if self.lockstep:
                t_ns = to_ns(ref.t) - self.dt_ns
                self.sensors.advance_filters(t_ns)
                reading = self.sensors.reading_at(t_ns)
            else:
                reading = self.sensors.reading_at()
            q_cmd = self.unit.tick(ref, reading)
            h = header(ref.t, "base")
            self.command_pub.publish(JointState(header=h, name=list(JOINT_NAMES),
                                                position=[float(v) for v in q_cmd]))
            zmp = self.unit.stabilizer.act_zmp
            if zmp is not None:
                self.zmp_pub.publish(PointStamped(header=header(ref.t, "world"), point=Point(
                    x=float(zmp[0]), y=float(zmp[1]), z=0.0)))


def main() -> None:
    sys.exit(run_node(StabilizerNode))


if __name__ == "__main__":
    main()
