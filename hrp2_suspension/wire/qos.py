"""QoS of every stream of the graph, for its publishers, its subscribers, the bag recorder and
the player alike (the table is in docs/contracts.md, "Topics and QoS").

Lockstep: every stream is reliable and transient-local on both sides: each tick is computed from
the samples of its own instant, so a lost sample would stall the graph or change the run, and a
pair of nodes (or a recorder) that matches a moment late still gets the first samples from the
writer's history. Realtime: the 1 kHz sensor streams are best-effort and volatile (ROS's sensor
data profile: a late sample is worth less than the next one; their bundle ``sensors/tick``
keeps 0.2 s) and ``/clock`` is best-effort keep-last 1 (what rclpy's time source asks for);
so are the joint commands (``stabilizer/joint_command``, ``servo/setpoint``), each
superseded by the next one 5 ms later: reliable, a sample the transport dropped held every
later one back until the writer's next heartbeat repaired it (measured with the servo apart
in realtime: setpoints sent every 5 ms reached the bridge after gaps of 17-43 ms, and the
targets held that long hit a landing into an impact judgement). The rest stays as in
lockstep.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

from .topics import (
    CLOCK,
    IMU,
    JOINT_COMMAND,
    JOINT_STATES,
    ROBOT_MARKERS,
    SENSOR_BUNDLE,
    SERVO_LAW,
    SERVO_SETPOINT,
    STATUS,
    SUSPENSION_MARKERS,
    WRENCH,
    normalize_topic,
)

STREAM_DEPTH = 5000  # 5 s of a 1 kHz stream: a slow listener such as a recorder loses nothing
STATUS_DEPTH = 200  # the judge's status: a late subscriber gets the latest state, a recorder all
SENSOR_DEPTH = 5  # realtime sensor streams (rclpy's qos_profile_sensor_data)
# realtime sensors/tick: 0.2 s of ticks, so a reader busy for tens of ms loses none (its
# samples are still judged by their stamps). At 5 a judge apart lost the 7 bundles after its
# first, every run (busy with its first tick), and was suspended by the sensor source at 35 ms
BUNDLE_DEPTH = 40
MARKER_DEPTH = 250  # 5 s of 50 Hz marker arrays (5.5 kB each): a viewer joining late sees the robot
LAW_DEPTH = 1  # the servo's gains and limits: a reader joining late gets the ones in force
# best-effort in realtime (normalized names): the 1 kHz sensors (and their bundle), /clock,
# the joint commands
REALTIME_STREAMS = frozenset(normalize_topic(t) for t in (CLOCK, IMU, JOINT_STATES,
                                                         *WRENCH.values(), SENSOR_BUNDLE,
                                                         JOINT_COMMAND, SERVO_SETPOINT))


_DEPTHS = {normalize_topic(STATUS): STATUS_DEPTH, normalize_topic(ROBOT_MARKERS): MARKER_DEPTH,
           normalize_topic(SUSPENSION_MARKERS): MARKER_DEPTH, normalize_topic(SERVO_LAW): LAW_DEPTH}
# the realtime streams' depths other than SENSOR_DEPTH
_REALTIME_DEPTHS = {normalize_topic(CLOCK): 1, normalize_topic(SENSOR_BUNDLE): BUNDLE_DEPTH}


def qos_for(topic: str, depth: int | None = None, realtime: bool = False) -> QoSProfile:
    """The QoS of ``topic`` (with or without the leading slash) in lockstep or ``realtime``;
    ``depth`` overrides the history depth (a recorder keeps more)."""
    name = normalize_topic(topic)
    if realtime and name in REALTIME_STREAMS:
        keep = _REALTIME_DEPTHS.get(name, SENSOR_DEPTH)
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth or keep,
                          reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
    default = _DEPTHS.get(name, STREAM_DEPTH)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth or default,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ListenedPublisher(Publisher):
    """A publisher that knows how many readers it matches, from its matched events (as the
    executor delivers them): asking the middleware (``get_subscription_count``) cost about
    0.7 us a call, several calls per simulated millisecond in one loop (5 % of it, py-spy)."""

    matched_readers = 0  # readers matched now (QoS-compatible: they receive what is sent)


def publisher(node: Node, msg_type: type, topic: str, realtime: bool = False
              ) -> ListenedPublisher:
    """A publisher on ``topic`` with the stream's QoS, counting the readers it matches."""
    made: list[ListenedPublisher] = []

    def on_matched(info: object) -> None:
        made[0].matched_readers = int(info.current_count)

    pub = node.create_publisher(msg_type, topic, qos_for(topic, realtime=realtime),
                                event_callbacks=PublisherEventCallbacks(matched=on_matched),
                                publisher_class=ListenedPublisher)
    made.append(pub)
    return pub


def subscription(node: Node, msg_type: type, topic: str, callback: Callable[[Any], None],
                 depth: int | None = None, realtime: bool = False,
                 **kwargs: Any) -> Subscription:
    """A subscription to ``topic`` with the stream's QoS (``kwargs``: e.g. ``raw=True``)."""
    return node.create_subscription(msg_type, topic, callback,
                                    qos_for(topic, depth, realtime), **kwargs)
