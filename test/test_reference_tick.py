"""``<stage>/tick``: a tick's five reference parts in one std_msgs/UInt8MultiArray
(hrp2_suspension/wire/reference_tick.py)."""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import MultiArrayDimension, UInt8MultiArray

from hrp2_suspension.core.errors import MessageError
from hrp2_suspension.core.pattern import PatternConfig, PatternGenerator
from hrp2_suspension.core.robot import RobotModel
from hrp2_suspension.run_setup import gait_parameters
from hrp2_suspension.spec import RunSpec
from hrp2_suspension.wire import topics
from hrp2_suspension.wire.cdr import references_cdr, references_from_cdr
from hrp2_suspension.wire.reference_tick import reference_tick_cdr, reference_tick_parts


@pytest.fixture(scope="module")
def parts() -> dict[str, bytes]:
    pattern = PatternGenerator(RobotModel(), gait_parameters(RunSpec(duration=5.0)),
                               PatternConfig())
    return references_cdr(pattern.tick())


def test_a_tool_reads_it_as_a_standard_message(parts) -> None:
    msg = deserialize_message(reference_tick_cdr(parts), UInt8MultiArray)
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [
        (p, len(parts[p]), len(parts[p])) for p in topics.REFERENCE_PARTS]
    assert bytes(msg.data) == b"".join(parts[p] for p in topics.REFERENCE_PARTS)


def test_round_trip_and_the_middleware_padding(parts) -> None:
    data = reference_tick_cdr(parts)
    assert reference_tick_parts(data) == parts
    # rclpy's own serialization of the message (its padding bytes differ) reads the same, and
    # so does a payload the middleware padded to a multiple of 4
    again = serialize_message(deserialize_message(data, UInt8MultiArray))
    assert reference_tick_parts(again) == parts
    assert reference_tick_parts(data + b"\0\0\0") == parts
    assert references_from_cdr(reference_tick_parts(data)).t == pytest.approx(0.005)


def test_a_bad_bundle_is_a_message_error_naming_what(parts) -> None:
    data = reference_tick_cdr(parts)
    with pytest.raises(MessageError, match="truncated"):
        reference_tick_parts(data[:30])
    with pytest.raises(MessageError, match="data of"):
        reference_tick_parts(data[:-5])
    with pytest.raises(MessageError, match="not little-endian CDR"):
        reference_tick_parts(b"\x00\x00" + data[2:])
    msg = deserialize_message(data, UInt8MultiArray)
    msg.layout.dim[1] = MultiArrayDimension(label="zmp", size=msg.layout.dim[1].size,
                                            stride=msg.layout.dim[1].stride)
    with pytest.raises(MessageError, match="dim b'zmp' where 'zmp_reference' belongs"):
        reference_tick_parts(serialize_message(msg))
    msg = deserialize_message(data, UInt8MultiArray)
    msg.layout.dim.pop()
    with pytest.raises(MessageError, match="4 dims, want the 5 reference parts"):
        reference_tick_parts(serialize_message(msg))
