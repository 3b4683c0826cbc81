"""The streams packed and unpacked directly (wire.cdr) are the messages of wire.convert."""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState

from hrp2_suspension.core.gait import Phase
from hrp2_suspension.core.robot import rpy_to_matrix
from hrp2_suspension.core.types import FootWrench, References
from hrp2_suspension.sim.plant import GroundTruth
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
def test_controller_output_encoders_give_the_builders_messages(t: float) -> None:
    ref = _reference(t)
    types = convert.part_types()
    packed = cdr.references_cdr(ref)
    assert set(packed) == set(types)
    for part, msg in convert.references_to_msgs(ref).items():
        assert deserialize_message(packed[part], types[part]) == msg, part
    assert set(cdr.references_cdr(ref, parts={"body", "phase"})) == {"body", "phase"}
    # the fast reader takes the packed parts back to the same reference
    back = cdr.references_from_cdr(packed)
    np.testing.assert_array_equal(back.joints, ref.joints)
    np.testing.assert_allclose(back.body_rpy, ref.body_rpy, atol=1e-12)
    q, e, tau = RNG.normal(size=(3, 12))
    saturated = e > 0.5
    for encoded, built in (
        (cdr.joint_command_cdr(t, q), convert.joint_command_msg(t, q)),
        (cdr.setpoint_cdr(t, q), convert.setpoint_msg(t, q)),
        (cdr.setpoint_cdr(t, None), convert.setpoint_msg(t, None)),
        (cdr.servo_error_cdr(t, e, tau, saturated),
         convert.servo_error_msg(t, e, tau, saturated)),
    ):
        assert deserialize_message(encoded, JointState) == built
    assert deserialize_message(cdr.zmp_cdr(t, q[:2]), PointStamped) == convert.zmp_msg(t, q[:2])


@pytest.mark.parametrize("values", [
    {"state": "walking", "trigger": "", "sflag": "0", "posture.jflag": "0", "t_s": ""},
    {"state": "suspending", "trigger": "impact", "sflag": "1", "impact.jflag": "1",
     "impact.value": repr(123.456), "param.judge.count_max": "3", "text": "é ü"},
])
def test_status_encoder_gives_the_builders_message(values: dict[str, str]) -> None:
    for t in STAMPS:
        msg = deserialize_message(cdr.status_cdr(t, values), DiagnosticArray)
        assert msg == convert.status_msg_of(t, values)
        assert convert.status_values(msg) == values


def test_ground_truth_encoder_gives_the_builders_message() -> None:
    rot = rpy_to_matrix(np.array([0.01, -0.02, 0.3]))
    for qpos in (RNG.normal(size=37), None):
        truth = GroundTruth(t=4.215, waist_pos=RNG.normal(size=3), waist_rot=rot,
                            com=RNG.normal(size=3),
                            soles={s: (RNG.normal(size=3), rot) for s in ("right", "left")},
                            contacts={"left"}, other_contact=False, disturbance_contact=True,
                            qpos=qpos)
        assert deserialize_message(cdr.ground_truth_cdr(truth), JointState) == \
            convert.ground_truth_msg(truth)


def _reference(t: float) -> References:
    v = RNG.normal(size=(8, 3)) * 0.1
    return References(
        t=t, joints=RNG.normal(size=12), body_pos=v[0], body_vel=v[1], body_acc=v[2],
        body_rpy=np.array([0.01, -0.02, 0.03]),
        soles={"right": v[3], "left": v[4]},
        sole_rpy={"right": np.zeros(3), "left": np.array([0.0, 0.05, -0.1])},
        zmp=v[5][:2], com=v[6], com_vel=v[7], phase=Phase.LEFT, support="left",
        step_index=3)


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


