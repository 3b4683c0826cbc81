"""The 1 kHz streams and the 200 Hz controller outputs in their wire form (CDR, little-endian,
as rmw_fastrtps writes them), for the nodes' publishers and the 5 ms nodes' subscriptions:
packing or unpacking a sample with ``struct`` costs a few microseconds, building or parsing the
Python message 20-35 (measured), 1000 times a second per stream and reader; a reference's five
messages, the judge's status and the ground truth cost 45-200 us per tick as messages.

Each encoder gives the bytes of what the builder of the same name in :mod:`.convert` builds
(``joint_state_msg``, ``imu_msg``, ``wrench_msg``, ``references_to_msgs``, ``status_msg_of``,
``ground_truth_msg``, ...; the tests compare them, decoded), from the same numbers: the
builders and the encoders share the functions that compute them (``pose_of``,
``status_level_message``, ``ground_truth_values``). Each decoder takes
the fast way only for a message as our bridge writes it and otherwise falls back to rclpy's
deserializer and the checks of :mod:`.convert`, so it returns the same values and refuses
the same messages with the same :class:`MessageError`.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Collection, Sequence

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState

from ..core.errors import MessageError
from ..core.robot import SIDES
from ..core.types import FootWrench, References
from .convert import (
    IMPLAUSIBLE,
    STATUS_HARDWARE_ID,
    STATUS_NAME,
    ground_truth_names,
    ground_truth_values,
    imu_from_msg,
    joints_from_msg,
    part_types,
    pose_of,
    references_from_msgs,
    references_from_values,
    stamp_ns,
    status_level_message,
    to_ns,
    wrench_from_msg,
)
from .joints import JointOrder
from .joints import order_or_default as _order
from .topics import REFERENCE_PARTS

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little-endian
_U32 = struct.Struct("<I").pack
_PADS = (b"", b"\0", b"\0\0", b"\0\0\0")
_POSE = struct.Struct("<7d")  # a Pose: position, orientation (x y z w)


def _pad(buf: bytearray, align: int) -> None:
    """Pad ``buf`` (encapsulation header included) so the next field is ``align``-aligned
    relative to the payload, as CDR wants."""
    buf += b"\0" * ((-(len(buf) - 4)) % align)


def _header(t: float, frame: bytes) -> bytearray:
    sec, nanosec = divmod(to_ns(t), 1_000_000_000)
    buf = bytearray(_ENCAPSULATION)
    buf += struct.pack("<iII", sec, nanosec, len(frame) + 1) + frame + b"\0"
    return buf


def _string(buf: bytearray, text: str) -> None:
    """A CDR string (4-aligned length with its NUL, UTF-8 bytes, NUL)."""
    raw = text.encode()
    _pad(buf, 4)
    buf += _U32(len(raw) + 1) + raw + b"\0"


def _doubles(buf: bytearray, values: object | None, order: JointOrder) -> None:
    _pad(buf, 4)
    if values is None:
        buf += _U32(0)
        return
    buf += _U32(order.count)
    _pad(buf, 8)
    buf += order.doubles.pack(*values.tolist() if hasattr(values, "tolist") else values)


def _joint_state(t: float, frame: bytes, order: JointOrder, position: object | None,
                 velocity: object | None = None, effort: object | None = None) -> bytes:
    buf = _header(t, frame)
    _pad(buf, 4)
    buf += order.names_block
    _doubles(buf, position, order)
    _doubles(buf, velocity, order)
    _doubles(buf, effort, order)
    return bytes(buf)


def joint_state_cdr(t: float, position: np.ndarray | None, velocity: np.ndarray | None = None,
                    effort: np.ndarray | None = None, *,
                    joints: JointOrder | None = None) -> bytes:
    """The bytes of :func:`.convert.joint_state_msg` (the robot's 12 joints)."""
    return _joint_state(t, b"base", _order(joints), position, velocity, effort)


_IMU_TAIL = struct.Struct("<4d9d3d9d3d9d")
_ZEROS9 = (0.0,) * 9


def imu_cdr(t: float, gyro: np.ndarray, accel: np.ndarray) -> bytes:
    """The bytes of :func:`.convert.imu_msg` (orientation covariance[0] = -1: none)."""
    buf = _header(t, b"imu")
    _pad(buf, 8)
    buf += _IMU_TAIL.pack(0.0, 0.0, 0.0, 1.0, -1.0, *_ZEROS9[1:], *gyro.tolist(), *_ZEROS9,
                          *accel.tolist(), *_ZEROS9)
    return bytes(buf)


_WRENCH_TAIL = struct.Struct("<6d")
_FOOT_FRAME = {"right": b"r_ft", "left": b"l_ft"}


def wrench_cdr(t: float, side: str, w: FootWrench) -> bytes:
    """The bytes of :func:`.convert.wrench_msg`."""
    buf = _header(t, _FOOT_FRAME[side])
    _pad(buf, 8)
    buf += _WRENCH_TAIL.pack(*w.force.tolist(), *w.torque.tolist())
    return bytes(buf)


_CLOCK = struct.Struct("<iI")


def clock_cdr(t: float) -> bytes:
    """The bytes of a ``rosgraph_msgs/Clock`` at ``t`` s."""
    ns = to_ns(t)
    return _ENCAPSULATION + _CLOCK.pack(*divmod(ns, 1_000_000_000))


def effort_cdr(t: float, torque: np.ndarray, *, joints: JointOrder | None = None) -> bytes:
    """The bytes of :func:`.convert.effort_msg`."""
    return joint_state_cdr(t, np.zeros(len(torque)), None, torque, joints=joints)


_UNIT_QUATERNION = (0.0, 0.0, 0.0, 1.0)  # a Pose's default orientation


def _pose_array(t: float, frame: bytes, poses: list[tuple[float, ...]]) -> bytes:
    buf = _header(t, frame)
    _pad(buf, 4)
    buf += _U32(len(poses))
    _pad(buf, 8)
    for pose in poses:
        buf += _POSE.pack(*pose)
    return bytes(buf)


def references_cdr(ref: References, frame: str = "world",
                   parts: Collection[str] | None = None, *,
                   joints: JointOrder | None = None) -> dict[str, bytes]:
    """The bytes of :func:`.convert.references_to_msgs` (the same parts, the same numbers):
    what a generator publishes every tick, five messages, packed directly."""
    f = frame.encode()
    t = ref.t
    order = _order(joints)
    build = {
        "joint_reference": lambda: _joint_state(t, f, order, ref.joints),
        "zmp_reference": lambda: _point_stamped(t, f, float(ref.zmp[0]), float(ref.zmp[1])),
        "body": lambda: _pose_array(t, f, [pose_of(ref.body_pos, ref.body_rpy)] + [
            (float(v[0]), float(v[1]), float(v[2]), *_UNIT_QUATERNION)
            for v in (ref.body_vel, ref.body_acc, ref.com, ref.com_vel)]),
        "feet": lambda: _pose_array(t, f, [pose_of(ref.soles[s], ref.sole_rpy[s])
                                           for s in SIDES]),
        "phase": lambda: bytes(_header(t, ref.phase.value.encode())),
    }
    return {part: make() for part, make in build.items() if parts is None or part in parts}


_POINT = struct.Struct("<3d")


def _point_stamped(t: float, frame: bytes, x: float, y: float) -> bytes:
    buf = _header(t, frame)
    _pad(buf, 8)
    buf += _POINT.pack(x, y, 0.0)
    return bytes(buf)


def zmp_cdr(t: float, zmp: np.ndarray) -> bytes:
    """The bytes of :func:`.convert.zmp_msg`."""
    return _point_stamped(t, b"world", float(zmp[0]), float(zmp[1]))


def joint_command_cdr(t: float, q_cmd: np.ndarray, *, joints: JointOrder | None = None
                      ) -> bytes:
    """The bytes of :func:`.convert.joint_command_msg`."""
    return joint_state_cdr(t, q_cmd, joints=joints)


def setpoint_cdr(t: float, q_cmd: np.ndarray | None, *, joints: JointOrder | None = None
                 ) -> bytes:
    """The bytes of :func:`.convert.setpoint_msg` (None: a hold, no positions)."""
    return joint_state_cdr(t, q_cmd, joints=joints)


def servo_error_cdr(t: float, error: np.ndarray, torque: np.ndarray,
                    saturated: np.ndarray, *, joints: JointOrder | None = None) -> bytes:
    """The bytes of :func:`.convert.servo_error_msg`."""
    return joint_state_cdr(t, error, np.where(saturated, 1.0, 0.0), torque, joints=joints)


_KEY_PIECES: dict[tuple[str, int], bytes] = {}  # (status key, padding before it) -> its bytes


def status_cdr(t: float, values: dict[str, str]) -> bytes:
    """The bytes of :func:`.convert.status_msg_of`: the judge's status, every tick, ~40
    key/value strings that cost more as a message than the judge's own tick. The keys are the
    same every tick: each is packed once per padding before it."""
    level, message = status_level_message(values)
    buf = _header(t, b"")
    _pad(buf, 4)
    buf += _U32(1)  # one DiagnosticStatus
    buf += level
    _string(buf, STATUS_NAME)
    _string(buf, message)
    _string(buf, STATUS_HARDWARE_ID)
    _pad(buf, 4)
    buf += _U32(len(values))
    pieces = [bytes(buf)]
    off = len(buf) - 4  # alignment counts from the payload, after the encapsulation
    for key, value in values.items():
        pad = -off & 3
        piece = _KEY_PIECES.get((key, pad))
        if piece is None:
            raw = key.encode()
            piece = _KEY_PIECES[(key, pad)] = _PADS[pad] + _U32(len(raw) + 1) + raw + b"\0"
        pieces.append(piece)
        off += len(piece)
        raw = value.encode()
        pad = -off & 3
        pieces.append(_PADS[pad] + _U32(len(raw) + 1) + raw + b"\0")
        off += pad + 5 + len(raw)
    return b"".join(pieces)


_TRUTH_NAMES: dict[int, bytes] = {}  # nq -> the names sequence (4-aligned start)


def ground_truth_cdr(truth: object) -> bytes:
    """The bytes of :func:`.convert.ground_truth_msg`."""
    values = ground_truth_values(truth)
    nq = 0 if truth.qpos is None else len(truth.qpos)
    names = _TRUTH_NAMES.get(nq)
    if names is None:
        block = bytearray(_ENCAPSULATION)
        labels = ground_truth_names(nq)
        block += _U32(len(labels))
        for label in labels:
            _string(block, label)
        names = _TRUTH_NAMES[nq] = bytes(block[4:])
    buf = _header(truth.t, b"world")
    _pad(buf, 4)
    buf += names
    _pad(buf, 4)
    buf += _U32(len(values))
    _pad(buf, 8)
    buf += struct.pack(f"<{len(values)}d", *values)
    buf += struct.pack("<II", 0, 0)  # no velocity, no effort
    return bytes(buf)


# ---------------------------------------------------------------------------------- decoding
def leading_stamp_ns(data: bytes) -> int | None:
    """The stamp (ns) that opens a stamped message's CDR bytes, or None if it cannot be read."""
    if len(data) < 12:
        return None
    order = 'little' if data[1] & 1 else 'big'  # CDR_LE = 0x0001, CDR_BE = 0x0000
    return valid_stamp_ns(int.from_bytes(data[4:8], order, signed=True),
                          int.from_bytes(data[8:12], order))


def marker_array_stamp_ns(data: bytes) -> int | None:
    """The stamp (ns) of the first marker of a MarkerArray's CDR bytes (the array has no header
    of its own; ours stamp every marker with the array's instant), None for an empty or short
    one."""
    if len(data) < 16:
        return None
    order = 'little' if data[1] & 1 else 'big'
    if int.from_bytes(data[4:8], order) == 0:
        return None
    return valid_stamp_ns(int.from_bytes(data[8:12], order, signed=True),
                          int.from_bytes(data[12:16], order))


def valid_stamp_ns(sec: int, nanosec: int) -> int | None:
    """A stamp's ns, or None for one no clock of this graph writes (before 0, or nanosec out
    of range)."""
    if sec < 0 or nanosec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nanosec


def float64_array_cdr(dims: Sequence[tuple[str, int, int]], values: np.ndarray) -> bytes:
    """The bytes of a ``std_msgs/Float64MultiArray`` with layout ``dims`` ((label, size,
    stride) each; data offset 0) and ``values`` (float64, in order). rclpy builds and
    serializes a Python message of a few hundred floats in about 0.3 ms (py-spy, in the
    bridge); this packs them in a few microseconds."""
    buf = bytearray(_ENCAPSULATION)
    buf += _U32(len(dims))
    for label, size, stride in dims:
        _string(buf, label)
        _pad(buf, 4)
        buf += struct.pack("<II", size, stride)
    _pad(buf, 4)
    flat = np.ascontiguousarray(values, dtype="<f8").ravel()
    buf += _U32(0) + _U32(flat.size)
    _pad(buf, 8)
    buf += flat.tobytes()
    return bytes(buf)


def as_cdr(data: bytes | object) -> bytes:
    """``data`` as CDR bytes: a raw subscription's own, or a message serialized."""
    return data if isinstance(data, bytes) else serialize_message(data)


def _after_header(data: bytes) -> tuple[int, int]:
    """(stamp ns, offset after the frame id) of a little-endian stamped message."""
    sec, nanosec, length = struct.unpack_from("<iII", data, 4)
    return sec * 1_000_000_000 + nanosec, 16 + length


def _aligned(offset: int, align: int) -> int:
    return offset + (-(offset - 4)) % align


def sane_values(values: Sequence[float]) -> bool:
    """No finite value beyond IMPLAUSIBLE (one sum is finite when every value is; else the
    slow path sorts NaN from Inf from implausible)."""
    return math.isfinite(sum(values)) and max(map(abs, values)) <= IMPLAUSIBLE


def message_from_cdr(data: bytes, cls: type) -> object:
    """The ``cls`` message in ``data``; MessageError for bytes that are no such message."""
    try:
        return deserialize_message(data, cls)
    except Exception as exc:  # bytes that are no such message: refused, never a crash
        raise MessageError(f"{cls.__name__}: cannot be read ({exc})") from exc


def _stamp_ns(msg: object) -> int:
    return stamp_ns(msg.header.stamp)


def joints_from_cdr(data: bytes, *, joints: JointOrder | None = None
                    ) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, position, velocity) of serialized ``joint_states``, as
    ``convert.joints_from_msg(allow_nan=True)`` gives them (MessageError as it raises)."""
    order = _order(joints)
    n = order.count
    try:
        if data[:2] == _ENCAPSULATION[:2]:
            ns, off = _after_header(data)
            off = _aligned(off, 4)
            if all(data[off + rel:off + rel + len(part)] == part
                   for rel, part in order.name_parts):
                off += len(order.names_block)
                off = _aligned(off, 4)
                n_pos, = struct.unpack_from("<I", data, off)
                off = _aligned(off + 4, 8)
                pos = order.doubles.unpack_from(data, off)
                off = _aligned(off + 8 * n, 4)
                n_vel, = struct.unpack_from("<I", data, off)
                vel = (order.doubles.unpack_from(data, _aligned(off + 4, 8)) if n_vel == n
                       else None)
                if n_pos == n and vel is not None and sane_values(pos) and sane_values(vel):
                    return ns, np.array(pos), np.array(vel)
    except struct.error:
        pass  # truncated: the slow path says what is wrong
    msg = message_from_cdr(data, JointState)
    _, pos, vel = joints_from_msg(msg, allow_nan=True, joints=order)
    return _stamp_ns(msg), pos, vel


_POINT_XY = struct.Struct("<2d")


def _poses(data: bytes, off: int) -> list[tuple[float, ...]]:
    """The poses of a PoseArray whose sequence starts at ``off`` (after its header)."""
    off = _aligned(off, 4)
    count, = struct.unpack_from("<I", data, off)
    if count > 16:
        raise struct.error("more poses than a reference has")
    off = _aligned(off + 4, 8)
    return [_POSE.unpack_from(data, off + 56 * i) for i in range(count)]


def references_from_cdr(parts: dict[str, bytes], *, joints: JointOrder | None = None
                        ) -> References:
    """A reference from the serialized messages of its five parts, as
    ``convert.references_from_msgs`` makes it from the messages (the same values, the same
    MessageError): unpacked in place when they are laid out as our nodes write them, else
    through rclpy's deserializer. Five of them every tick, and as messages they were the
    largest cost of a process that takes another's references."""
    order = _order(joints)
    try:
        joints, zmp, body, feet, phase = (parts[p] for p in REFERENCE_PARTS)
    except KeyError:
        joints = None  # the slow path names the missing part
    try:
        if joints is not None and all(p[:2] == _ENCAPSULATION[:2]
                                      for p in (joints, zmp, body, feet, phase)):
            ns, off = _after_header(joints)
            off = _aligned(off, 4)
            if all(joints[off + rel:off + rel + len(part)] == part
                   for rel, part in order.name_parts):
                off = _aligned(off + len(order.names_block), 4)
                n_pos, = struct.unpack_from("<I", joints, off)
                q = order.doubles.unpack_from(joints, _aligned(off + 4, 8))
                _, z_off = _after_header(zmp)
                length, = struct.unpack_from("<I", phase, 12)
                if n_pos == order.count and sane_values(q) and length >= 1:
                    return references_from_values(
                        ns, np.array(q), _POINT_XY.unpack_from(zmp, _aligned(z_off, 8)),
                        _poses(body, _after_header(body)[1]),
                        _poses(feet, _after_header(feet)[1]),
                        phase[16:16 + length - 1].decode())
    except (struct.error, UnicodeDecodeError):
        pass  # truncated or garbled: the slow path says what is wrong
    classes = part_types()
    msgs = {part: message_from_cdr(data, classes[part]) for part, data in parts.items()
            if part in classes}
    return references_from_msgs(msgs, joints=order)


