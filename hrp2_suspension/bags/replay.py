"""Bag player node: publish a recorded MCAP bag's raw messages with their original timing.

Everything is validated when the player is constructed (the whole file is read once, topics and
message types are checked and imported), so a bad bag fails with a :class:`BagError` before a single
message is published. :meth:`BagPlayer.play` then publishes every message's raw CDR bytes on its
topic, sleeping ``(log time difference) / rate`` of wall time between messages, and drives
``/clock``: from the bag's own ``/clock`` messages when it has them, otherwise synthesised from the
log times every ``clock_period_s``.

Publishers have each topic's lockstep QoS (``wire.qos``: reliable, transient-local): a reliable
publisher matches both reliable and best-effort subscriptions.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from rclpy.node import Node

from hrp2_suspension.bags.folder import open_bag
from hrp2_suspension.bags.mcap_io import BagError, get_message_class, require_topics
from hrp2_suspension.wire import topics as T
from hrp2_suspension.wire.qos import qos_for
from hrp2_suspension.wire.topics import normalize_topic

PROGRESS_PERIOD_S = 2.0
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'


class BagPlayer(Node):
    """Replay an MCAP bag into the graph (raw bytes, original timing / rate, drives /clock)."""

    def __init__(
        self,
        path: str | Path,
        *,
        rate: float = 1.0,
        topics: Iterable[str] | None = None,
        start_s: float = 0.0,
        loop: bool = False,
        clock: bool = True,
        clock_period_s: float = 0.001,
        progress: bool = False,
        node_name: str = 'bag_player',
        **node_kwargs: Any,
    ) -> None:
        """Open and validate the bag, then create the publishers (nothing is published yet).

        Args:
            path: the ``.mcap`` bag.
            rate: playback speed factor (> 0; ``float('inf')``: as fast as possible).
            topics: subset of topics to publish (``zmp`` or ``/zmp``); default all. ``/clock`` is
                driven regardless unless ``clock`` is false.
            start_s: skip the first ``start_s`` seconds of the bag (log time from its start).
            loop: play again from ``start_s`` when the end is reached (until :meth:`stop`).
            clock: drive ``/clock`` (from the bag, or synthesised if the bag has none).
            clock_period_s: period of the synthesised ``/clock`` (bag log time), s.
            progress: print messages published and bag time on stderr every 2 s wall.
            node_name: node name.
            **node_kwargs: passed to :class:`rclpy.node.Node` (``context``, ...).

        Raises:
            BagError: bad file, missing topics, unknown types or invalid options; the message
                names the file and the problem.
        """
        reader = open_bag(path)  # full validation: header, summary, every chunk and message
        self.path = reader.path
        try:
            have = reader.topics()
            if not rate > 0:
                raise BagError(f'{self.path}: rate must be > 0, got {rate}')
            if not start_s >= 0:
                raise BagError(f'{self.path}: start must be >= 0 s, got {start_s}')
            if not clock_period_s > 0:
                raise BagError(f'{self.path}: clock period must be > 0 s, got {clock_period_s}')
            if topics is None:
                selected = sorted(have)
            else:
                selected = sorted({normalize_topic(t) for t in topics})
                require_topics(reader, selected, check_types=False)
            self._clock_topic = normalize_topic(T.CLOCK)
            self.bag_has_clock = self._clock_topic in have and have[self._clock_topic][1] > 0
            if clock and self.bag_has_clock and self._clock_topic not in selected:
                selected.append(self._clock_topic)
            if not clock and self._clock_topic in selected:
                selected.remove(self._clock_topic)
            if not selected:
                raise BagError(f'{self.path}: no topics to play')
            selected.sort()
            reader.check_types(selected)
            if clock and not self.bag_has_clock:
                get_message_class(CLOCK_TYPE)
            self.start_ns = reader.start_ns + int(round(start_s * 1e9))
            if reader.message_count and self.start_ns > reader.end_ns:
                raise BagError(
                    f'{self.path}: start {start_s} s is past the end of the bag'
                    f' ({reader.duration_ns * 1e-9:.3f} s)'
                )
        except BaseException:
            reader.close()
            raise
        self._reader = reader
        self.topics = selected
        self.rate = rate
        self.loop = loop
        self.clock = clock
        self.clock_period_ns = max(1, int(round(clock_period_s * 1e9)))
        self.progress = progress
        self._stop = threading.Event()
        # (bag time ns, call): play() makes the call, in its thread, before it publishes the
        # first message at or after that time (rejudge: the operator's request, answered)
        self.holds: list[tuple[int, Callable[[], None]]] = []
        # called with each message's bag time (ns) before it is published, after the rate's
        # wait: it may block to keep a reader from falling behind (rejudge: the node's ticks)
        self.pace: Callable[[int], None] | None = None
        self.published = 0
        super().__init__(node_name, **node_kwargs)
        self._publishers_by_topic = {}
        for topic in selected:
            cls = get_message_class(have[topic][0])
            self._publishers_by_topic[topic] = self.create_publisher(
                cls, topic, qos_for(topic)
            )
        self._synth_clock = None
        if clock and not self.bag_has_clock:
            from rosgraph_msgs.msg import Clock

            self._clock_cls = Clock
            self._synth_clock = self.create_publisher(
                Clock, self._clock_topic, qos_for(self._clock_topic)
            )

    def wait_for_subscribers(self, timeout_s: float, topics: Iterable[str] | None = None) -> bool:
        """Wait until every publisher of ``topics`` (default all) has a matched subscription.

        Returns:
            Whether all were matched within ``timeout_s`` wall seconds.
        """
        names = self.topics if topics is None else [normalize_topic(t) for t in topics]
        pubs = [self._publishers_by_topic[t] for t in names if t in self._publishers_by_topic]
        if self._synth_clock is not None and (topics is None or self._clock_topic in names):
            pubs.append(self._synth_clock)
        deadline = time.monotonic() + timeout_s
        while True:
            if all(p.get_subscription_count() > 0 for p in pubs):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)

    def stop(self) -> None:
        """Ask a running :meth:`play` to return (thread-safe)."""
        self._stop.set()

    def _sleep_until(self, target: float) -> None:
        delay = target - time.monotonic()
        if delay > 0:
            self._stop.wait(delay)

    def _publish_clock(self, t_ns: int) -> None:
        assert self._synth_clock is not None
        msg = self._clock_cls()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self._synth_clock.publish(msg)

    def play(self) -> int:
        """Publish the bag (blocking; once, or until :meth:`stop` with ``loop``).

        Returns:
            Number of messages published (synthesised /clock included).
        """
        next_progress = time.monotonic() + PROGRESS_PERIOD_S
        while not self._stop.is_set():
            wall0 = time.monotonic()
            t0 = self.start_ns
            next_tick = t0
            fast = self.rate == float('inf')
            for topic, _msgtype, t_ns, data in self._reader.messages(
                topics=self.topics, start_ns=self.start_ns
            ):
                if self._stop.is_set():
                    break
                if self._synth_clock is not None:
                    while next_tick <= t_ns and not self._stop.is_set():
                        if not fast:
                            self._sleep_until(wall0 + (next_tick - t0) * 1e-9 / self.rate)
                        self._publish_clock(next_tick)
                        self.published += 1
                        next_tick += self.clock_period_ns
                if not fast:
                    self._sleep_until(wall0 + (t_ns - t0) * 1e-9 / self.rate)
                while self.holds and t_ns >= self.holds[0][0] and not self._stop.is_set():
                    self.holds.pop(0)[1]()
                if self.pace is not None:
                    self.pace(t_ns)
                if self._stop.is_set():
                    break
                self._publishers_by_topic[topic].publish(data)
                self.published += 1
                if self.progress and time.monotonic() >= next_progress:
                    next_progress = time.monotonic() + PROGRESS_PERIOD_S
                    self._print_progress(t_ns)
            if not self.loop:
                break
        if self.progress:
            self._print_progress(None)
        return self.published

    def _print_progress(self, t_ns: int | None) -> None:
        where = '' if t_ns is None else f', bag time {(t_ns - self._reader.start_ns) * 1e-9:.3f} s'
        print(
            f'[replay] {self.path}: {self.published} messages published{where}',
            file=sys.stderr, flush=True,
        )

    def destroy_node(self) -> None:
        """Close the bag and destroy the node."""
        self._stop.set()
        self._reader.close()
        super().destroy_node()