def test_the_sensor_bundle_reads_back_as_written_by_us_or_by_rclpy() -> None:
    """``sensors/tick``: the bytes the bridge packs and rclpy's serialization of the same
    message read back to the same steps (stamps, missing samples, NaN and Inf as they were);
    bytes of another layout, stamps out of order and unknown presence flags are refused."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from hrp2_suspension.wire.bundle import (
        FIELDS,
        StepSamples,
        bundle_cdr,
        bundle_from_cdr,
        bundle_msg,
        bundle_row,
    )

    rng = np.random.default_rng(2)
    steps = []
    for k in range(5):
        pos, vel = rng.normal(size=12), rng.normal(size=12)
        vel[1] = np.nan if k == 1 else vel[1]
        gyro = rng.normal(size=3)
        gyro[0] = np.inf if k == 2 else gyro[0]
        steps.append(StepSamples(
            1_005_000_000 + k * 1_000_000, None if k == 3 else (gyro, rng.normal(size=3)),
            {"right": FootWrench(rng.normal(size=3), rng.normal(size=3)),
             "left": None if k == 4 else FootWrench(rng.normal(size=3), rng.normal(size=3))},
            (pos, vel)))
    rows = [bundle_row(s) for s in steps]
    ours = bundle_cdr(rows)
    theirs = serialize_message(bundle_msg(rows))
    assert deserialize_message(ours, Float64MultiArray).data.tolist() == pytest.approx(
        np.vstack(rows).ravel().tolist(), nan_ok=True)
    for data in (ours, theirs):
        back = list(bundle_from_cdr(data))
        assert [b.stamp_ns for b in back] == [s.stamp_ns for s in steps]
        for b, s in zip(back, steps, strict=True):
            assert (b.imu is None) == (s.imu is None)
            if s.imu is not None:
                np.testing.assert_array_equal(b.imu[0], s.imu[0])
                np.testing.assert_array_equal(b.imu[1], s.imu[1])
            for side in ("right", "left"):
                assert (b.wrenches[side] is None) == (s.wrenches[side] is None)
                if s.wrenches[side] is not None:
                    np.testing.assert_array_equal(b.wrenches[side].force, s.wrenches[side].force)
                    np.testing.assert_array_equal(b.wrenches[side].torque,
                                                  s.wrenches[side].torque)
            np.testing.assert_array_equal(b.joints[0], s.joints[0])
            np.testing.assert_array_equal(b.joints[1], s.joints[1])
    assert list(bundle_from_cdr(bundle_cdr([]))) == []

    def msg(table: np.ndarray, labels: tuple[str, str] = ("step", "field")) -> bytes:
        m = Float64MultiArray()
        m.layout.dim = [MultiArrayDimension(label=labels[0], size=table.shape[0]),
                        MultiArrayDimension(label=labels[1], size=table.shape[1])]
        m.data = table.ravel()
        return serialize_message(m)

    table = np.vstack(rows)
    backwards = table[::-1].copy()
    flags = table.copy()
    flags[0, 1] = 0.5
    for bad in (msg(table, ("a", "b")), msg(table[:, :-1]), msg(backwards), msg(flags),
                b"\x00\x01\x00\x00\x01", serialize_message(Imu())):
        with pytest.raises(MessageError):
            list(bundle_from_cdr(bad))
    assert FIELDS == 47


def test_a_steps_messages_come_in_the_bridges_order_and_encode_its_samples() -> None:
    """wire.bundle.step_messages, which the bridge sends a step by and a bundle's reader
    hands on by: the IMU, the wrenches, the joint states last; a stream that sent nothing
    left out; each encoder gives the bytes of its sample's message."""
    from hrp2_suspension.wire import topics
    from hrp2_suspension.wire.bundle import StepSamples, step_messages

    gyro, accel = RNG.normal(size=(2, 3))
    right = FootWrench(RNG.normal(size=3), RNG.normal(size=3))
    left = FootWrench(RNG.normal(size=3), RNG.normal(size=3))
    pos, vel, effort = RNG.normal(size=(3, 12))
    t = 5.3
    step = StepSamples(5_300_000_000, (gyro, accel), {"right": right, "left": left}, (pos, vel))
    out = step_messages(step, effort)
    assert [topic for topic, _, _ in out] == [topics.IMU, topics.WRENCH["right"],
                                               topics.WRENCH["left"], topics.JOINT_STATES]
    assert out[1][1] is right and out[2][1] is left and out[3][1][0] is pos
    encoded = [encode() for _, _, encode in out]
    assert encoded == [cdr.imu_cdr(t, gyro, accel), cdr.wrench_cdr(t, "right", right),
                       cdr.wrench_cdr(t, "left", left), cdr.joint_state_cdr(t, pos, vel, effort)]
    dropped = StepSamples(step.stamp_ns, None, {"right": right, "left": None}, (pos, vel))
    assert [topic for topic, _, _ in step_messages(dropped)] == [topics.WRENCH["right"],
                                                                  topics.JOINT_STATES]
    assert step_messages(dropped)[-1][2]() == cdr.joint_state_cdr(t, pos, vel)
