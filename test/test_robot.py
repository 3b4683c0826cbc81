"""Robot model: MuJoCo and Pinocchio agree, the analytic leg IK inverts the FK, model facts."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hrp2_suspension.core.robot import (
    N_JOINTS,
    SIDES,
    KinematicsError,
    RobotModel,
    model_path,
    quaternion_xyzw,
    rpy_to_matrix,
)
from hrp2_suspension.wire.joints import joint_order

JOINT_NAMES = joint_order().names  # the default robot's (hrp2c's file)

HALF_SITTING_LEG = np.deg2rad([0.0, 0.0, -26.0, 50.0, -24.0, 0.0])  # HRP-2's (jrl-walkgen), rad

# joints well inside the MJCF ranges (hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll)
SAFE_LOW = np.array([-0.5, -0.4, -1.5, 0.0, -1.0, -0.4])
SAFE_HIGH = np.array([0.5, 0.4, 0.5, 2.0, 0.6, 0.4])


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def mj() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    return model, mujoco.MjData(model)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    quat = rng.standard_normal(4)
    quat /= np.linalg.norm(quat)
    return pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).toRotationMatrix()


def _set_mujoco(mj, body_pos, body_rot, joints) -> None:
    model, data = mj
    quat = pin.Quaternion(body_rot)
    data.qpos[:3] = body_pos
    data.qpos[3:7] = [quat.w, quat.x, quat.y, quat.z]  # MuJoCo: w x y z
    for name, angle in zip(JOINT_NAMES, joints, strict=True):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = angle
    mujoco.mj_forward(model, data)


def test_mujoco_and_pinocchio_agree(robot: RobotModel, mj) -> None:
    model, data = mj
    rng = np.random.default_rng(1234)
    worst = {"pos": 0.0, "rot": 0.0, "com": 0.0}
    for _ in range(200):
        body_pos = rng.uniform([-1.0, -1.0, 0.3], [1.0, 1.0, 1.2])
        body_rot = _random_rotation(rng)
        joints = np.concatenate(
            [rng.uniform(SAFE_LOW, SAFE_HIGH), rng.uniform(SAFE_LOW, SAFE_HIGH)]
        )
        q = robot.configuration(body_pos, body_rot, joints)
        # Pinocchio stores the quaternion x y z w
        np.testing.assert_allclose(q[3:7], pin.Quaternion(body_rot).coeffs(), atol=1e-12)
        robot.forward(q)
        _set_mujoco(mj, body_pos, body_rot, joints)
        for side in SIDES:
            site = model.site(f"{side[0]}_sole_site").id
            pos, rot = robot.sole_pose(side)
            worst["pos"] = max(worst["pos"], float(np.max(np.abs(pos - data.site_xpos[site]))))
            rot_mj = data.site_xmat[site].reshape(3, 3)
            worst["rot"] = max(worst["rot"], float(np.max(np.abs(rot - rot_mj))))
        com = robot.com(q)
        worst["com"] = max(worst["com"], float(np.max(np.abs(com - data.subtree_com[1]))))
    assert worst["pos"] < 1e-6, worst
    assert worst["rot"] < 1e-6, worst
    assert worst["com"] < 1e-6, worst


def test_configuration_layout(robot: RobotModel) -> None:
    rot = rpy_to_matrix(np.array([0.1, -0.2, 0.3]))
    joints = np.arange(N_JOINTS) * 0.01
    q = robot.configuration(np.array([1.0, 2.0, 3.0]), rot, joints)
    assert q.shape == (robot.model.nq,)
    np.testing.assert_array_equal(q[:3], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix(), rot,
                               atol=1e-12)
    np.testing.assert_array_equal(q[7:], joints)
    with pytest.raises(KinematicsError):
        robot.forward(np.full(robot.model.nq, np.nan))


def _random_reachable(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A body pose and joints with the knee bent in [0.2, 1.5] rad (unique IK branch)."""
    legs = []
    for _ in SIDES:
        leg = rng.uniform([-0.5, -0.35, -1.2, 0.2, -0.8, -0.35], [0.5, 0.35, 0.4, 1.5, 0.5, 0.35])
        legs.append(leg)
    body_pos = rng.uniform([-0.5, -0.5, 0.5], [0.5, 0.5, 0.9])
    body_rot = rpy_to_matrix(rng.uniform(-0.3, 0.3, 3))
    return body_pos, body_rot, np.concatenate(legs)


