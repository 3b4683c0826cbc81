"""Bag recorder node: raw subscriptions on every graph topic, written to an MCAP bag.

Each topic is subscribed with ``raw=True`` so the callback receives the serialized CDR bytes as
they came off the wire and writes them unchanged (as rosbag2 does). Bytes made by
``rclpy.serialization.serialize_message`` carry extra trailing bytes and uninitialised padding that
strict readers (rosbags) reject, so the recorder never re-serializes.

Log time is the node's clock: with ``use_sim_time`` it is the stamp of the latest ``/clock``
message the recorder received (``/clock`` messages themselves are logged at their own stamp),
otherwise the system time.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from hrp2_suspension.bags.folder import BagTarget
from hrp2_suspension.bags.mcap_io import (
    BagError,
    Decimator,
    decode_clock_ns,
    full_msgtype,
    get_message_class,
    qos_yaml,
)
from hrp2_suspension.wire import topics as T
from hrp2_suspension.wire.cdr import leading_stamp_ns, marker_array_stamp_ns
from hrp2_suspension.wire.qos import STREAM_DEPTH, qos_for
from hrp2_suspension.wire.topics import normalize_topic

DEFAULT_TOPICS: dict[str, str] = dict(T.TOPIC_TYPES)
DEPTH = STREAM_DEPTH  # for every topic, the status too
PROGRESS_PERIOD_S = 2.0


# message types whose CDR starts with a builtin_interfaces/Time stamp (a std_msgs/Header first)
STAMPED_TYPES = frozenset({
    'sensor_msgs/msg/JointState', 'sensor_msgs/msg/Imu', 'geometry_msgs/msg/WrenchStamped',
    'geometry_msgs/msg/PointStamped', 'geometry_msgs/msg/PoseArray', 'std_msgs/msg/Header',
    'diagnostic_msgs/msg/DiagnosticArray',
})


def qos_for_topic(topic: str, realtime: bool = False) -> QoSProfile:
    """Subscription QoS of a graph topic: the stream's own (``wire.qos``, lockstep or
    ``realtime``), deep enough that a recorder lagging behind loses nothing; in lockstep
    transient-local, so what the graph published before this recorder matched is delivered from
    the writers' history."""
    return qos_for(topic, DEPTH, realtime)


def qos_metadata(qos: QoSProfile) -> str:
    """``offered_qos_profiles`` YAML of a profile (stored in the bag's channel metadata)."""
    reliability = 'best_effort' if qos.reliability == ReliabilityPolicy.BEST_EFFORT else 'reliable'
    durability = (
        'transient_local' if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else 'volatile'
    )
    return qos_yaml(reliability, durability, qos.depth)


