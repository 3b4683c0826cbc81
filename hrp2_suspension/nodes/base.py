"""Pieces the 5 ms nodes share: assembling references from their five parts by stamp, keeping
the latest sensor samples by stamp, and lockstep's patience with inputs that do not come.

Lockstep waits for each input of a tick so that the graph computes exactly what the one-process
loop does; a producer that died or a sample that was dropped would stall it for ever. So every
wait has a wall-clock patience (``watchdog.lockstep_patience``): when it runs out the node goes on
without the input, as the realtime mode does, and stops waiting for that stream until it sends
again. What is missing is then seen by the judge (stale sensors, a lost reference).
"""

from __future__ import annotations

import array
import os
import signal
import time
from collections import OrderedDict
from collections.abc import Callable, Collection, Hashable
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, UInt8MultiArray

from ..core.errors import ParameterError
from ..core.robot import SIDES
from ..core.types import FootWrench, References, SensorReading
from ..params import NODE_PARAMS, param_spec, with_node_values
from ..run_setup import RunSetup
from ..spec import Settings
from ..wire import topics
from ..wire.bundle import bundle_steps, bundle_table, row_samples, sane_table, step_messages
from ..wire.cdr import (
    as_cdr,
    imu_from_cdr,
    joints_from_cdr,
    leading_stamp_ns,
    references_cdr,
    references_from_cdr,
    sane_values,
    wrench_from_cdr,
)
from ..wire.convert import MessageError, part_types, to_ns
from ..wire.joints import JointOrder, joint_order
from ..wire.qos import publisher, subscription
from ..wire.reference_tick import reference_tick_cdr, reference_tick_parts, tick_topic
from .common import (
    CountingNode,
    declare_node_parameters,
    heard,
    node_run_spec,
    node_settings,
    own_values,
)

# motion_suspension's watchdog.reference_timeout default, from the parameter table
_REFERENCE_TIMEOUT = param_spec("motion_suspension", "watchdog.reference_timeout").default


class Patience:
    """How long one awaited input has been missing (wall clock, lockstep only)."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds
        self._key: Hashable | None = None
        self._since = 0.0

    def expired(self, key: Hashable) -> bool:
        """True once ``key`` has been waited for ``seconds``; a new key restarts the wait."""
        now = time.monotonic()
        if key != self._key:
            self._key, self._since = key, now
            return False
        return now - self._since >= self.seconds


def steady_timer(node: Node, period: float, callback: Callable[[], None]) -> object:
    """A timer on the wall clock, also under ``use_sim_time`` (a stalled graph has no /clock)."""
    return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def _unsubscribe(node: Node, subscriptions: list) -> None:
    """Destroy ``subscriptions`` (emptied): what they brought now comes by a call."""
    for sub in subscriptions:
        node.destroy_subscription(sub)
    subscriptions.clear()


# the sensor cache's stream of each sensor topic
_STREAMS = {topics.JOINT_STATES: "joints", topics.IMU: "imu",
            **{topic: side for side, topic in topics.WRENCH.items()}}


def _decode(topic: str, data: bytes, joints: JointOrder) -> tuple[int, str, object]:
    """(stamp ns, stream, sample) of a sensor message's CDR bytes; MessageError if unusable."""
    if topic == topics.JOINT_STATES:
        ns, pos, vel = joints_from_cdr(data, joints=joints)
        return ns, "joints", (pos, vel)
    if topic == topics.IMU:
        ns, gyro, accel = imu_from_cdr(data)
        return ns, "imu", (gyro, accel)
    ns, wrench = wrench_from_cdr(data)
    return ns, _STREAMS[topic], wrench


