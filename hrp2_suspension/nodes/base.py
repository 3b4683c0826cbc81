"""Pieces the 5 ms nodes share: assembling references from their five parts by stamp, and
keeping the latest sensor samples by stamp."""

from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node

from ..core.robot import SIDES
from ..core.types import References, SensorReading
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


def part_types() -> dict[str, type]:
    """Message class of each reference part (see topics.py)."""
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
        for part, msg_type in part_types().items():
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
    """Joint states, IMU and foot wrenches kept by stamp (ns), so a tick uses the samples of its
    own instant whatever order messages arrive in (a live lockstep graph and a bag replayed at
    any rate give the same result). IMU samples reach the attitude filters (``on_imu``) in stamp
    order and only up to the tick being computed (:meth:`advance_filters`), exactly as in the
    one-process loop; in ``immediate`` mode (realtime) they are filtered on arrival."""

    HISTORY = 4000  # samples kept per stream (4 s at 1 kHz)

    def __init__(self, node: Node, on_imu: Callable[[float, object, object], None] | None,
                 on_any: Callable[[], None], on_reject: Callable[[str, Exception], None],
                 immediate: bool = False) -> None:
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import Imu, JointState

        self.history: dict[str, dict[int, object]] = {
            "joints": {}, "imu": {}, "right": {}, "left": {}}
        self.latest_ns = {k: -1 for k in self.history}
        self.filtered_ns = -1  # last IMU stamp given to the filters
        self._imu_queue: list[int] = []
        self.immediate = immediate
        self._on_imu = on_imu
        self._on_any = on_any
        self._on_reject = on_reject
        self.subscriptions = [
            node.create_subscription(Imu, topics.IMU, self._imu, SENSOR_QOS),
            node.create_subscription(JointState, topics.JOINT_STATES, self._joints, SENSOR_QOS),
        ]
        for side in SIDES:
            self.subscriptions.append(node.create_subscription(
                WrenchStamped, topics.WRENCH[side],
                lambda msg, side=side: self._wrench(side, msg), SENSOR_QOS))

    def _store(self, stream: str, ns: int, sample: object) -> None:
        h = self.history[stream]
        h[ns] = sample
        if len(h) > self.HISTORY:
            del h[min(h)]
        self.latest_ns[stream] = max(self.latest_ns[stream], ns)

    def _joints(self, msg: object) -> None:
        try:
            _, pos, vel = joints_from_msg(msg, allow_nan=True)
        except MessageError as exc:
            self._on_reject(topics.JOINT_STATES, exc)
            return
        self._store("joints", stamp_ns(msg.header.stamp), (pos, vel))
        self._on_any()

    def _imu(self, msg: object) -> None:
        _, gyro, accel = imu_from_msg(msg)
        ns = stamp_ns(msg.header.stamp)
        if ns <= self.filtered_ns or ns in self.history["imu"]:
            self._on_reject(topics.IMU, MessageError("out-of-order or repeated stamp"))
            return
        self._store("imu", ns, (gyro, accel))
        self._imu_queue.append(ns)
        if self.immediate:
            self.advance_filters(ns)
        self._on_any()

    def _wrench(self, side: str, msg: object) -> None:
        _, w = wrench_from_msg(msg)
        self._store(side, stamp_ns(msg.header.stamp), w)
        self._on_any()

    def advance_filters(self, up_to_ns: int) -> None:
        """Give the filters every IMU sample stamped <= ``up_to_ns`` not given yet, in order.
        The first sample only starts the clock: a filter step needs the interval before it."""
        self._imu_queue.sort()
        while self._imu_queue and self._imu_queue[0] <= up_to_ns:
            ns = self._imu_queue.pop(0)
            gyro, accel = self.history["imu"][ns]
            if self.filtered_ns >= 0 and self._on_imu is not None:
                self._on_imu((ns - self.filtered_ns) / 1e9, gyro, accel)
            self.filtered_ns = ns

    def complete_at(self, ns: int) -> bool:
        """Every stream has its sample stamped ``ns``."""
        return all(ns in h for h in self.history.values())

    def have_any(self) -> bool:
        return all(v >= 0 for v in self.latest_ns.values())

    def reading_at(self, ns: int | None = None) -> SensorReading:
        """The samples stamped ``ns`` (default: the latest of each stream)."""
        h = self.history
        pick = {k: (ns if ns is not None else self.latest_ns[k]) for k in h}
        pos, vel = h["joints"][pick["joints"]]
        gyro, accel = h["imu"][pick["imu"]]
        return SensorReading(t=pick["imu"] / 1e9, joint_pos=pos, joint_vel=vel, gyro=gyro,
                             accel=accel,
                             wrenches={s: h[s][pick[s]] for s in SIDES})


class ControllerNode(Node):
    """What the four controller nodes share: their parameters (with ``run_spec`` and ``mode``)
    and settings; for the two 5 ms nodes also the reference assembly, the sensor cache and the
    choice of the samples a tick uses."""

    def __init__(self, name: str, **kwargs: object) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        from ..params import settings_from_config
        from .common import MODE, RUN_SPEC, declare_node_parameters, run_spec_from_json

        super().__init__(name, **kwargs)
        values = declare_node_parameters(self, name, (RUN_SPEC, MODE))
        self.lockstep = values["mode"] == "lockstep"
        own = {k: v for k, v in values.items() if k not in ("run_spec", "mode")}
        self.settings = settings_from_config(overrides={name: own})
        self.spec = run_spec_from_json(values["run_spec"])
        self.rejected: dict[str, int] = {}
        self.pending: list[References] = []

    def listen(self, stage: str) -> None:
        """Subscribe the sensors and the ``stage``'s references (the 5 ms nodes)."""
        from .convert import to_ns

        self.dt_ns = to_ns(self.settings.pattern.dt)
        self.sensors = SensorCache(self, self.on_imu, self._try_tick, self._reject,
                                   immediate=not self.lockstep)
        self.refs = ReferenceAssembler(self, stage, self.on_reference, self._reject)

    def _reject(self, what: str, exc: Exception) -> None:
        self.rejected[what] = self.rejected.get(what, 0) + 1
        if self.rejected[what] in (1, 100, 10000):
            self.get_logger().warning(f"rejected {what} ({self.rejected[what]}x): {exc}")

    def on_imu(self, dt: float, gyro: object, accel: object) -> None:
        self.unit.on_imu(gyro, accel, dt)

    def on_reference(self, ref: References) -> None:
        self.pending.append(ref)
        self._try_tick()

    def tick_ns(self, ref: References) -> int:
        """Stamp of the samples the tick of ``ref`` uses (one period before it)."""
        from .convert import to_ns

        return to_ns(ref.t) - self.dt_ns

    def _ready(self, ref: References) -> bool:
        """Lockstep: the sensors of the tick have arrived. Realtime: the latest will do."""
        if not self.lockstep:
            return self.sensors.have_any()
        return self.sensors.complete_at(self.tick_ns(ref))

    def tick_reading(self, ref: References) -> SensorReading:
        """The samples of the tick (lockstep: of its instant, filters advanced up to it)."""
        if not self.lockstep:
            return self.sensors.reading_at()
        t_ns = self.tick_ns(ref)
        self.sensors.advance_filters(t_ns)
        return self.sensors.reading_at(t_ns)

    def _try_tick(self) -> None:
        while self.pending and self._ready(self.pending[0]):
            self.process(self.pending.pop(0))

    def process(self, ref: References) -> None:
        raise NotImplementedError
