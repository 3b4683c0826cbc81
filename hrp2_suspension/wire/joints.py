"""The joint order of a run's JointState messages: the robot file's leg joints, right leg then
left leg, hip to ankle. Every encoder of :mod:`.convert` and :mod:`.cdr` writes these names and
every decoder refuses a message of other names (MessageError), so two processes of different
robots cannot mix their joint vectors unnoticed.

A :class:`JointOrder` also holds the CDR pieces the fast encoders and decoders of :mod:`.cdr`
use (the names' sequence, packed once). :func:`joint_order` gives one per robot, cached.
"""

from __future__ import annotations

import functools
import struct
from dataclasses import dataclass
from pathlib import Path

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little-endian, as rclpy serializes


def _padded(buf: bytearray, align: int) -> None:
    buf += b"\0" * ((-(len(buf) - 4)) % align)


@dataclass(frozen=True)
class JointOrder:
    """The names of a joint vector, in order, and their CDR encoding.

    Attributes:
        names: The joints, right leg then left leg, hip to ankle.
        names_block: The JointState ``name`` sequence (count, then each string) as CDR bytes,
            starting 4-aligned after the encapsulation header.
        name_parts: The block's pieces without their padding, at their offsets (other writers
            may leave any bytes in the padding).
        doubles: The packer of one vector of ``len(names)`` float64.
    """

    names: tuple[str, ...]
    names_block: bytes
    name_parts: tuple[tuple[int, bytes], ...]
    doubles: struct.Struct

    @classmethod
    def of(cls, names: tuple[str, ...] | list[str]) -> JointOrder:
        return _order_of_names(tuple(names))

    @property
    def count(self) -> int:
        return len(self.names)


@functools.cache
def _order_of_names(names: tuple[str, ...]) -> JointOrder:
    buf = bytearray(_ENCAPSULATION)
    buf += struct.pack("<I", len(names))
    parts = [(0, bytes(buf[4:]))]
    for name in names:
        _padded(buf, 4)
        start = len(buf)
        raw = name.encode()
        buf += struct.pack("<I", len(raw) + 1) + raw + b"\0"
        parts.append((start - 4, bytes(buf[start:])))
    return JointOrder(names, bytes(buf[4:]), tuple(parts), struct.Struct(f"<{len(names)}d"))


@functools.cache
def _order_of_robot(robot: str) -> JointOrder:
    from ..robots.description import load_description

    return JointOrder.of(load_description(robot).joint_names)


def order_or_default(joints: JointOrder | None) -> JointOrder:
    """``joints``, or the default robot's order when None (what every encoder and decoder of
    :mod:`.convert` and :mod:`.cdr` takes)."""
    return joints if joints is not None else joint_order()


def joint_order(robot: str | Path | None = None) -> JointOrder:
    """The joint order of a robot (a shipped robot's name or a robot file's path; default:
    the default robot, hrp2c)."""
    from ..core.robot import DEFAULT_ROBOT

    return _order_of_robot(str(robot or DEFAULT_ROBOT))