class ReferenceAssembler:
    """Subscribes ``<stage>/tick`` (the five parts in one message, wire.reference_tick) and
    ``<stage>/<part>`` for the five parts, and calls ``on_reference`` with each complete
    :class:`References` (in stamp order). At the first tick bundle the parts' subscriptions go
    (a writer that sends only the parts, a bag player, is read from them). Bad parts and
    bundles are counted and dropped."""

    def __init__(self, node: Node, stage: str, on_reference: Callable[[References], None],
                 on_reject: Callable[[str, Exception], None]) -> None:
        self._parts: dict[int, dict[str, object]] = {}
        self._on_reference = on_reference
        self._on_reject = on_reject
        self._node = node
        self._stage = stage
        self.bundled = False  # the bundles took over from the parts
        self._parts_newest_ns = -1  # the newest stamp handed on from its parts
        # as bytes, decoded once a stamp's five are in (wire.cdr.references_from_cdr)
        self._part_subscriptions = [
            subscription(node, msg_type, f"{stage}/{part}",
                         lambda msg, part=part: self._add(part, msg), raw=True)
            for part, msg_type in part_types().items()]
        self._tick_subscription = subscription(node, UInt8MultiArray, tick_topic(stage),
                                               self.take_tick, raw=True)
        self.subscriptions = [*self._part_subscriptions, self._tick_subscription]

    def close(self) -> None:
        """Unsubscribe: the references come by a call from a node in this process."""
        _unsubscribe(self._node, self.subscriptions)
        self._part_subscriptions.clear()

    def take_tick(self, msg: bytes | object) -> None:
        """One tick's bundle of the five parts."""
        try:
            parts = reference_tick_parts(as_cdr(msg))
        except MessageError as exc:
            self._on_reject("reference tick", exc)
            return
        if not self.bundled:
            self.bundled = True
            for sub in self._part_subscriptions:
                self._node.destroy_subscription(sub)
                self.subscriptions.remove(sub)
            self._part_subscriptions.clear()
            self._parts.clear()  # what came as parts comes in the bundles too
            self._node.get_logger().info(
                f"references from {tick_topic(self._stage)} (the five parts unsubscribed)")
        key = leading_stamp_ns(parts["joint_reference"])
        if key is None:
            self._on_reject("reference tick", MessageError("no usable stamp"))
            return
        if key <= self._parts_newest_ns:
            return  # handed on already, from its parts (before the switch)
        self._hand_on(key, parts)

    MAX_PENDING = 64  # stamps with parts waiting for the rest (bounded: garbage stamps)

    def _add(self, part: str, msg: bytes | object) -> None:
        """One part, as bytes (a message is serialized first)."""
        data = as_cdr(msg)
        key = leading_stamp_ns(data)  # each part starts with its header's stamp
        if key is None:
            self._on_reject(f"reference {part}", MessageError("no usable stamp"))
            return
        if key not in self._parts and len(self._parts) >= self.MAX_PENDING:
            oldest = min(self._parts)
            del self._parts[oldest]
            # counted by kind, the stamp in the words: a key per stamp grew without end
            self._on_reject("reference incomplete",
                            MessageError(f"the parts of {oldest / 1e9:.3f} s never completed"))
        parts = self._parts.setdefault(key, {})
        parts[part] = data
        if len(parts) == len(topics.REFERENCE_PARTS):
            del self._parts[key]
            for old in [k for k in self._parts if k < key]:  # incomplete older ones: lost
                del self._parts[old]
                self._on_reject("reference incomplete", MessageError(
                    f"the parts of {old / 1e9:.3f} s incomplete when {key / 1e9:.3f} s came"))
            self._parts_newest_ns = max(self._parts_newest_ns, key)
            self._hand_on(key, parts)

    def _hand_on(self, key: int, parts: dict[str, object]) -> None:
        try:
            ref = references_from_cdr(parts, joints=self._node.joints)
        except MessageError as exc:
            self._on_reject("reference unreadable",
                            MessageError(f"the reference of {key / 1e9:.3f} s: {exc}"))
            return
        self._on_reference(ref)


class ReferencePublisher:
    """A stage's references out: ``<stage>/tick`` (the five parts in one message, for the next
    stage in another process) and ``<stage>/<part>`` (for bags and tools). Each goes out only
    while someone reads it, except that the parts always do while no one reads the bundle and
    no node takes them by a call (a late subscriber then still gets their history)."""

    def __init__(self, node: Node, stage: str) -> None:
        self.parts = {part: publisher(node, t, f"{stage}/{part}")
                      for part, t in part_types().items()}
        self.tick = publisher(node, UInt8MultiArray, tick_topic(stage))
        self.joints: JointOrder = node.joints

    def publish(self, ref: References, by_call: bool, also: Collection[str] = ()
                ) -> dict[str, bytes]:
        """Send ``ref`` (``by_call``: the next stage in this process took it by a call);
        returns the bytes built, those of the parts ``also`` too."""
        bundle = heard(self.tick)
        send = [part for part, pub in self.parts.items()
                if heard(pub) or not (by_call or bundle)]
        build = set(topics.REFERENCE_PARTS) if bundle else {*send, *also}
        if not build:
            return {}
        msgs = references_cdr(ref, parts=build, joints=self.joints)
        for part in send:
            self.parts[part].publish(msgs[part])
        if bundle:
            self.tick.publish(reference_tick_cdr(msgs))
        return msgs