class BagRecorder(Node):
    """Record topics of the graph into an MCAP bag (raw CDR bytes, log time = node clock)."""

    def __init__(
        self,
        path: BagTarget | str | Path,
        topics: Mapping[str, str] | None = None,
        *,
        use_sim_time: bool | None = None,
        realtime: bool = False,
        progress: bool = False,
        compression: str = 'zstd',
        max_rate_hz: float = 0.0,
        node_name: str = 'bag_recorder',
        **node_kwargs: Any,
    ) -> None:
        """Open the bag and subscribe.

        Args:
            path: output ``.mcap`` file (overwritten), or a split bag's folder and limits.
            topics: ``{topic: msgtype}`` to record; default :data:`DEFAULT_TOPICS`.
            use_sim_time: set the node's ``use_sim_time`` parameter (None: leave it as given by
                ``parameter_overrides`` / the command line; default false).
            realtime: the graph runs in realtime mode (its sensor streams are best-effort).
            progress: print messages written and sim time on stderr every 2 s wall.
            compression: chunk compression (``zstd``, ``lz4``, ``none``).
            max_rate_hz: keep at most this many messages a second of log time per topic (the
                first of each 1/max_rate period: at 200 Hz the 1 kHz streams keep the samples
                at the 5 ms ticks); 0: every message. What it leaves out is counted
                (:attr:`left_out`).
            node_name: node name.
            **node_kwargs: passed to :class:`rclpy.node.Node` (``context``,
                ``parameter_overrides``, ...).

        Raises:
            BagError: the file cannot be created, a message type is unknown or
                ``max_rate_hz`` is not a finite rate >= 0.
        """
        self._decimator = Decimator(max_rate_hz)
        if use_sim_time is not None:
            overrides = list(node_kwargs.pop('parameter_overrides', None) or [])
            overrides.append(Parameter('use_sim_time', Parameter.Type.BOOL, use_sim_time))
            node_kwargs['parameter_overrides'] = overrides
        super().__init__(node_name, **node_kwargs)
        wanted = {normalize_topic(k): v for k, v in (topics or DEFAULT_TOPICS).items()}
        classes = {}
        for topic, msgtype in wanted.items():
            try:
                classes[topic] = get_message_class(msgtype)
            except KeyError as exc:
                raise BagError(
                    f'{path}: topic {topic}: unknown message type {msgtype}: {exc}'
                ) from None
        self._lock = threading.Lock()
        self._writer = BagTarget.of(path).writer(compression)
        self.path = self._writer.path
        self.progress = progress
        self._sim = bool(self.get_parameter('use_sim_time').value)
        self._clock_topic = normalize_topic(T.CLOCK)
        self._last_clock_ns = 0
        self._next_progress = time.monotonic() + PROGRESS_PERIOD_S
        self._subscriptions_by_topic = {}
        self._stamped = {t for t, m in wanted.items() if full_msgtype(m) in STAMPED_TYPES}
        self._marker_arrays = {t for t, m in wanted.items()
                               if full_msgtype(m) == 'visualization_msgs/msg/MarkerArray'}
        for topic, msgtype in wanted.items():
            qos = qos_for_topic(topic, realtime)
            self._writer.add_topic(topic, msgtype, qos_metadata(qos))
            self._subscriptions_by_topic[topic] = self.create_subscription(
                classes[topic], topic, self._callback(topic), qos, raw=True
            )
        if self._sim and self._clock_topic not in wanted:
            # track sim time even when /clock itself is not recorded
            from rosgraph_msgs.msg import Clock

            self._subscriptions_by_topic[self._clock_topic] = self.create_subscription(
                Clock, self._clock_topic, self._on_clock_only,
                qos_for_topic(self._clock_topic, realtime),
                raw=True,
            )

    def _callback(self, topic: str) -> Any:
        if topic == self._clock_topic:
            return self._on_clock
        return lambda data: self._record(topic, data)

    def _on_clock_only(self, data: bytes) -> None:
        self._last_clock_ns = max(self._last_clock_ns, decode_clock_ns(data))

    def _on_clock(self, data: bytes) -> None:
        stamp = decode_clock_ns(data)
        with self._lock:
            self._last_clock_ns = max(self._last_clock_ns, stamp)
            self._write(self._clock_topic, stamp, data)

    def _record(self, topic: str, data: bytes) -> None:
        # a stamped message is logged at its own stamp: samples that reach a late-matching
        # recorder from the writer's (transient-local) history still land at their sim time
        if topic in self._stamped:
            stamp = leading_stamp_ns(data)
        elif topic in self._marker_arrays:  # no header: its first marker's stamp
            stamp = marker_array_stamp_ns(data)
        else:
            stamp = None
        with self._lock:
            self._write(topic, self.log_time_ns() if stamp is None else stamp, data)

    def _write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        if self._writer.closed:
            return
        if not self._decimator.keep(topic, log_time_ns):
            return
        self._writer.write(topic, log_time_ns, data)
        if self.progress and time.monotonic() >= self._next_progress:
            self._next_progress = time.monotonic() + PROGRESS_PERIOD_S
            self._print_progress()

    def log_time_ns(self) -> int:
        """Current log time: latest /clock stamp (sim time) or the system time."""
        if self._sim:
            return self._last_clock_ns
        return self.get_clock().now().nanoseconds

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (fully qualified names)."""
        with self._lock:
            return dict(self._writer.counts)

    @property
    def left_out(self) -> dict[str, int]:
        """Messages per topic that ``max_rate_hz`` left out."""
        with self._lock:
            return dict(self._decimator.left_out)

    @property
    def message_count(self) -> int:
        """Messages written in total."""
        with self._lock:
            return self._writer.message_count

    def _print_progress(self) -> None:
        n = self._writer.message_count
        t = self.log_time_ns() * 1e-9
        clock = f'sim time {t:.3f} s' if self._sim else f'time {t:.3f} s'
        left = self._decimator.left_out_total
        out = f', {left} left out by the max rate' if left else ''
        print(f'[record] {self.path}: {n} messages{out}, {clock}', file=sys.stderr, flush=True)

    def close(self) -> None:
        """Stop recording and finalise the bag (idempotent); the node stays alive."""
        with self._lock:
            if self._writer.closed:
                return
            for sub in self._subscriptions_by_topic.values():
                self.destroy_subscription(sub)
            self._subscriptions_by_topic.clear()
            if self.progress:
                self._print_progress()
            self._writer.close()

    def destroy_node(self) -> None:
        """Finalise the bag, then destroy the node."""
        self.close()
        super().destroy_node()