def test_leg_ik_round_trip(robot: RobotModel) -> None:
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(300):
        body_pos, body_rot, joints = _random_reachable(rng)
        robot.forward(robot.configuration(body_pos, body_rot, joints))
        soles = {s: robot.sole_pose(s) for s in SIDES}
        solved = robot.legs_ik(body_pos, body_rot, soles)
        worst = max(worst, float(np.max(np.abs(solved - joints))))
    assert worst < 1e-9


def test_leg_ik_places_the_soles(robot: RobotModel) -> None:
    """The IK's output reproduces the targets through FK (independent of the joint branch)."""
    rng = np.random.default_rng(8)
    for _ in range(50):
        body_pos, body_rot, joints = _random_reachable(rng)
        robot.forward(robot.configuration(body_pos, body_rot, joints))
        soles = {s: robot.sole_pose(s) for s in SIDES}
        solved = robot.legs_ik(body_pos, body_rot, soles)
        robot.forward(robot.configuration(body_pos, body_rot, solved))
        for s in SIDES:
            pos, rot = robot.sole_pose(s)
            np.testing.assert_allclose(pos, soles[s][0], atol=1e-9)
            np.testing.assert_allclose(rot, soles[s][1], atol=1e-9)


def test_unreachable_target(robot: RobotModel) -> None:
    body_pos = np.array([0.0, 0.0, 0.75])
    far = np.array([0.0, -0.06, -0.2])  # ~0.85 m below the hip: beyond thigh + shank (0.6 m)
    soles = {
        "right": (far, np.eye(3)),
        "left": (np.array([0.0, 0.06, 0.0]), np.eye(3)),
    }
    with pytest.raises(KinematicsError):
        robot.legs_ik(body_pos, np.eye(3), soles, strict=True)
    with pytest.raises(KinematicsError):
        robot.leg_ik("right", body_pos, np.eye(3), far, np.eye(3))
    angles = robot.legs_ik(body_pos, np.eye(3), soles, strict=False)
    assert angles.shape == (N_JOINTS,)
    assert np.all(np.isfinite(angles))
    assert abs(angles[3]) < 1e-6  # knee clamped straight
    with pytest.raises(KinematicsError):
        robot.leg_ik("right", body_pos, np.eye(3), np.array([np.nan, 0.0, 0.0]), np.eye(3))


def test_model_facts(robot: RobotModel, mj) -> None:
    model, data = mj
    assert robot.mass == pytest.approx(58.0, abs=0.5)
    assert float(np.sum(model.body_mass)) == pytest.approx(58.0, abs=0.5)
    names = tuple(model.joint(i).name for i in range(1, model.njnt))
    assert names == JOINT_NAMES
    assert tuple(robot.model.names[i] for i in range(2, robot.model.njoints)) == JOINT_NAMES
    assert model.opt.timestep == pytest.approx(0.001)
    for side in SIDES:
        size = model.geom_size[model.geom(f"{side[0]}_sole").id]
        np.testing.assert_allclose(size[:2], [0.12, 0.07])
    assert robot.geometry.sole_half_length == pytest.approx(0.12)
    assert robot.geometry.sole_half_width == pytest.approx(0.07)

    # half sitting, soles on the floor
    joints = np.concatenate([HALF_SITTING_LEG, HALF_SITTING_LEG])
    robot.forward(robot.configuration(np.zeros(3), np.eye(3), joints))
    height = -robot.sole_pose("right")[0][2]
    body = np.array([0.0, 0.0, height])
    q = robot.configuration(body, np.eye(3), joints)
    robot.forward(q)
    for side in SIDES:
        assert robot.sole_pose(side)[0][2] == pytest.approx(0.0, abs=1e-9)
    com = robot.com(q)
    assert 0.78 <= com[2] <= 0.83
    _set_mujoco(mj, body, np.eye(3), joints)
    head = model.geom("head_geom").id
    head_top = data.geom_xpos[head][2] + model.geom_size[head][0]
    assert 1.50 <= head_top <= 1.58
    assert data.subtree_com[1][2] == pytest.approx(com[2], abs=1e-6)


def test_stance_and_body_for_com(robot: RobotModel) -> None:
    stance = robot.stance(0.70)
    for side in SIDES:
        assert stance[side][2] == pytest.approx(0.0, abs=1e-9)
        assert stance[side][1] == pytest.approx(robot.geometry.hip(side)[1], abs=1e-9)
    soles = {s: (stance[s], np.eye(3)) for s in SIDES}
    target = np.array([0.03, -0.02, 0.0])
    body, joints = robot.body_for_com(target, stance["body"], np.eye(3), soles, iterations=10)
    com = robot.com(robot.configuration(body, np.eye(3), joints))
    np.testing.assert_allclose(com[:2], target[:2], atol=1e-6)
    assert body[2] == pytest.approx(0.70)


