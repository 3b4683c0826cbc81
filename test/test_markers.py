"""Issue "What a ROS 2 user reaches for", part 2: the robot and the suspension's quantities as
MarkerArray (core and message layer; the node graph's bag is checked in test_bags_graph.py)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker, MarkerArray

from hrp2_suspension.core.errors import ModelError
from hrp2_suspension.core.gait import Phase
from hrp2_suspension.core.judge import JudgeState, Source
from hrp2_suspension.core.overlay import STATE_COLOURS, suspension_overlay
from hrp2_suspension.core.robot import GRAVITY, RobotModel
from hrp2_suspension.core.types import References
from hrp2_suspension.sim.hardware import MujocoRobot, TerrainBox
from hrp2_suspension.sim.scene import ShapePoser, scene_shapes
from hrp2_suspension.wire.markers import (
    RobotMarkersEncoder,
    robot_marker_poses,
    robot_markers_msg,
    suspension_markers_msg,
)
from hrp2_suspension.wire.schema import MessageEncoder


def _random_qpos(model: mujoco.MjModel, rng: np.random.Generator) -> np.ndarray:
    qpos = model.qpos0.copy()
    qpos[:3] = rng.uniform(-1, 1, 3)
    quat = rng.normal(size=4)
    qpos[3:7] = quat / np.linalg.norm(quat)
    qpos[7:] += rng.uniform(-0.5, 0.5, model.nq - 7)
    return qpos


def test_every_visible_geom_is_drawn_and_the_floor_is_not() -> None:
    robot = MujocoRobot(terrain=(TerrainBox("obstacle", (0.3, 0.1, 0.005), (0.05, 0.08, 0.005)),))
    shapes = scene_shapes(robot.model)
    names = {s.name for s in shapes}
    assert "floor" not in names and "obstacle" in names
    model = robot.model
    visible = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(model.ngeom)
               if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE}
    assert names == visible
    arm = [s for s in shapes if s.name == "r_arm_geom"]  # a capsule: cylinder + two caps
    assert [s.kind for s in arm] == ["cylinder", "sphere", "sphere"]
    assert arm[1].offset == -arm[2].offset > 0
    box = next(s for s in shapes if s.name == "obstacle")
    assert box.scale == pytest.approx((0.1, 0.16, 0.01))


def test_a_geom_without_a_marker_shape_is_refused() -> None:
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><asset><mesh name="tet" vertex="0 0 0 1 0 0 0 1 0 0 0 1"/></asset>'
        '<worldbody><body><freejoint/><geom name="blob" type="mesh" mesh="tet"/></body>'
        "</worldbody></mujoco>")
    with pytest.raises(ModelError, match="blob"):
        scene_shapes(model)


def test_shape_poses_are_the_body_poses_of_the_state() -> None:
    """Each shape where MuJoCo puts its body (xpos, xquat) and the geom's place in it; a
    capsule's caps at the ends of its ``fromto`` segment."""
    robot = MujocoRobot()
    model, data = robot.model, robot.data
    poser = ShapePoser(model)
    rng = np.random.default_rng(3)
    for _ in range(3):
        data.qpos[:] = _random_qpos(model, rng)
        mujoco.mj_kinematics(model, data)
        pos, quat = poser.poses(data.qpos)
        for s, p, q in zip(poser.shapes, pos, quat, strict=True):
            body = model.geom_bodyid[s.geom]
            rot = data.xmat[body].reshape(3, 3)
            local = np.zeros(9)
            mujoco.mju_quat2Mat(local, model.geom_quat[s.geom])
            geom_rot = rot @ local.reshape(3, 3)
            expect = data.xpos[body] + rot @ model.geom_pos[s.geom] + geom_rot[:, 2] * s.offset
            assert np.max(np.abs(p - expect)) < 1e-9, s.name
            got = np.zeros(9)
            mujoco.mju_quat2Mat(got, q)
            assert np.max(np.abs(got.reshape(3, 3) - geom_rot)) < 1e-9, s.name
    # standing at the initial pose, the arm's caps are its fromto ends (in the chest frame)
    data.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, data)
    pos, _ = poser.poses(data.qpos)
    caps = [p for s, p in zip(poser.shapes, pos, strict=True)
            if s.name == "r_arm_geom" and s.kind == "sphere"]
    chest = data.xpos[model.body("chest").id]
    ends = sorted([chest + [0, -0.23, 0.42], chest + [0, -0.25, -0.12]], key=lambda v: v[2])
    assert np.allclose(sorted(caps, key=lambda v: v[2]), ends, atol=1e-9)


