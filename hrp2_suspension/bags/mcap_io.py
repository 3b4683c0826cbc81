"""MCAP bags in rosbag2's layout: write raw CDR messages, read and validate them.

A bag is a single ``.mcap`` file as rosbag2's MCAP storage writes it:

* profile ``ros2``;
* one schema per message type, named ``pkg/msg/Name``, encoding ``ros2msg``, whose data is the
  concatenated ``.msg`` definition (main text, then every dependency depth-first behind a line of
  80 ``=`` and ``MSG: pkg/Name``), exactly as ``rosbag2_cpp``'s LocalMessageDefinitionSource;
* one channel per topic (fully qualified name, ``/joint_states``), message encoding ``cdr``,
  metadata ``offered_qos_profiles`` (rosbag2 Jazzy YAML) when known;
* messages are the raw serialized CDR bytes (encapsulation header included), log time in ns;
* zstd-compressed chunks, with the summary section (statistics, chunk indexes).

:class:`BagReader` validates a file completely when it is opened (header, profile, encodings,
summary, every chunk and message), so a bad file fails with a :class:`BagError` naming the file and
the problem before anything uses it.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, MessageIndex, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from ..core.errors import BagError
from ..wire.schema import (  # noqa: F401 - re-exported: the bag's message types
    DELIMITER,
    MessageEncoder,
    full_msgtype,
    get_message_class,
    message_definition,
    msg_dependencies,
    share_directory,
    split_msgtype,
)
from ..wire.topics import normalize_topic

PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
ACCEPTED_SCHEMA_ENCODINGS = ('ros2msg', 'ros2idl')
MESSAGE_ENCODING = 'cdr'
_COMPRESSION = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
    '': CompressionType.NONE,
}
CHUNK_SIZE = 1024 * 1024  # bytes before compression, as rosbag2's MCAP storage


def qos_yaml(reliability: str, durability: str, depth: int) -> str:
    """``offered_qos_profiles`` channel metadata in rosbag2 Jazzy's YAML form (one profile).

    Args:
        reliability: ``reliable`` or ``best_effort``.
        durability: ``volatile`` or ``transient_local``.
        depth: keep-last depth.
    """
    infinite = '    sec: 9223372036\n    nsec: 854775807\n'
    return (
        '- history: keep_last\n'
        f'  depth: {depth}\n'
        f'  reliability: {reliability}\n'
        f'  durability: {durability}\n'
        f'  deadline:\n{infinite}'
        f'  lifespan:\n{infinite}'
        '  liveliness: automatic\n'
        f'  liveliness_lease_duration:\n{infinite}'
        '  avoid_ros_namespace_conventions: false'
    )


class ClosingContext:
    """``with`` support for a class with ``close()``: the file is closed (a written bag
    finalised) also when the block raises."""

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class BagWriter(ClosingContext):
    """Write raw CDR messages to an MCAP file in rosbag2's layout (a context manager).

    Example::

        with BagWriter('run.mcap') as bag:
            bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
            bag.write('/clock', t_ns, raw_bytes)
    """

    def __init__(self, path: str | Path, compression: str = 'zstd',
                 chunk_size: int = CHUNK_SIZE) -> None:
        """Create (truncate) ``path`` and write the MCAP header.

        Args:
            path: output file.
            compression: chunk compression, ``zstd`` (default), ``lz4`` or ``none``.
            chunk_size: bytes of messages gathered (uncompressed) before a chunk is written.

        Raises:
            BagError: unknown compression, or the file cannot be created.
        """
        self.path = Path(path)
        if compression not in _COMPRESSION:
            raise BagError(f'{self.path}: unknown compression {compression!r}')
        try:
            self._stream = open(self.path, 'wb')  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create bag: {exc}') from None
        self._writer = Writer(self._stream, compression=_COMPRESSION[compression],
                              chunk_size=chunk_size)
        self._writer.start(profile=PROFILE, library='hrp2_suspension.bags.mcap_io')
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._sequence: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.closed = False

    def add_topic(self, topic: str, msgtype: str, offered_qos_profiles: str = '') -> None:
        """Register a topic (stored fully qualified) with its message type.

        Adding the same topic with the same type again is a no-op.

        Raises:
            BagError: unknown message type (no ``.msg`` definition), or the topic already has
                another type.
        """
        self._check_open()
        topic = normalize_topic(topic)
        try:
            msgtype = full_msgtype(msgtype)
        except ValueError as exc:
            raise BagError(f'{self.path}: topic {topic}: {exc}') from None
        if topic in self._channels:
            if self._channels[topic][1] != msgtype:
                raise BagError(
                    f'{self.path}: topic {topic} already has type {self._channels[topic][1]},'
                    f' not {msgtype}'
                )
            return
        if msgtype not in self._schemas:
            try:
                definition = message_definition(msgtype)
            except (KeyError, ValueError) as exc:
                raise BagError(
                    f'{self.path}: unknown message type {msgtype} for topic {topic}: {exc}'
                ) from None
            self._schemas[msgtype] = self._writer.register_schema(
                name=msgtype, encoding=SCHEMA_ENCODING, data=definition.encode('utf-8')
            )
        metadata = {'offered_qos_profiles': offered_qos_profiles} if offered_qos_profiles else {}
        channel_id = self._writer.register_channel(
            topic=topic,
            message_encoding=MESSAGE_ENCODING,
            schema_id=self._schemas[msgtype],
            metadata=metadata,
        )
        self._channels[topic] = (channel_id, msgtype)
        self._sequence[topic] = 0
        self.counts[topic] = 0

    def write(
        self, topic: str, log_time_ns: int, data: bytes, publish_time_ns: int | None = None,
        sequence: int | None = None,
    ) -> None:
        """Append one raw serialized CDR message of an added topic.

        ``sequence``: the message's number on its topic (default: this file's count of the
        topic's messages, from 1); a bag split over files numbers on across them.

        Raises:
            BagError: topic not added, bag closed, or not CDR bytes.
        """
        self._check_open()
        topic = normalize_topic(topic)
        entry = self._channels.get(topic)
        if entry is None:
            raise BagError(f'{self.path}: write to topic {topic} that was not added')
        if len(data) < 4:
            raise BagError(f'{self.path}: {topic}: {len(data)} bytes is not a CDR message')
        seq = self._sequence[topic] = (self._sequence[topic] + 1 if sequence is None
                                       else sequence)
        self._writer.add_message(
            channel_id=entry[0],
            log_time=int(log_time_ns),
            data=bytes(data),
            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
            sequence=seq & 0xFFFFFFFF,
        )
        self.counts[topic] += 1

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(self.counts.values())

    @property
    def bytes_written(self) -> int:
        """Bytes in the file so far (the open chunk, up to ``chunk_size`` before compression,
        is not counted until it is written)."""
        return self._stream.tell()

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.finish()
        finally:
            self._stream.close()

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f'{self.path}: bag is closed')


class Decimator:
    """At most ``max_rate_hz`` messages a second of log time per topic: the first of each
    ``1 / max_rate_hz`` period is kept (at 200 Hz, the 1 kHz streams' samples at the 5 ms
    ticks), the rest counted in :attr:`left_out`; ``0``: every message kept."""

    def __init__(self, max_rate_hz: float = 0.0) -> None:
        """Raises:
            BagError: ``max_rate_hz`` is not a finite rate >= 0.
        """
        if not (math.isfinite(max_rate_hz) and max_rate_hz >= 0):
            raise BagError(f'max rate must be a finite rate >= 0 Hz (0: every message), '
                           f'got {max_rate_hz!r}')
        self._period_ns = round(1e9 / max_rate_hz) if max_rate_hz else 0
        self._kept: dict[str, int] = {}  # per topic: the last period a message was kept in
        self.left_out: dict[str, int] = {}

    def keep(self, topic: str, log_time_ns: int) -> bool:
        """Whether the message of ``topic`` at ``log_time_ns`` is kept (a kept one is counted
        as its period's)."""
        if not self._period_ns:
            return True
        period = log_time_ns // self._period_ns
        if period <= self._kept.get(topic, -1):
            self.left_out[topic] = self.left_out.get(topic, 0) + 1
            return False
        self._kept[topic] = period
        return True

    @property
    def left_out_total(self) -> int:
        """Messages left out, all topics."""
        return sum(self.left_out.values())


# Damaged input makes the mcap reader, zstandard, lz4 and struct raise many unrelated types
# (McapError, EndOfFile, ZstdError, RuntimeError, struct.error, ValueError, KeyError, ...): any
# Exception while reading becomes a BagError (BagError itself is re-raised unchanged first).
_READ_ERRORS: tuple[type[BaseException], ...] = (Exception,)


def _why(exc: BaseException) -> str:
    text = str(exc)
    return f'{type(exc).__name__}: {text}' if text else type(exc).__name__


class BagReader(ClosingContext):
    """Open and fully validate an MCAP bag; iterate and decode its raw messages.

    Attributes:
        path: the file.
        start_ns, end_ns: first and last log time (0, 0 for a bag without messages).
        message_count: messages in the bag.
    """

    def __init__(self, path: str | Path, validate: bool = True) -> None:
        """Open ``path`` and validate it.

        Args:
            path: an ``.mcap`` file.
            validate: also read every chunk and message once (CRCs, decompression, record
                structure); on by default so a damaged file fails here, not half-way through use.

        Raises:
            BagError: missing, empty, not an MCAP, truncated or corrupt file, wrong profile,
                schema or message encoding.
        """
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag file')
        if not self.path.is_file():
            raise BagError(f'{self.path}: not a file')
        size = self.path.stat().st_size
        if size == 0:
            raise BagError(f'{self.path}: empty file (0 bytes), not an MCAP bag')
        try:
            self._stream = open(self.path, 'rb')  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise BagError(f'{self.path}: cannot open: {exc}') from None
        try:
            self._open(validate)
        except BagError:
            self._stream.close()
            raise

    def _fail(self, problem: str) -> BagError:
        return BagError(f'{self.path}: {problem}')

    def _open(self, validate: bool) -> None:
        head = self._stream.read(8)
        self._stream.seek(0)
        if head != b'\x89MCAP0\r\n':
            raise self._fail('not an MCAP file (bad magic bytes)')
        try:
            self._reader = SeekingReader(self._stream, validate_crcs=True)
            header = self._reader.get_header()
        except _READ_ERRORS as exc:
            raise self._fail(f'corrupt MCAP header: {_why(exc)}') from None
        if header.profile != PROFILE:
            raise self._fail(f'MCAP profile is {header.profile!r}, expected {PROFILE!r}')
        try:
            summary = self._reader.get_summary()
        except _READ_ERRORS as exc:
            raise self._fail(
                'truncated or corrupt MCAP (cannot read footer/summary:'
                f' {_why(exc)})'
            ) from None
        if summary is None or summary.statistics is None:
            raise self._fail('MCAP without summary/statistics (unfinished or truncated recording)')
        self._summary = summary
        self._channels: dict[int, Channel] = dict(summary.channels)
        self._schemas: dict[int, Schema] = dict(summary.schemas)
        self._topics: dict[str, tuple[str, int]] = {}
        for cid, channel in self._channels.items():
            if channel.message_encoding != MESSAGE_ENCODING:
                raise self._fail(
                    f'topic {channel.topic}: message encoding {channel.message_encoding!r},'
                    f' expected {MESSAGE_ENCODING!r}'
                )
            schema = self._schemas.get(channel.schema_id)
            if schema is None:
                raise self._fail(
                    f'topic {channel.topic}: no schema (schema id {channel.schema_id})'
                )
            if schema.encoding not in ACCEPTED_SCHEMA_ENCODINGS:
                raise self._fail(
                    f'topic {channel.topic}: schema encoding {schema.encoding!r}, expected one of'
                    f' {ACCEPTED_SCHEMA_ENCODINGS}'
                )
            count = summary.statistics.channel_message_counts.get(cid, 0)
            if channel.topic in self._topics:
                other, n = self._topics[channel.topic]
                if other != schema.name:
                    raise self._fail(
                        f'topic {channel.topic} recorded with two types: {other}, {schema.name}'
                    )
                count += n
            self._topics[channel.topic] = (schema.name, count)
        stats = summary.statistics
        self.message_count = stats.message_count
        self.start_ns = stats.message_start_time if stats.message_count else 0
        self.end_ns = stats.message_end_time if stats.message_count else 0
        if validate:
            self._validate_messages()

    def _validate_messages(self) -> None:
        counts: dict[int, int] = {}
        n = 0
        try:
            for _schema, channel, message in self._reader.iter_messages(log_time_order=False):
                counts[channel.id] = counts.get(channel.id, 0) + 1
                n += 1
                if len(message.data) < 4 or message.data[:2] not in (b'\x00\x00', b'\x00\x01'):
                    raise self._fail(
                        f'message {n} on {channel.topic} is not CDR (bad encapsulation header)'
                    )
        except BagError:
            raise
        except _READ_ERRORS as exc:
            raise self._fail(
                f'corrupt MCAP data after {n} messages: {_why(exc)}'
            ) from None
        if n != self.message_count:
            raise self._fail(
                f'corrupt MCAP: summary says {self.message_count} messages, chunks hold {n}'
            )
        expected = self._summary.statistics.channel_message_counts  # _open checked it is there
        for cid, count in counts.items():
            if expected.get(cid, 0) != count:
                topic = self._channels[cid].topic
                raise self._fail(
                    f'corrupt MCAP: {topic} has {count} messages,'
                    f' summary says {expected.get(cid, 0)}'
                )
        self._validate_message_indexes()

    def _validate_message_indexes(self) -> None:
        """Every chunk's message index entries within its chunk (times and offsets): readers
        that seek by them (rosbag2, Foxglove) would otherwise read garbage where the reading
        above, which goes by the chunks, saw none."""
        self._stream.seek(0)
        chunk: Chunk | None = None
        try:
            for record in StreamReader(self._stream, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    chunk = record
                elif isinstance(record, MessageIndex):
                    for log_time, offset in record.records:
                        if (chunk is None or offset >= chunk.uncompressed_size
                                or not chunk.message_start_time <= log_time
                                <= chunk.message_end_time):
                            raise self._fail(
                                f'corrupt MCAP: message index of channel {record.channel_id} '
                                f'points outside its chunk (log time {log_time}, offset '
                                f'{offset})'
                            )
        except BagError:
            raise
        except _READ_ERRORS as exc:
            raise self._fail(f'corrupt MCAP record structure: {_why(exc)}') from None
        finally:
            self._stream.seek(0)

    def close(self) -> None:
        """Close the file."""
        self._stream.close()

    def topics(self) -> dict[str, tuple[str, int]]:
        """``{topic: (msgtype, message count)}``; topics are fully qualified (``/zmp``)."""
        return dict(self._topics)

    def msgtype(self, topic: str) -> str:
        """Message type of a topic (accepts ``zmp`` or ``/zmp``).

        Raises:
            BagError: the bag has no such topic.
        """
        entry = self._topics.get(normalize_topic(topic))
        if entry is None:
            raise self._fail(f'no topic {normalize_topic(topic)}')
        return entry[0]

    def definition(self, msgtype: str) -> str:
        """Stored schema text of a message type (empty if the bag has none)."""
        for schema in self._schemas.values():
            if schema.name == full_msgtype(msgtype):
                return schema.data.decode('utf-8', errors='replace')
        return ''

    @property
    def duration_ns(self) -> int:
        """``end_ns - start_ns``."""
        return self.end_ns - self.start_ns

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield ``(topic, msgtype, log_time_ns, raw CDR bytes)`` in log-time order.

        Args:
            topics: only these topics (``zmp`` or ``/zmp``); all when None.
            start_ns: only messages with log time >= this.
            end_ns: only messages with log time < this.

        Raises:
            BagError: unreadable data (only possible when opened with ``validate=False``).
        """
        wanted = None if topics is None else sorted({normalize_topic(t) for t in topics})
        try:
            for schema, channel, message in self._reader.iter_messages(
                topics=wanted, starting_at=start_ns, ending_before=end_ns, log_time_order=True
            ):
                name = schema.name if schema is not None else ''
                yield channel.topic, name, message.log_time, bytes(message.data)
        except _READ_ERRORS as exc:
            raise self._fail(f'corrupt MCAP data: {_why(exc)}') from None

    def check_types(self, topics: Iterable[str] | None = None) -> None:
        """Make sure the message types of ``topics`` (all when None) are importable.

        Raises:
            BagError: listing every topic whose type is unknown here.
        """
        names = self._topics if topics is None else [normalize_topic(t) for t in topics]
        bad = []
        for topic in names:
            msgtype = self.msgtype(topic)
            try:
                get_message_class(msgtype)
            except KeyError as exc:
                bad.append(f'{topic} ({msgtype}: {exc})')
        if bad:
            raise self._fail('unknown message type on ' + '; '.join(bad))

    def decode(self, msgtype: str, data: bytes) -> Any:
        """Deserialize raw CDR bytes into an rclpy message of ``msgtype``.

        Raises:
            BagError: unknown type or bytes that do not deserialize.
        """
        try:
            cls = get_message_class(msgtype)
        except KeyError as exc:
            raise self._fail(f'unknown message type {msgtype}: {exc}') from None
        from rclpy.serialization import deserialize_message

        try:
            return deserialize_message(data, cls)
        except Exception as exc:  # rclpy raises a bare RuntimeError-ish _rclpy error
            raise self._fail(f'cannot deserialize a {msgtype}: {exc}') from None


def require_topics(reader: BagReader, needed: Iterable[str], check_types: bool = True) -> None:
    """Make sure the bag has every topic in ``needed`` and (``check_types``) that their types
    are importable.

    Raises:
        BagError: naming the file and listing every missing topic (or unknown type).
    """
    needed = [normalize_topic(t) for t in needed]
    have = reader.topics()
    missing = [t for t in needed if t not in have]
    if missing:
        raise BagError(
            f'{reader.path}: missing topic(s) {", ".join(missing)}'
            f' (the bag has {", ".join(sorted(have)) or "no topics"})'
        )
    if check_types:
        reader.check_types(needed)


def decode_clock_ns(data: bytes) -> int:
    """Sim time (ns) in the raw CDR bytes of a ``rosgraph_msgs/msg/Clock``.

    Clock is ``builtin_interfaces/Time clock`` = int32 sec, uint32 nanosec right after the 4-byte
    encapsulation header; decoding it directly avoids a deserialize per /clock message.
    """
    if len(data) < 12:
        raise ValueError(f'{len(data)} bytes is too short for a rosgraph_msgs/msg/Clock')
    order = '<' if data[1] == 1 else '>'
    sec, nsec = struct.unpack_from(order + 'iI', data, 4)
    return sec * 1_000_000_000 + nsec