class SensorCache:
    """Joint states, IMU and foot wrenches kept by stamp (ns), so a tick uses the samples of its
    own instant whatever order messages arrive in (a live lockstep graph and a bag replayed at
    any rate give the same result). IMU samples reach the attitude filters (``on_imu``) in stamp
    order and only up to the tick being computed (:meth:`advance_filters`), exactly as in the
    one-process loop; in ``immediate`` mode (realtime) they are filtered on arrival."""

    HISTORY = 4000  # samples kept per stream (4 s at 1 kHz)
    # realtime (immediate): 0.5 s. Each stream's history is a dict that takes a sample and
    # drops one every step, and a dict rebuilds its table whenever its slots run out: with
    # 4000 samples that is every 6922 steps (after growing at 1365, 2730 and 5461), all eight
    # histories of the two 5 ms nodes in the same step, which then took 5-7 ms (measured in a
    # realtime walk: steps 1364, 2729, 5460, 12382, 19304, each followed by ~30 late starts).
    # With 500 a rebuild comes every ~865 steps and costs a tenth. The hardware re-syncs when
    # 0.1 s behind, so a realtime tick never needs older samples
    REALTIME_HISTORY = 500

    def __init__(self, node: Node, on_imu: Callable[[float, object, object], None] | None,
                 on_any: Callable[[], None], on_reject: Callable[[str, Exception], None],
                 immediate: bool = False) -> None:
        # ordered: dropping the oldest of a dict that was never resized rescans its deleted
        # slots each time, an OrderedDict unlinks it
        self.history: dict[str, OrderedDict[int, object]] = {
            k: OrderedDict() for k in ("joints", "imu", "right", "left")}
        self.latest_ns = {k: -1 for k in self.history}
        # stamps come in order from one writer: the oldest sample is then the first inserted
        # (constant time); a stream that ever went back is searched with min()
        self._in_order = {k: True for k in self.history}
        self.filtered_ns = -1  # last IMU stamp given to the filters
        # streams not waited for (lockstep) since the stamp given: they sent nothing in time
        self.absent: dict[str, int] = {}
        self._imu_queue: list[int] = []
        self.immediate = immediate
        self.history_limit = self.REALTIME_HISTORY if immediate else self.HISTORY
        self._on_imu = on_imu
        self._on_any = on_any
        self._on_reject = on_reject
        self._node = node
        self._caches: list[SensorCache] = [self]  # this one and those it shares with (share)
        self._time_listeners: list[Callable[[int], None]] = []
        # raw: the 1 kHz samples are unpacked from their CDR bytes (wire.cdr), not built as
        # Python messages first
        types = {topics.IMU: Imu, topics.JOINT_STATES: JointState,
                 **{topic: WrenchStamped for topic in topics.WRENCH.values()}}
        self._stream_subscriptions = [
            subscription(node, msg_type, topic,
                         lambda data, topic=topic: self._from_stream(topic, data),
                         realtime=immediate, raw=True)
            for topic, msg_type in types.items()]
        # the same samples a tick at a time from our bridge (wire.bundle): the streams' own
        # subscriptions go at the first bundle (each sample a delivery of its own costs the
        # reader 50-100 us); a hardware or a bag player that sends only the streams is read
        # from them
        self.bundled = False
        self._bundle_subscription = subscription(
            node, Float64MultiArray, topics.SENSOR_BUNDLE, self.take_bundle,
            realtime=immediate, raw=True)
        self.subscriptions = [*self._stream_subscriptions, self._bundle_subscription]

    def share(self, other: SensorCache) -> None:
        """``other`` (the cache of a node in this process) gets every sample this one
        subscribes to, decoded once, and drops its own subscriptions: one delivery per stream
        for both (:mod:`~hrp2_suspension.nodes.compose`). Each keeps its own history, filters
        and rejects."""
        other.unsubscribe()
        self._caches.append(other)

    def take(self, topic: str, data: bytes | object) -> None:
        """A sample of sensor ``topic``: its CDR bytes from a subscription or from the bridge
        in this process (or a message, as tests give it). One that cannot be read is counted
        as rejected by every cache."""
        try:
            ns, stream, sample = _decode(topic, as_cdr(data), self._node.joints)
        except MessageError as exc:
            for c in self._caches:
                c._on_reject(topic, exc)
            return
        self._deliver(stream, ns, sample)

    def _from_stream(self, topic: str, data: bytes) -> None:
        if not self.bundled:  # a sample already on its way when the bundles took over: theirs
            self.take(topic, data)

    def take_bundle(self, data: bytes) -> None:
        """The samples of a tick's steps from ``sensors/tick`` (the bridge in another process),
        each handed on as :meth:`take_sample` hands a sample of the bridge beside: step by step,
        the joint sample last, a corrupt one through the decoder's checks of its topic. A
        sample already taken from its stream (before the first bundle) is not taken again.
        The first bundle ends the streams' subscriptions."""
        try:
            table = bundle_table(as_cdr(data))
        except MessageError as exc:
            for c in self._caches:
                c._on_reject(topics.SENSOR_BUNDLE, exc)
            return
        if not self.bundled:
            self.bundled = True
            _unsubscribe(self._node, self._stream_subscriptions)
            self.subscriptions = [self._bundle_subscription]
            self._node.get_logger().info(
                f"sensors from {topics.SENSOR_BUNDLE} (the four streams unsubscribed)")
        if sane_table(table):
            self._take_sane_rows(table)
        else:  # some value a decoder would refuse: sample by sample through their checks
            latest = self.latest_ns
            for step in bundle_steps(table):
                ns = step.stamp_ns
                for topic, sample, encode in step_messages(step, joints=self._node.joints):
                    if ns > latest[_STREAMS[topic]]:
                        self.take_sample(topic, ns, sample, encode)
        if len(table) and table[-1, 4] == 0.0:  # no joint sample came last to try the ticks
            for c in self._caches:
                c._on_any()

    def _take_sane_rows(self, table: np.ndarray) -> None:
        """The rows of a bundle whose every value is sane, as :meth:`take_sample` would take
        them one by one, without building each sample's message view first (this was most of
        a judge's Python time in a separate realtime walk): views into the table."""
        latest = self.latest_ns
        stamps = table[:, 0].astype(np.int64).tolist()
        present = table[:, 1:5].tolist()
        for row, ns, has in zip(table, stamps, present, strict=True):
            imu, right, left, joints = row_samples(row)
            if has[0] and ns > latest["imu"]:
                self._deliver("imu", ns, imu, try_ticks=False)
            if has[1] and ns > latest["right"]:
                self._deliver("right", ns, right, try_ticks=False)
            if has[2] and ns > latest["left"]:
                self._deliver("left", ns, left, try_ticks=False)
            if has[3] and ns > latest["joints"]:
                self._deliver("joints", ns, joints)

    def take_sample(self, topic: str, ns: int,
                    sample: tuple[np.ndarray, np.ndarray] | FootWrench,
                    encode: Callable[[], bytes]) -> None:
        """A sample of sensor ``topic`` stamped ``ns`` from the bridge in this process, in the
        form :func:`_decode` gives its bytes: (position, velocity), (gyro, accel) or the
        wrench. When the decoder would take those bytes as they come (every value finite and
        plausible), the sample goes on as it is: the same stamp and numbers, without packing
        and unpacking them (``encode`` is not called). Otherwise its bytes go to :meth:`take`,
        so a corrupt sample meets the decoder's checks as one from a topic does. The bridge
        hands a step's joint sample last: the ticks are tried after it, not after each of the
        other samples, which no tick can be complete without."""
        first, second = ((sample.force, sample.torque) if isinstance(sample, FootWrench)
                         else sample)
        if sane_values(first.tolist() + second.tolist()):
            stream = _STREAMS[topic]
            self._deliver(stream, ns, sample, try_ticks=stream == "joints")
        else:
            self.take(topic, encode())

    def unsubscribe(self) -> None:
        """The samples come by :meth:`take`: no subscriptions."""
        _unsubscribe(self._node, self.subscriptions)
        self._stream_subscriptions.clear()

    def on_joints_stored(self, callback: Callable[[int], None]) -> None:
        """Call ``callback(stamp_ns)`` with every joint sample once every cache has it and
        their ticks have been tried (a pattern generator in this process keeps its time by it:
        the references it makes are a tick ahead, so the tick of this instant has its own
        already, and its command need not wait for the next one to be made)."""
        self._time_listeners.append(callback)

    def _store(self, stream: str, ns: int, sample: object) -> None:
        h = self.history[stream]
        if ns < self.latest_ns[stream]:
            self._in_order[stream] = False
        h[ns] = sample
        if len(h) > self.history_limit:
            if self._in_order[stream]:
                h.popitem(last=False)
            else:
                del h[min(h)]
        self.latest_ns[stream] = max(self.latest_ns[stream], ns)
        if stream in self.absent and ns > self.absent[stream]:
            del self.absent[stream]  # it sends again: wait for it again

    def _oldest(self, stream: str) -> int:
        h = self.history[stream]
        return next(iter(h)) if self._in_order[stream] else min(h)

    def _deliver(self, stream: str, ns: int, sample: object, try_ticks: bool = True) -> None:
        """A decoded sample into every cache, then (``try_ticks``) each node's ticks are
        tried."""
        for c in self._caches:
            c._put(stream, ns, sample)
        if try_ticks:
            for c in self._caches:
                c._on_any()
        if stream == "joints":  # after the ticks: the commands go out first (see below)
            for callback in self._time_listeners:
                callback(ns)

    def _put(self, stream: str, ns: int, sample: object) -> None:
        if stream != "imu":
            self._store(stream, ns, sample)
            return
        if ns <= self.filtered_ns or ns in self.history["imu"]:
            self._on_reject(topics.IMU, MessageError("out-of-order or repeated stamp"))
            return
        self._store("imu", ns, sample)
        self._imu_queue.append(ns)
        if self.immediate:
            self.advance_filters(ns)

    def advance_filters(self, up_to_ns: int) -> None:
        """Give the filters every IMU sample stamped <= ``up_to_ns`` not given yet, in order.
        The first sample only starts the clock: a filter step needs the interval before it."""
        self._imu_queue.sort()
        while self._imu_queue and self._imu_queue[0] <= up_to_ns:
            ns = self._imu_queue.pop(0)
            sample = self.history["imu"].get(ns)
            if sample is None:
                # dropped from the history before a tick got to it (ticks held up while more
                # than HISTORY samples came): the filters' next step spans the gap
                self._on_reject(topics.IMU, MessageError(
                    f"sample {ns / 1e9:.3f} s dropped before it was filtered"))
                continue
            gyro, accel = sample
            if self.filtered_ns >= 0 and self._on_imu is not None:
                self._on_imu((ns - self.filtered_ns) / 1e9, gyro, accel)
            self.filtered_ns = ns

    def reached(self, ns: int) -> bool:
        """Some stream has a sample stamped ``ns`` or later: the hardware got there (when none
        has, it is the producer that is late, and there is nothing to give up on)."""
        return max(self.latest_ns.values()) >= ns

    def complete_at(self, ns: int) -> bool:
        """Every stream has its sample stamped ``ns`` (or is absent: not waited for)."""
        return self.reached(ns) and all(ns in h or k in self.absent
                                        for k, h in self.history.items())

    def missing_at(self, ns: int) -> list[str]:
        return [k for k, h in self.history.items() if ns not in h and k not in self.absent]

    def usable_at(self, ns: int) -> bool:
        """Every stream has some sample stamped <= ``ns``."""
        return all(h and self._oldest(k) <= ns for k, h in self.history.items())

    def give_up_at(self, ns: int) -> list[str]:
        """Stop waiting for the streams without a sample at ``ns``; returns their names."""
        missing = self.missing_at(ns)
        for k in missing:
            self.absent[k] = ns
        return missing

    def have_any(self) -> bool:
        return all(v >= 0 for v in self.latest_ns.values())

    def reading_at(self, ns: int | None = None) -> SensorReading:
        """The samples stamped ``ns`` (default: the latest of each stream), timed ``ns`` (the
        latest joint states'). A stream without a sample at ns gives its latest one before:
        the same values again, which the monitors see as stale, while the streams that did
        send are not made to look old."""
        h = self.history
        if ns is None:
            pick = dict(self.latest_ns)
            t_ns = pick["joints"]
        else:
            pick = {k: ns if ns in v else max(s for s in v if s <= ns) for k, v in h.items()}
            t_ns = ns
        pos, vel = h["joints"][pick["joints"]]
        gyro, accel = h["imu"][pick["imu"]]
        return SensorReading(t=t_ns / 1e9, joint_pos=pos, joint_vel=vel, gyro=gyro,
                             accel=accel,
                             wrenches={s: h[s][pick[s]] for s in SIDES})


