"""Bags split over several files, in rosbag2's folder layout, and one way to open any bag.

A long recording is split as ``ros2 bag record --max-bag-size / --max-bag-duration`` splits it:
the bag is a folder ``NAME/`` holding ``NAME_0.mcap``, ``NAME_1.mcap``, ... and rosbag2's
``metadata.yaml`` (version 9: the files, their start, duration and message count, every topic
with its type, QoS and message count). Each file is a complete MCAP bag of its own (every topic
registered, summary written), a message goes to exactly one file, and a topic's sequence
numbers run on across the files, so a reader can check that nothing was lost or written twice.
``metadata.yaml`` is rewritten at every split, so a recording that is killed leaves its finished
files listed.

:func:`open_bag` opens a single ``.mcap`` file or such a folder; both give the same reader
interface (topics, times, messages in log-time order, decode).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..core.errors import BagError
from ..wire.topics import normalize_topic
from .mcap_io import CHUNK_SIZE, BagReader, BagWriter, ClosingContext, full_msgtype

METADATA = "metadata.yaml"
METADATA_VERSION = 9  # rosbag2 Jazzy
STORAGE = "mcap"


@dataclass(frozen=True)
class BagTarget:
    """Where a run's bag goes and when it is split.

    Attributes:
        path: a ``.mcap`` file (no split), or the bag folder (split).
        max_bytes: start a new file once the current one holds this many bytes (a file ends
            within an eighth of it, and its summary); 0: no limit (rosbag2's ``--max-bag-size``).
        max_duration_s: start a new file once the current one spans this much log time, s;
            0: no limit (rosbag2's ``--max-bag-duration``).
    """

    path: Path
    max_bytes: int = 0
    max_duration_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))
        if isinstance(self.max_bytes, bool) or not isinstance(self.max_bytes, int) \
                or self.max_bytes < 0:
            raise BagError(f"max bag size must be a whole number of bytes >= 0 (0: no limit), "
                           f"got {self.max_bytes!r}")
        if not (math.isfinite(self.max_duration_s) and self.max_duration_s >= 0):
            raise BagError(f"max bag duration must be a finite number of seconds >= 0 "
                           f"(0: no limit), got {self.max_duration_s!r}")
        if self.split and self.path.suffix == ".mcap":
            raise BagError(f"{self.path}: a split bag is a folder (rosbag2's layout); "
                           f"name the folder, not a .mcap file")

    @classmethod
    def of(cls, target: BagTarget | Path | str) -> BagTarget:
        """A target from a path (one file, no split) or a target."""
        return target if isinstance(target, BagTarget) else cls(Path(target))

    @property
    def split(self) -> bool:
        """The bag is split over files in a folder."""
        return self.max_bytes > 0 or self.max_duration_s > 0

    def writer(self, compression: str = "zstd") -> BagWriter | SplitBagWriter:
        """Open the bag for writing: a :class:`BagWriter` for one file, else a folder."""
        if self.split:
            return SplitBagWriter(self, compression)
        return BagWriter(self.path, compression)


class SplitBagWriter(ClosingContext):
    """A bag in rosbag2's folder layout, a new file whenever the current one is full.

    It writes like :class:`BagWriter` (``add_topic``, ``write``, ``counts``, ``close``); a file
    is closed and the next one opened before the first message that finds the current one at
    its size or duration limit.
    """

    def __init__(self, target: BagTarget, compression: str = "zstd") -> None:
        """Create the folder (it must not exist or be empty) and its first file.

        Raises:
            BagError: the folder holds files already, or a file cannot be created.
        """
        self.path = target.path
        self.target = target
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError(f"{self.path}: exists and is not an empty folder; a split bag "
                           f"needs a new one")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BagError(f"{self.path}: cannot create the bag folder: {exc}") from None
        self.compression = compression
        self._max_ns = round(target.max_duration_s * 1e9)
        # the size is seen as chunks are written: chunks of an eighth of the limit (compressed,
        # less) keep a file within 1/8 of it
        self._chunk_size = (min(CHUNK_SIZE, max(4096, target.max_bytes // 8))
                            if target.max_bytes else CHUNK_SIZE)
        self._topics: dict[str, tuple[str, str]] = {}  # topic: (msgtype, offered QoS YAML)
        self._sequence: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.files: list[dict[str, Any]] = []  # per finished file: path, start, duration, count
        self.closed = False
        self._file: BagWriter | None = None
        self._open_next()

    def _open_next(self) -> None:
        name = f"{self.path.name}_{len(self.files)}.{STORAGE}"
        self._file = BagWriter(self.path / name, self.compression, self._chunk_size)
        self._first_ns: int | None = None  # the file's earliest and latest log times
        self._last_ns: int | None = None
        self._opened_ns: int | None = None  # its first message's: the duration counts from it
        for topic, (msgtype, qos) in self._topics.items():
            self._file.add_topic(topic, msgtype, qos)

    def _finish_file(self) -> None:
        assert self._file is not None
        self._file.close()
        start = self._first_ns or 0
        self.files.append({
            "path": self._file.path.name,
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": (self._last_ns or 0) - start},
            "message_count": self._file.message_count,
        })

    def add_topic(self, topic: str, msgtype: str, offered_qos_profiles: str = "") -> None:
        """Register a topic in this file and in every file after it (see
        :meth:`BagWriter.add_topic`)."""
        self._check_open()
        assert self._file is not None
        self._file.add_topic(topic, msgtype, offered_qos_profiles)  # raises for a bad one
        name = normalize_topic(topic)
        if name not in self._topics:
            self._topics[name] = (full_msgtype(msgtype), offered_qos_profiles)
            self._sequence[name] = 0
            self.counts[name] = 0

    def write(self, topic: str, log_time_ns: int, data: bytes,
              publish_time_ns: int | None = None) -> None:
        """Append one raw CDR message, in a new file when the current one is full.

        Raises:
            BagError: as :meth:`BagWriter.write`.
        """
        self._check_open()
        assert self._file is not None
        if self._full(log_time_ns):
            self._finish_file()
            self._write_metadata()
            self._open_next()
        name = normalize_topic(topic)
        if name not in self._sequence:
            raise BagError(f"{self.path}: write to topic {name} that was not added")
        sequence = self._sequence[name] + 1
        self._file.write(name, log_time_ns, data, publish_time_ns, sequence=sequence)
        self._sequence[name] = sequence
        self.counts[name] += 1
        if self._opened_ns is None:
            self._opened_ns = self._first_ns = log_time_ns
        self._first_ns = min(self._first_ns, log_time_ns)
        self._last_ns = log_time_ns if self._last_ns is None else max(self._last_ns,
                                                                       log_time_ns)

    def _full(self, log_time_ns: int) -> bool:
        assert self._file is not None
        if self._opened_ns is None:  # a file holds one message at least
            return False
        if self.target.max_bytes and self._file.bytes_written >= self.target.max_bytes:
            return True
        return bool(self._max_ns) and log_time_ns - self._opened_ns >= self._max_ns

    @property
    def message_count(self) -> int:
        """Messages written so far, in all files."""
        return sum(self.counts.values())

    def close(self) -> None:
        """Close the last file and write ``metadata.yaml`` (idempotent)."""
        if self.closed:
            return
        self.closed = True
        self._finish_file()
        self._write_metadata()

    def _write_metadata(self) -> None:
        starts = [f["starting_time"]["nanoseconds_since_epoch"] for f in self.files
                  if f["message_count"]]
        ends = [f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"]
                for f in self.files if f["message_count"]]
        start = min(starts, default=0)
        info = {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE,
            "duration": {"nanoseconds": max(ends, default=0) - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f["message_count"] for f in self.files),
            "topics_with_message_count": [
                {"topic_metadata": {
                    "name": topic,
                    "type": msgtype,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": yaml.safe_load(qos) if qos else [],
                    "type_description_hash": "",
                }, "message_count": self._counted(topic)}
                for topic, (msgtype, qos) in self._topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f["path"] for f in self.files],
            "files": self.files,
            "custom_data": None,
            "ros_distro": "jazzy",
        }
        text = yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False)
        scratch = self.path / f".{METADATA}.tmp"
        scratch.write_text(text)
        scratch.replace(self.path / METADATA)  # a reader never sees half a file

    def _counted(self, topic: str) -> int:
        """Messages of ``topic`` in the finished files (metadata lists only those)."""
        if self.closed:
            return self.counts[topic]
        assert self._file is not None
        return self.counts[topic] - self._file.counts.get(topic, 0)

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f"{self.path}: bag is closed")


class BagFolder(ClosingContext):
    """A bag folder (rosbag2's layout) read as one bag: the files of its ``metadata.yaml``,
    each validated as :class:`BagReader` validates a file, their messages merged in log-time
    order. Same interface as :class:`BagReader`."""

    def __init__(self, path: str | Path, validate: bool = True) -> None:
        """Open every file of the folder.

        Raises:
            BagError: no or bad ``metadata.yaml``, a listed file missing or unreadable, a topic
                with two types, or message counts that differ from the metadata's.
        """
        self.path = Path(path)
        meta = self.path / METADATA
        if not meta.is_file():
            raise BagError(f"{self.path}: a bag folder needs {METADATA} (rosbag2's layout); "
                           f"none there")
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            names = list(info["relative_file_paths"])
            listed = {t["topic_metadata"]["name"]: int(t["message_count"])
                      for t in info["topics_with_message_count"]}
        except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagError(f"{self.path}/{METADATA}: not rosbag2 bag metadata: "
                           f"{type(exc).__name__}: {exc}") from None
        if info.get("storage_identifier") != STORAGE:
            raise BagError(f"{self.path}/{METADATA}: storage {info.get('storage_identifier')!r}"
                           f", only {STORAGE!r} is read here")
        if not names:
            raise BagError(f"{self.path}/{METADATA}: lists no files")
        self.readers: list[BagReader] = []
        try:
            for name in names:
                self.readers.append(BagReader(self.path / Path(name).name, validate))
            self._topics = self._merge_topics()
        except BagError:
            self.close()
            raise
        for topic, (_, count) in self._topics.items():
            if topic in listed and listed[topic] != count:
                self.close()
                raise BagError(f"{self.path}: {topic} has {count} messages in the files, "
                               f"{METADATA} says {listed[topic]}")
        with_messages = [r for r in self.readers if r.message_count]
        self.message_count = sum(r.message_count for r in self.readers)
        self.start_ns = min((r.start_ns for r in with_messages), default=0)
        self.end_ns = max((r.end_ns for r in with_messages), default=0)

    def _merge_topics(self) -> dict[str, tuple[str, int]]:
        merged: dict[str, tuple[str, int]] = {}
        for reader in self.readers:
            for topic, (msgtype, count) in reader.topics().items():
                if topic in merged and merged[topic][0] != msgtype:
                    raise BagError(f"{self.path}: topic {topic} is {merged[topic][0]} in one "
                                   f"file and {msgtype} in {reader.path.name}")
                merged[topic] = (msgtype, merged.get(topic, ("", 0))[1] + count)
        return merged

    def close(self) -> None:
        """Close every file."""
        for reader in self.readers:
            reader.close()

    def topics(self) -> dict[str, tuple[str, int]]:
        """``{topic: (msgtype, message count over all files)}``."""
        return dict(self._topics)

    def msgtype(self, topic: str) -> str:
        """Message type of a topic (accepts ``zmp`` or ``/zmp``).

        Raises:
            BagError: the bag has no such topic.
        """
        name = normalize_topic(topic)
        if name not in self._topics:
            raise BagError(f"{self.path}: no topic {name}")
        return self._topics[name][0]

    def definition(self, msgtype: str) -> str:
        """Stored schema text of a message type (the first file that has it)."""
        return next((text for r in self.readers if (text := r.definition(msgtype))), "")

    @property
    def duration_ns(self) -> int:
        """``end_ns - start_ns``."""
        return self.end_ns - self.start_ns

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[tuple[str, str, int, bytes]]:
        """``(topic, msgtype, log_time_ns, raw CDR bytes)`` of every file, in log-time order
        (a message stamped before a split can sit in the next file)."""
        wanted = None if topics is None else list(topics)
        streams = [r.messages(wanted, start_ns, end_ns) for r in self.readers
                   if r.message_count]
        yield from heapq.merge(*streams, key=lambda m: m[2])

    def check_types(self, topics: Iterable[str] | None = None) -> None:
        """See :meth:`BagReader.check_types`."""
        names = None if topics is None else [normalize_topic(t) for t in topics]
        for reader in self.readers:
            have = reader.topics()
            reader.check_types(None if names is None else [t for t in names if t in have])

    def decode(self, msgtype: str, data: bytes) -> Any:
        """See :meth:`BagReader.decode`."""
        return self.readers[0].decode(msgtype, data)


def open_bag(path: str | Path, validate: bool = True) -> BagReader | BagFolder:
    """A bag to read: one ``.mcap`` file, or a folder in rosbag2's layout.

    Raises:
        BagError: as :class:`BagReader` or :class:`BagFolder`.
    """
    path = Path(path)
    return BagFolder(path, validate) if path.is_dir() else BagReader(path, validate)
