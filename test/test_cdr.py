"""The 1 kHz streams packed and unpacked directly (wire.cdr) are the messages of wire.convert."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState

from hrp2_suspension.core.types import FootWrench
from hrp2_suspension.wire import cdr, convert
from hrp2_suspension.wire.convert import MessageError

RNG = np.random.default_rng(7)
STAMPS = (0.0, 0.001, 5.3, 123.456789, 3599.999)


@pytest.mark.parametrize("t", STAMPS)
def test_encoders_give_the_builders_messages(t: float) -> None:
    q, v, e = RNG.normal(size=(3, 12)) * 50.0
    assert deserialize_message(cdr.joint_state_cdr(t, q, v, e), JointState) == \
        convert.joint_state_msg(t, q, v, e)
    assert deserialize_message(cdr.joint_state_cdr(t, q, None, e), JointState) == \
        convert.joint_state_msg(t, q, None, e)
    gyro, accel = RNG.normal(size=(2, 3))
    assert deserialize_message(cdr.imu_cdr(t, gyro, accel), Imu) == convert.imu_msg(t, gyro, accel)
    w = FootWrench(RNG.normal(size=3) * 300.0, RNG.normal(size=3))
    for side in ("right", "left"):
        assert deserialize_message(cdr.wrench_cdr(t, side, w), WrenchStamped) == \
            convert.wrench_msg(t, side, w)


@pytest.mark.parametrize("t", STAMPS)
def test_decoders_read_rclpy_bytes_as_the_message_readers_do(t: float) -> None:
    q, v = RNG.normal(size=(2, 12))
    msg = convert.joint_state_msg(t, q, v, q)
    ns, pos, vel = cdr.joints_from_cdr(serialize_message(msg))  # rclpy's padding bytes
    assert ns == convert.stamp_ns(msg.header.stamp)
    np.testing.assert_array_equal(pos, q)
    np.testing.assert_array_equal(vel, v)
    gyro, accel = RNG.normal(size=(2, 3))
    ns, g, a = cdr.imu_from_cdr(serialize_message(convert.imu_msg(t, gyro, accel)))
    assert ns == convert.to_ns(t)
    np.testing.assert_array_equal(g, gyro)
    np.testing.assert_array_equal(a, accel)
    w = FootWrench(RNG.normal(size=3), RNG.normal(size=3))
    ns, got = cdr.wrench_from_cdr(serialize_message(convert.wrench_msg(t, "left", w)))
    np.testing.assert_array_equal(got.force, w.force)
    np.testing.assert_array_equal(got.torque, w.torque)


def test_decoders_refuse_what_the_message_readers_refuse() -> None:
    q = np.zeros(12)
    q[3] = np.nan  # a NaN joint passes: the servo and the monitor judge it
    assert np.isnan(cdr.joints_from_cdr(cdr.joint_state_cdr(1.0, q, q))[1][3])
    q[3] = 1e9
    with pytest.raises(MessageError, match="implausible"):
        cdr.joints_from_cdr(cdr.joint_state_cdr(1.0, q, np.zeros(12)))
    wrong = convert.joint_state_msg(1.0, np.zeros(12), np.zeros(12))
    wrong.name[0] = "HEAD_Y"
    with pytest.raises(MessageError, match="joint names"):
        cdr.joints_from_cdr(serialize_message(wrong))
    short = JointState(name=list(wrong.name[:5]), position=[0.0] * 5)
    with pytest.raises(MessageError):
        cdr.joints_from_cdr(serialize_message(short))
    with pytest.raises(MessageError, match="implausible"):
        cdr.imu_from_cdr(cdr.imu_cdr(1.0, np.array([1e7, 0.0, 0.0]), np.zeros(3)))
    ns, gyro, _ = cdr.imu_from_cdr(cdr.imu_cdr(1.0, np.array([np.inf, 0.0, 0.0]), np.zeros(3)))
    assert np.isinf(gyro[0])
    with pytest.raises(MessageError):
        cdr.wrench_from_cdr(b"\x00\x01\x00\x00\x01")  # truncated bytes: refused, no crash