def test_the_quaternion_of_a_rotation_is_pinocchios_bit_for_bit() -> None:
    """``quaternion_xyzw`` replaces ``pinocchio.Quaternion(matrix)`` (which leaks 80 bytes a
    call): the same numbers, raw and normalized, over rotations of every size and branch."""
    rng = np.random.default_rng(5)
    rotations = [np.eye(3), rpy_to_matrix(np.array([0.0, 0.0, np.pi]))]
    rotations += [rpy_to_matrix(rng.uniform(-3.2, 3.2, 3)) for _ in range(3000)]
    rotations += [rpy_to_matrix(rng.normal(0.0, 0.05, 3)) for _ in range(1000)]
    for rot in rotations:
        quat = pin.Quaternion(rot)
        assert quaternion_xyzw(rot) == tuple(quat.coeffs())
        quat.normalize()
        assert quaternion_xyzw(rot, normalize=True) == tuple(quat.coeffs())


def _round_trip(robot: RobotModel, body_height: float, seed: int) -> float:
    """Largest joint error of IK(FK(q)) over postures around the stance (each solve warm
    started at the stance, as a walk's ticks start at the last one)."""
    stance = robot.stance(body_height)
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(50):
        joints = stance["joints"] + rng.normal(0.0, 0.1, 12)
        robot.forward(robot.configuration(stance["body"], np.eye(3), joints))
        soles = {side: robot.sole_pose(side) for side in ("right", "left")}
        robot.legs_ik(stance["body"], np.eye(3),
                      {side: (stance[side], np.eye(3)) for side in ("right", "left")})
        worst = max(worst, float(np.abs(robot.legs_ik(stance["body"], np.eye(3), soles)
                                        - joints).max()))
    return worst


def test_the_numerical_ik_of_any_leg_inverts_the_kinematics(tmp_path) -> None:
    """JVRC-1 (pitch-roll-yaw hip, knee and ankle offsets) and a third URDF (its left leg first
    in the file) go through Newton's IK; HRP-2's legs through the closed form, and Newton's on
    them gives the closed form's angles."""
    from test_robot_description import other_humanoid_file

    from hrp2_suspension.robots.description import load_description

    jvrc = RobotModel(load_description("jvrc1"))
    other = RobotModel(load_description(other_humanoid_file(tmp_path)))
    hrp2 = RobotModel()
    assert hrp2.analytic_ik and not jvrc.analytic_ik and not other.analytic_ik
    assert _round_trip(jvrc, 0.80, 1) < 1e-8
    assert _round_trip(other, 0.75, 2) < 1e-8
    newton = RobotModel()
    newton.analytic_ik = False
    assert _round_trip(newton, 0.75, 3) < 1e-8
    stance = hrp2.stance(0.75)
    soles = {side: (stance[side] + [0.05, 0.0, 0.03], np.eye(3)) for side in ("right", "left")}
    np.testing.assert_allclose(newton.legs_ik(stance["body"], np.eye(3), soles),
                               hrp2.legs_ik(stance["body"], np.eye(3), soles), atol=1e-9)


def test_an_unreachable_target_is_a_clear_error_for_the_numerical_ik() -> None:
    from hrp2_suspension.robots.description import load_description

    jvrc = RobotModel(load_description("jvrc1"))
    stance = jvrc.stance(0.80)
    soles = {side: (stance[side], np.eye(3)) for side in ("right", "left")}
    soles["left"] = (stance["left"] - [0.0, 0.0, 0.2], np.eye(3))
    with pytest.raises(KinematicsError, match="left leg target out of reach"):
        jvrc.legs_ik(stance["body"], np.eye(3), soles)
    loose = jvrc.legs_ik(stance["body"], np.eye(3), soles, strict=False)
    jvrc.forward(jvrc.configuration(stance["body"], np.eye(3), loose))
    reached = jvrc.sole_pose("left")[0]
    assert stance["left"][2] - 0.2 < reached[2] < stance["left"][2] - 0.05  # stretched to it
    with pytest.raises(KinematicsError, match="non-finite"):
        jvrc.legs_ik(stance["body"] * np.nan, np.eye(3), soles)