def imu_from_cdr(data: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, gyro, accel) of serialized ``imu/data_raw``, as ``convert.imu_from_msg``."""
    try:
        if data[:2] == _ENCAPSULATION[:2]:
            ns, off = _after_header(data)
            v = _IMU_TAIL.unpack_from(data, _aligned(off, 8))
            gyro, accel = v[13:16], v[25:28]
            if sane_values(gyro + accel):
                return ns, np.array(gyro), np.array(accel)
    except struct.error:
        pass
    msg = message_from_cdr(data, Imu)
    _, gyro, accel = imu_from_msg(msg)
    return _stamp_ns(msg), gyro, accel


def wrench_from_cdr(data: bytes) -> tuple[int, FootWrench]:
    """(stamp ns, wrench) of a serialized foot wrench, as ``convert.wrench_from_msg``."""
    try:
        if data[:2] == _ENCAPSULATION[:2]:
            ns, off = _after_header(data)
            v = _WRENCH_TAIL.unpack_from(data, _aligned(off, 8))
            if sane_values(v):
                return ns, FootWrench(np.array(v[:3]), np.array(v[3:]))
    except struct.error:
        pass
    msg = message_from_cdr(data, WrenchStamped)
    _, w = wrench_from_msg(msg)
    return _stamp_ns(msg), w
