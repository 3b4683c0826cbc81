"""QoS of every stream of the graph, for its publishers, its subscribers, the bag recorder and
the player alike (the table is in docs/contracts.md, "Topics and QoS").

Every stream is reliable and transient-local on both sides: lockstep computes each tick from
the samples of its own instant, so a lost sample would stall the graph or change the run, and a
pair of nodes (or a recorder) that matches a moment late still gets the first samples from the
writer's history.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

from .topics import STATUS, normalize_topic

STREAM_DEPTH = 5000  # 5 s of a 1 kHz stream: a slow listener such as a recorder loses nothing
STATUS_DEPTH = 200  # the judge's status: a late subscriber gets the latest state, a recorder all


def qos_for(topic: str, depth: int | None = None) -> QoSProfile:
    """The QoS of ``topic`` (with or without the leading slash); ``depth`` overrides the
    history depth (a recorder keeps more)."""
    default = STATUS_DEPTH if normalize_topic(topic) == normalize_topic(STATUS) else STREAM_DEPTH
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth or default,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def publisher(node: Node, msg_type: type, topic: str) -> Publisher:
    """A publisher on ``topic`` with the stream's QoS."""
    return node.create_publisher(msg_type, topic, qos_for(topic))


def subscription(node: Node, msg_type: type, topic: str, callback: Callable[[Any], None],
                 depth: int | None = None, **kwargs: Any) -> Subscription:
    """A subscription to ``topic`` with the stream's QoS (``kwargs``: e.g. ``raw=True``)."""
    return node.create_subscription(msg_type, topic, callback, qos_for(topic, depth), **kwargs)
