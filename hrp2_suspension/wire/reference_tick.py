"""``<stage>/tick`` (``pattern/tick``, ``suspension/tick``): the five reference parts of one
5 ms tick in one message, for the next stage in another process.

Each part on its own topic was a delivery of its own: five per tick for each reader, the
judge's and the stabilizer's largest cost apart from the bridge (on this 2-core machine a
delivery costs its reader 50-100 us of rclpy and Fast DDS whatever its size). The parts stay on
their standard topics for bags and tools, sent while someone listens there; the nodes read
this bundle, and a reader that gets only the parts (a bag player) assembles them as before
(``nodes.base.ReferenceAssembler``).

Type ``std_msgs/UInt8MultiArray``: ``layout.dim`` names the parts in ``topics.REFERENCE_PARTS``
order, each with its size in bytes (size = stride); ``data`` is their serialized messages (CDR,
each with its own encapsulation header) one after the other. A tool can split it with the
layout alone; :func:`reference_tick_parts` checks every label and size.
"""

from __future__ import annotations

import struct

from ..core.errors import MessageError
from . import topics
from .cdr import _ENCAPSULATION, _U32, _pad, _string

TICK_TOPICS = {topics.PATTERN: topics.PATTERN_TICK, topics.SUSPENSION: topics.SUSPENSION_TICK}
KEPT_PARTS = {"zmp_reference": "zmp", "body": "body", "phase": "phase"}
"""The stop's parts the bridge keeps for the run log: part -> its key there."""
_LABELS = tuple(p.encode() for p in topics.REFERENCE_PARTS)
_U32_AT = struct.Struct("<I").unpack_from


def tick_topic(stage: str) -> str:
    """The bundle's topic of ``stage`` (``topics.PATTERN`` or ``topics.SUSPENSION``)."""
    return TICK_TOPICS[stage]


def reference_tick_cdr(parts: dict[str, bytes]) -> bytes:
    """The bundle of the five parts' bytes (``references_cdr`` of a tick)."""
    blobs = [parts[p] for p in topics.REFERENCE_PARTS]
    buf = bytearray(_ENCAPSULATION)
    buf += _U32(len(blobs))
    for part, blob in zip(topics.REFERENCE_PARTS, blobs, strict=True):
        _string(buf, part)
        _pad(buf, 4)
        buf += struct.pack("<II", len(blob), len(blob))
    _pad(buf, 4)
    buf += _U32(0) + _U32(sum(len(b) for b in blobs))
    for blob in blobs:
        buf += blob
    return bytes(buf)


def reference_tick_parts(data: bytes) -> dict[str, bytes]:
    """The five parts' bytes of a bundle; MessageError naming what is wrong."""
    try:
        if data[:2] != _ENCAPSULATION[:2]:  # its options may count the padding
            raise MessageError("not little-endian CDR")
        (count,) = _U32_AT(data, 4)
        if count != len(_LABELS):
            raise MessageError(f"{count} dims, want the {len(_LABELS)} reference parts")
        at, sizes = 8, []
        for want in _LABELS:
            (n,) = _U32_AT(data, at)
            label = data[at + 4:at + 3 + n]
            if label != want:
                raise MessageError(f"dim {label!r} where {want.decode()!r} belongs")
            at += 4 + n
            at += (-(at - 4)) % 4
            size, stride = struct.unpack_from("<II", data, at)
            if size != stride:
                raise MessageError(f"part {want.decode()}: size {size} != stride {stride}")
            sizes.append(size)
            at += 8
        offset, length = struct.unpack_from("<II", data, at)
        at += 8
        # the middleware may pad the message to a multiple of 4 bytes
        if offset != 0 or length != sum(sizes) or not 0 <= len(data) - at - length < 4:
            raise MessageError(f"data of {len(data) - at} bytes for parts of {sum(sizes)}")
    except struct.error as exc:
        raise MessageError(f"reference tick truncated ({exc})") from exc
    out: dict[str, bytes] = {}
    for part, size in zip(topics.REFERENCE_PARTS, sizes, strict=True):
        out[part] = data[at:at + size]
        at += size
    return out