def test_the_template_encoder_gives_the_builders_bytes() -> None:
    robot = MujocoRobot()
    poser = ShapePoser(robot.model)
    encoder = RobotMarkersEncoder(poser.shapes)
    rng = np.random.default_rng(5)
    for t in (0.0, 0.02, 1234.56):
        pos, quat = poser.poses(_random_qpos(robot.model, rng))
        data = encoder.encode(t, pos, quat)
        built = robot_markers_msg(t, poser.shapes, pos, quat)
        assert data == MessageEncoder().encode("visualization_msgs/msg/MarkerArray", built)
        back = deserialize_message(data, MarkerArray)
        poses = robot_marker_poses(back)
        assert len(poses) == len(poser.shapes)
        for s, p, q in zip(poser.shapes, pos, quat, strict=True):
            assert np.array_equal(poses[(s.name, s.part)][0], p)
            assert np.array_equal(poses[(s.name, s.part)][1], q)
        m = back.markers[0]
        assert m.header.frame_id == "world"
        assert m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 == pytest.approx(t, abs=1e-9)


def test_wrong_pose_shapes_are_refused() -> None:
    shapes = ShapePoser(MujocoRobot().model).shapes
    with pytest.raises(ValueError, match="viz/robot"):
        robot_markers_msg(0.0, shapes, np.zeros((2, 3)), np.zeros((2, 4)))


def _reference(support: str | None, com_vel: tuple[float, float]) -> References:
    soles = {"right": np.array([0.30, -0.09, 0.0]), "left": np.array([0.10, 0.09, 0.0])}
    return References(
        t=1.0, joints=np.zeros(12), body_pos=np.array([0.2, 0.0, 0.7]), body_vel=np.zeros(3),
        body_acc=np.zeros(3), body_rpy=np.zeros(3), soles=soles,
        sole_rpy={"right": np.zeros(3), "left": np.zeros(3)}, zmp=np.array([0.25, -0.05]),
        com=np.array([0.2, 0.0, 0.8]), com_vel=np.array([*com_vel, 0.0]),
        phase=Phase.RIGHT if support == "right" else Phase.DOUBLE, support=support)


def test_overlay_capture_point_support_polygon_and_state() -> None:
    geometry = RobotModel().geometry
    z_c = 0.8
    state = JudgeState()
    walking = suspension_overlay(_reference("right", (0.4, 0.1)), state, "walking", geometry, z_c)
    omega = math.sqrt(GRAVITY / z_c)
    assert walking.capture_point == pytest.approx([0.2 + 0.4 / omega, 0.1 / omega])
    # single support: the support sole's rectangle, centred on it
    poly = walking.support_polygon
    assert len(poly) == 4 and poly.mean(axis=0) == pytest.approx([0.30, -0.09])
    assert np.ptp(poly[:, 0]) == pytest.approx(2 * geometry.sole_half_length)
    assert not walking.held and walking.label == "walking"
    assert walking.colour == STATE_COLOURS["walking"]
    # double support: the hull of both soles; once t_s has passed, the footprints are held
    state.trigger, state.t_judge, state.t_s = Source.POSTURE, 0.9, 0.95
    held = suspension_overlay(_reference(None, (0.0, 0.0)), state, "suspending", geometry, z_c)
    assert len(held.support_polygon) == 6  # two offset rectangles: 6 hull corners
    assert held.held and held.label == "suspending (posture at 0.90 s)"
    with pytest.raises(ValueError, match="z_c"):
        suspension_overlay(_reference(None, (0, 0)), state, "walking", geometry, 0.0)


def test_suspension_markers() -> None:
    overlay = suspension_overlay(_reference("right", (0.3, 0.0)), JudgeState(), "walking",
                                 RobotModel().geometry, 0.8)
    msg = suspension_markers_msg(overlay, (0.995, np.array([0.27, -0.06])))
    by_ns = {(m.ns, m.id): m for m in msg.markers}
    assert {ns for ns, _ in by_ns} == {"zmp_reference", "zmp_measured", "com", "capture_point",
                                      "support_polygon", "footprints", "judge"}
    measured = by_ns[("zmp_measured", 0)]
    assert measured.action == Marker.ADD and measured.pose.position.x == 0.27
    assert measured.header.stamp.nanosec == 995_000_000  # its own tick, not the overlay's
    assert by_ns[("zmp_reference", 0)].header.stamp.sec == 1
    polygon = by_ns[("support_polygon", 0)]
    assert polygon.type == Marker.LINE_STRIP and len(polygon.points) == 5  # closed
    assert by_ns[("judge", 0)].text == "walking"
    no_load = suspension_markers_msg(overlay, None)
    gone = next(m for m in no_load.markers if m.ns == "zmp_measured")
    assert gone.action == Marker.DELETE