def _at_once(job: Callable[[], None]) -> None:
    job()


class ControllerNode(CountingNode):
    """What the four controller nodes share: their parameters (with ``run_spec`` and ``mode``)
    and settings; for the two 5 ms nodes also the reference assembly, the sensor cache, the
    choice of the samples a tick uses and the lockstep patience.

    A node that sets ``stand_in_missing`` (motion_suspension) runs a tick without its reference
    when that is overdue: in lockstep after ``watchdog.lockstep_patience`` wall seconds with the
    tick's sensors there (after that, as soon as they are, until references come again), in
    realtime once the sensors are ``watchdog.reference_timeout`` sim seconds ahead of it, or at
    once when a pattern generator in this process has made references past it
    (:meth:`references_made`).
    :meth:`process` then gets ``None``.

    A node that sets ``skip_missed`` (stabilizer) runs, in realtime, only the newest of the
    ticks whose sensors are there: one that fell behind (its process got no CPU for a while)
    skips the ticks it missed, counted in ``skipped_ticks``, as ros2_control's loop skips the
    cycles of an overrun. Run one by one, each of their commands would be stale when sent, and
    the backlog would keep a core busy at its priority, above the DDS threads that bring its
    samples and take its commands. The judge never skips: its counters (eqs 1-4) and the
    suspension motion (eqs 10-12) advance one tick per reference.
    """

    stand_in_missing = False
    skip_missed = False

    def __init__(self, name: str, **kwargs: object) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__(name, **kwargs)
        values = declare_node_parameters(self, name)
        self.mode: str = values["mode"]
        self.lockstep = self.mode == "lockstep"
        self.realtime_priority = int(values["realtime_priority"])
        self.cpu_latency_us = int(values["cpu_latency_us"])
        self.params = values
        own = own_values(name, values)
        self.settings = node_settings(name, values, own)
        self._values = own  # this node's parameters as they stand (live sets change them)
        self.changed_parameters: dict[str, Any] = {}  # set on the running node, by name
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.spec = node_run_spec(name, values)
        self.joints = joint_order(self.spec.robot)  # the names of its JointState messages
        # a kill_<this node> fault: the node SIGKILLs itself at the fault's sim time, before
        # that instant's work (the graph runner's kill landed whenever it saw /clock reach the
        # time: in lockstep 1.6 s of sim late once, the row then judged at 6.9 s)
        kill = RunSetup.fault_of_spec(self.spec)
        self._kill_at_ns = (to_ns(kill.t) if kill is not None and kill.kind == f"kill_{name}"
                            else None)
        self.rejected: dict[str, int] = {}
        self.pending: list[References] = []
        self.patience = Patience(float(values.get("watchdog.lockstep_patience", 1.0)))
        self.last_t_ns: int | None = None  # reference time of the last tick run
        self.skipped_ticks = 0  # realtime, skip_missed: ticks dropped for a newer ready one
        self.reference_lost = False
        # the latest reference time a pattern generator in this process has made (handed on
        # or lost to a fault), ns: later than a tick's and not come, its reference is lost
        self.references_made_ns: int | None = None
        # work after the tick's command that others may wait for a little (publishing, the
        # status): at once, or in one realtime loop the bridge's slack (compose.link)
        self.defer: Callable[[Callable[[], None]], None] = _at_once
        # work that no node waits for (the judge's status and markers): the same, but into the
        # bridge's slack also when the node's output goes to another process
        self.slack: Callable[[Callable[[], None]], None] = _at_once

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """A set on the running node (``ros2 param set``, a parameter client). A live
        parameter takes effect from the next tick, checked by the same rules as at start-up
        (its range, the node's own rules, the core's settings); a read-only or invalid value
        is refused with the reason, and nothing changes."""
        name = self.get_name()
        own = {s.name for s in NODE_PARAMS[name]}
        changes = {p.name: list(p.value) if isinstance(p.value, array.array) else p.value
                   for p in params if p.name in own}  # others (use_sim_time): rclpy's
        if not changes:  # (a read-only one never gets here: rclpy refuses it by its descriptor)
            return SetParametersResult(successful=True)
        try:
            settings = with_node_values(self.settings, name, {**self._values, **changes})
            self.apply_settings(settings)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for key, value in changes.items():
            self.get_logger().info(f"parameter {key}: {self._values[key]} -> {value}, from "
                                   "the next tick")
        self._values = {**self._values, **changes}
        self.changed_parameters.update(changes)
        self.settings = settings
        return SetParametersResult(successful=True)

    def apply_settings(self, settings: Settings) -> None:
        """Hand the core the live parameters of ``settings`` (a set on the running node); raise
        ParameterError to refuse it. A node without live parameters never gets here."""
        raise ParameterError(f"{self.get_name()}: no parameter of this node is live")

    def listen(self, stage: str) -> None:
        """Subscribe the sensors and the ``stage``'s references (the 5 ms nodes)."""
        self.dt_ns = to_ns(self.settings.pattern.dt)
        self.sensors = SensorCache(self, self.on_imu, self._try_tick, self._reject,
                                   immediate=not self.lockstep)
        self.refs = ReferenceAssembler(self, stage, self.on_reference, self._reject)
        # the judge's parameter; a node that never stands in (the stabilizer) has its default
        timeout = self.params.get("watchdog.reference_timeout", _REFERENCE_TIMEOUT)
        self.reference_timeout_ns = to_ns(float(timeout))
        if self.stand_in_missing and not self.lockstep and self.reference_timeout_ns >= self.dt_ns:
            # allowed (a slow host may need it for a generator in another process), not silent
            self.get_logger().warning(
                f"watchdog.reference_timeout {timeout} s is not under dt "
                f"{self.settings.pattern.dt} s: a lost reference's stand-in command will come "
                "a period late")
        self.patience_timer = steady_timer(self, 0.05, self._try_tick)

    def _reject(self, what: str, exc: Exception) -> None:
        self.rejected[what] = self.rejected.get(what, 0) + 1
        if self.rejected[what] in (1, 100, 10000):
            self.get_logger().warning(f"rejected {what} ({self.rejected[what]}x): {exc}")

    def on_imu(self, dt: float, gyro: object, accel: object) -> None:
        self.unit.on_imu(gyro, accel, dt)

    def on_reference(self, ref: References) -> None:
        self.on_references([ref])

    def on_references(self, refs: list[References]) -> None:
        """References in stamp order, queued together before any tick is tried (a tick tried
        between them would find the next one missing)."""
        for ref in refs:
            if self.last_t_ns is not None and to_ns(ref.t) <= self.last_t_ns:
                # its tick ran without it (counted with the rejects, published in the status)
                self._reject("late reference", ValueError(f"reference {ref.t:.3f} s came late"))
                continue
            self.pending.append(ref)
        self._try_tick()

    def references_made(self, ns: int) -> None:
        """A pattern generator in this process has made every reference up to time ``ns``
        (those not handed on are lost), by a call (compose)."""
        self.references_made_ns = ns

    def tick_ns(self, ref: References) -> int:
        """Stamp of the samples the tick of ``ref`` uses (one period before it)."""
        return to_ns(ref.t) - self.dt_ns

    def _sensors_ready(self, ns: int) -> bool:
        """Lockstep: the sensors stamped ``ns`` have arrived, or waiting for the missing ones
        ran out of patience. Realtime: the hardware has got to ``ns`` (a joint sample stamped
        ``ns`` or later, the last of a step's sensors), and the latest samples will do. The
        references come a tick ahead: run on their arrival, a tick would act on sensors a tick
        old and send its command a tick early."""
        sensors = self.sensors
        if not self.lockstep:
            return sensors.have_any() and sensors.latest_ns["joints"] >= ns
        if sensors.complete_at(ns):
            return True
        if not (sensors.reached(ns) and sensors.usable_at(ns)):
            return False
        if not self.patience.expired(("sensors", ns)):
            return False
        missing = sensors.give_up_at(ns)
        self.get_logger().error(f"no {', '.join(missing)} sample for {ns / 1e9:.3f} s within "
                                f"{self.patience.seconds} s: going on without")
        return True

    def _reference_overdue(self, later_there: bool = False) -> bool:
        """The next tick's reference has not come and its tick should run without it
        (``later_there``: a later tick's reference has come)."""
        if not self.stand_in_missing or self.last_t_ns is None:
            return False
        ns = self.last_t_ns  # the next tick's sensor stamp
        if not self.lockstep:
            latest = self.sensors.latest_ns["joints"]
            made = self.references_made_ns
            # lost for sure when a later one came (one writer, in order), or when a generator
            # beside it made it long ago (realtime.reference_lead ticks ahead): the tick then
            # runs at its sensors' instant, as in lockstep. Otherwise after the timeout, under
            # the period so that the stand-in's command comes within its tick
            # (docs/faults.md, "Realtime timeouts": with 10 ms the servo went two ticks
            # without a command)
            if (later_there or (made is not None and made >= ns + self.dt_ns)) and latest >= ns:
                return True
            return latest - ns >= self.reference_timeout_ns
        if not self._sensors_ready(ns):
            return False
        if self.reference_lost or self.patience.expired(("reference", ns)):
            if not self.reference_lost:
                self.get_logger().error(
                    f"no pattern reference for {(ns + self.dt_ns) / 1e9:.3f} s within "
                    f"{self.patience.seconds} s: running on the last one")
            self.reference_lost = True
            return True
        return False

    def tick_reading(self, ref: References | None, t_ns: int | None = None) -> SensorReading:
        """The samples of the tick (lockstep: of its instant, filters advanced up to it)."""
        if not self.lockstep:
            return self.sensors.reading_at()
        ns = self.tick_ns(ref) if ref is not None else t_ns - self.dt_ns
        self.sensors.advance_filters(ns)
        return self.sensors.reading_at(ns)

    def _try_tick(self) -> None:
        while True:
            # a later tick's reference waiting while the next one's is missing: that one first
            gap = (bool(self.pending) and self.last_t_ns is not None
                   and to_ns(self.pending[0].t) > self.last_t_ns + self.dt_ns)
            if (gap or not self.pending) and self._reference_overdue(later_there=gap):
                self._run(None, self.last_t_ns + self.dt_ns)
            elif self.pending:
                if not self._sensors_ready(self.tick_ns(self.pending[0])):
                    return
                if self.skip_missed and not self.lockstep:
                    self._skip_to_newest_ready()
                ref = self.pending.pop(0)
                self.reference_lost = False
                self._run(ref, self.tick_ns(ref) + self.dt_ns)
            else:
                return

    def _skip_to_newest_ready(self) -> None:
        """Drop the pending references that a newer one whose sensors are there makes stale
        (realtime: the sensors only move on, so the ready ones come first in the queue)."""
        pending = self.pending
        newest = 0
        while newest + 1 < len(pending) and self._sensors_ready(self.tick_ns(pending[newest + 1])):
            newest += 1
        if newest == 0:
            return
        first, last = pending[0].t, pending[newest - 1].t
        del pending[:newest]
        before, self.skipped_ticks = self.skipped_ticks, self.skipped_ticks + newest
        if before == 0 or before // 100 != self.skipped_ticks // 100:  # not a line per tick
            self.get_logger().warning(
                f"behind: skipped the ticks of {first:.3f}-{last:.3f} s for the one of "
                f"{pending[0].t:.3f} s ({self.skipped_ticks} skipped so far)")

    def die_if_due(self, t_ns: int) -> None:
        """The kill fault of this node, at sim time ``t_ns`` (ns) from its fault's time on."""
        if self._kill_at_ns is not None and t_ns >= self._kill_at_ns:
            os.kill(os.getpid(), signal.SIGKILL)

    def _run(self, ref: References | None, t_ns: int) -> None:
        self.die_if_due(t_ns)
        self.last_t_ns = t_ns
        self.process(ref, t_ns)

    def process(self, ref: References | None, t_ns: int) -> None:
        """One tick at reference time ``t_ns``; ``ref`` None: its reference is missing."""
        raise NotImplementedError
