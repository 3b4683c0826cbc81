"""Pieces the 5 ms nodes share: assembling references from their five parts by stamp, and
keeping the latest sensor samples by stamp."""

from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node

from ..core.robot import SIDES
from ..core.types import FootWrench, References, SensorReading
from . import topics
from .common import COMMAND_QOS, SENSOR_QOS
from .convert import (
    MessageError,
    imu_from_msg,
    joints_from_msg,
    references_from_msgs,
    stamp_ns,
    wrench_from_msg,
)

_PART_MSGS = None


def _part_types() -> dict[str, type]:
    from geometry_msgs.msg import PointStamped, PoseArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    return {"joint_reference": JointState, "zmp_reference": PointStamped, "body": PoseArray,
            "feet": PoseArray, "phase": Header}


class ReferenceAssembler:
    """Subscribes ``<stage>/<part>`` for the five parts and calls ``on_reference`` with each
    complete :class:`References` (in stamp order). Bad parts are counted and dropped."""

    def __init__(self, node: Node, stage: str, on_reference: Callable[[References], None],
                 on_reject: Callable[[str, Exception], None]) -> None:
        self._parts: dict[int, dict[str, object]] = {}
        self._on_reference = on_reference
        self._on_reject = on_reject
        self.subscriptions = []
        for part, msg_type in _part_types().items():
            self.subscriptions.append(node.create_subscription(
                msg_type, f"{stage}/{part}",
                lambda msg, part=part: self._add(part, msg), COMMAND_QOS))

    def _add(self, part: str, msg: object) -> None:
        st = msg.stamp if part == "phase" else msg.header.stamp
        key = stamp_ns(st)
        parts = self._parts.setdefault(key, {})
        parts[part] = msg
        if len(parts) == len(topics.REFERENCE_PARTS):
            del self._parts[key]
            for old in [k for k in self._parts if k < key]:  # incomplete older ones: lost
                del self._parts[old]
            try:
                ref = references_from_msgs(parts)
            except MessageError as exc:
                self._on_reject(f"reference {key}", exc)
                return
            self._on_reference(ref)


class SensorCache:
    """Latest joint states, IMU and foot wrenches with their stamps (ns). ``on_imu`` sees every
    IMU sample in order (the attitude filters); ``on_any`` runs after each message."""

    def __init__(self, node: Node, on_imu: Callable[[float, object, object], None] | None,
                 on_any: Callable[[], None], on_reject: Callable[[str, Exception], None],
                 joints: bool = True, wrenches: bool = True) -> None:
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import Imu, JointState

        self.joint_ns = -1
        self.imu_ns = -1
        self.wrench_ns = {s: -1 for s in SIDES}
        self.joint_pos = self.joint_vel = None
        self.gyro = self.accel = None
        self.wrenches: dict[str, FootWrench] = {}
        self._on_imu = on_imu
        self._on_any = on_any
        self._on_reject = on_reject
        self.subscriptions = [node.create_subscription(Imu, topics.IMU, self._imu, SENSOR_QOS)]
        if joints:
            self.subscriptions.append(node.create_subscription(
                JointState, topics.JOINT_STATES, self._joints, SENSOR_QOS))
        if wrenches:
            for side in SIDES:
                self.subscriptions.append(node.create_subscription(
                    WrenchStamped, topics.WRENCH[side],
                    lambda msg, side=side: self._wrench(side, msg), SENSOR_QOS))

    def _joints(self, msg: object) -> None:
        try:
            _, pos, vel = joints_from_msg(msg, allow_nan=True)
        except MessageError as exc:
            self._on_reject(topics.JOINT_STATES, exc)
            return
        self.joint_pos, self.joint_vel = pos, vel
        self.joint_ns = stamp_ns(msg.header.stamp)
        self._on_any()

    def _imu(self, msg: object) -> None:
        t, gyro, accel = imu_from_msg(msg)
        ns = stamp_ns(msg.header.stamp)
        if ns <= self.imu_ns:
            self._on_reject(topics.IMU, MessageError("out-of-order stamp"))
            return
        first = self.imu_ns < 0
        dt = (ns - self.imu_ns) / 1e9
        self.gyro, self.accel, self.imu_ns = gyro, accel, ns
        # the first sample only starts the clock: a filter step needs the interval before it
        # (the one-process loop, too, filters from the first sample after a physics step)
        if self._on_imu is not None and not first:
            self._on_imu(dt, gyro, accel)
        self._on_any()

    def _wrench(self, side: str, msg: object) -> None:
        _, w = wrench_from_msg(msg)
        self.wrenches[side] = w
        self.wrench_ns[side] = stamp_ns(msg.header.stamp)
        self._on_any()

    def complete_at(self, ns: int, joints: bool = True) -> bool:
        """Every stream has its sample stamped ``ns`` (or later)."""
        ok = self.imu_ns >= ns and all(v >= ns for v in self.wrench_ns.values())
        return ok and (not joints or self.joint_ns >= ns)

    def reading(self) -> SensorReading:
        t = self.imu_ns / 1e9
        return SensorReading(t=t, joint_pos=self.joint_pos, joint_vel=self.joint_vel,
                             gyro=self.gyro, accel=self.accel, wrenches=dict(self.wrenches))
