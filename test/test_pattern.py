"""Pattern Generator: consistent references (FK, CoM, velocities, phases) and the two-stage gain."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hrp2_suspension.core.gait import GaitParameters, Phase, default_gait
from hrp2_suspension.core.pattern import PatternConfig, PatternGenerator, multibody_zmp
from hrp2_suspension.core.robot import N_JOINTS, SIDES, RobotModel, rpy_to_matrix

SPEED_KMH = 1.35
STAND_TIME = 3.0
TICKS = 1200  # 6 s at 5 ms


def _gait(**kwargs) -> GaitParameters:
    period, ratio = default_gait(SPEED_KMH)
    args = {"stand_time": STAND_TIME}
    args.update(kwargs)
    return GaitParameters(SPEED_KMH / 3.6, period, ratio, **args)


def _generate(config: PatternConfig, ticks: int = TICKS):
    robot = RobotModel()
    pattern = PatternGenerator(robot, _gait(), config)
    return robot, pattern, [pattern.tick() for _ in range(ticks)]


@pytest.fixture(scope="module")
def two_stage():
    return _generate(PatternConfig())


@pytest.fixture(scope="module")
def one_stage():
    return _generate(PatternConfig(second_stage_time=0.0))


def _configurations(robot: RobotModel, samples) -> list[np.ndarray]:
    return [
        robot.configuration(s.body_pos, rpy_to_matrix(s.body_rpy), s.joints) for s in samples
    ]


def test_outputs_finite_and_timed(two_stage) -> None:
    _, pattern, samples = two_stage
    dt = pattern.dt
    for k, s in enumerate(samples, start=1):
        assert s.t == pytest.approx(k * dt)
        assert s.joints.shape == (N_JOINTS,)
        for arr in (s.joints, s.body_pos, s.body_vel, s.body_acc, s.body_rpy, s.zmp, s.com,
                    s.com_vel, *s.soles.values(), *s.sole_rpy.values()):
            assert np.all(np.isfinite(arr))
    assert samples[-1].t == pytest.approx(TICKS * dt)


def test_joint_refs_reproduce_sole_refs(two_stage) -> None:
    robot, _, samples = two_stage
    worst = 0.0
    for s, q in zip(samples, _configurations(robot, samples), strict=True):
        robot.forward(q)
        for side in SIDES:
            pos, rot = robot.sole_pose(side)
            worst = max(worst, float(np.max(np.abs(pos - s.soles[side]))))
            worst = max(worst, float(np.max(np.abs(rot - rpy_to_matrix(s.sole_rpy[side])))))
    assert worst < 1e-6


def test_whole_body_com_matches_reference(two_stage) -> None:
    robot, pattern, samples = two_stage
    worst = 0.0
    for s, q in zip(samples, _configurations(robot, samples), strict=True):
        worst = max(worst, float(np.max(np.abs(robot.com(q)[:2] - s.com[:2]))))
    assert worst < 1e-5
    assert all(s.com[2] == pytest.approx(pattern.z_c) for s in samples)
    assert all(s.body_pos[2] == pytest.approx(PatternConfig().body_height) for s in samples)


def test_velocities_consistent_with_positions(two_stage) -> None:
    _, pattern, samples = two_stage
    dt = pattern.dt
    body = np.array([s.body_pos for s in samples])
    body_vel = np.array([s.body_vel for s in samples])
    np.testing.assert_allclose(body_vel[1:], np.diff(body, axis=0) / dt, atol=1e-9)
    # the walk moves the body forward at the commanded speed on average
    walking = np.array([s.t for s in samples]) > STAND_TIME + 1.0
    assert np.mean(body_vel[walking, 0]) == pytest.approx(SPEED_KMH / 3.6, rel=0.15)
    com = np.array([s.com for s in samples])
    com_vel = np.array([s.com_vel for s in samples])
    central = (com[2:, :2] - com[:-2, :2]) / (2 * dt)
    np.testing.assert_allclose(com_vel[1:-1, :2], central, atol=1e-3)
    # and the body follows the CoM: their velocities differ by the legs' share only
    assert np.max(np.abs(body_vel[1:, 0] - com_vel[1:, 0])) < 0.2
    # no jumps in the joint references (the swing knee peaks near 5 rad/s)
    joints = np.array([s.joints for s in samples])
    assert np.max(np.abs(np.diff(joints, axis=0))) / dt < 8.0


def test_phase_sequence(two_stage) -> None:
    _, _, samples = two_stage
    sequence = [samples[0].phase]
    for s in samples:
        if s.phase != sequence[-1]:
            sequence.append(s.phase)
    assert sequence[:5] == [Phase.STANDING, Phase.DOUBLE, Phase.LEFT, Phase.DOUBLE, Phase.RIGHT]
    for s in samples:
        if s.phase == Phase.STANDING:
            assert s.t < STAND_TIME + 1e-9
        if s.phase in (Phase.LEFT, Phase.RIGHT):
            assert s.support == ("left" if s.phase == Phase.LEFT else "right")
            assert s.soles[s.support][2] == 0.0
        else:
            assert s.support is None


def test_initial_configuration_is_standing(two_stage) -> None:
    robot, pattern, samples = two_stage
    q0 = pattern.initial
    robot.forward(q0)
    for side in SIDES:
        assert robot.sole_pose(side)[0][2] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(robot.com(q0)[:2], 0.0, atol=1e-5)
    np.testing.assert_allclose(q0[7:], samples[0].joints, atol=1e-3)


def test_too_short_stand_time_rejected() -> None:
    robot = RobotModel()
    config = PatternConfig()
    with pytest.raises(ValueError, match="stand_time"):
        PatternGenerator(robot, _gait(stand_time=2.0), config)
    with pytest.raises(ValueError):
        PatternGenerator(robot, _gait(stand_time=0.5), PatternConfig(second_stage_time=0.0))
    # exactly the horizons is enough
    PatternGenerator(robot, _gait(stand_time=2.4), config)


@pytest.mark.parametrize(
    "kwargs",
    [{"dt": 0.0}, {"preview_time": 0.001}, {"second_stage_time": -0.1}, {"body_height": 1.6},
     {"body_height": 0.2}],
)
def test_pattern_config_rejects(kwargs) -> None:
    with pytest.raises(ValueError):
        PatternConfig(**kwargs)


def _multibody_zmp_error(robot: RobotModel, pattern, samples) -> np.ndarray:
    """Multibody ZMP of the output motion minus the ZMP reference, during the walk."""
    dt = pattern.dt
    qs = _configurations(robot, samples)
    model = robot.model
    errors = []
    for i in range(1, len(qs) - 1):
        if samples[i].t <= STAND_TIME:
            continue
        v = pin.difference(model, qs[i - 1], qs[i + 1]) / (2 * dt)
        a = (pin.difference(model, qs[i], qs[i + 1]) - pin.difference(model, qs[i - 1], qs[i]))
        p_mb = multibody_zmp(robot, qs[i], v, a / dt**2)
        errors.append(p_mb - samples[i].zmp)
    return np.array(errors)


def test_multibody_zmp_static() -> None:
    robot = RobotModel()
    stance = robot.stance(0.7)
    q = robot.configuration(stance["body"], np.eye(3), stance["joints"])
    zero = np.zeros(robot.model.nv)
    np.testing.assert_allclose(multibody_zmp(robot, q, zero, zero), stance["com"][:2], atol=1e-9)


def test_second_stage_reduces_multibody_zmp_error(two_stage, one_stage) -> None:
    err2 = _multibody_zmp_error(*two_stage)
    err1 = _multibody_zmp_error(*one_stage)
    rms2 = np.sqrt(np.mean(err2**2, axis=0))
    rms1 = np.sqrt(np.mean(err1**2, axis=0))
    assert rms1[0] > 0.01  # the cart-table alone is centimetres off on this model
    assert rms2[0] * 3.0 <= rms1[0], (rms1, rms2)
    assert rms2[0] < 0.005
    assert rms2[1] <= rms1[1]
