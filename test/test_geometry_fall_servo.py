"""Support-polygon geometry, the fall definition and the PD joint servo."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hrp2_suspension.core.fall import MAX_TILT, FallState, fall_reason, tilt_of
from hrp2_suspension.core.geometry import (
    clip_to_polygon,
    convex_hull,
    inside_rectangle,
    signed_distance,
    sole_corners,
    support_polygon,
)
from hrp2_suspension.core.robot import N_JOINTS, rot_x, rot_y
from hrp2_suspension.core.servo import JointServo, ServoConfig, ServoError

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])  # CCW


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# ---------------------------------------------------------------------------------- geometry
def test_convex_hull_drops_interior_and_collinear_points() -> None:
    rng = np.random.default_rng(0)
    interior = rng.uniform(0.1, 0.9, (30, 2))
    edge_mid = np.array([[0.5, 0.0], [1.0, 0.5]])
    points = np.vstack([interior, SQUARE[::-1], edge_mid, SQUARE[:2]])  # shuffled, duplicates
    hull = convex_hull(points)
    assert hull.shape == (4, 2)
    assert {tuple(p) for p in hull} == {tuple(p) for p in SQUARE}
    assert _signed_area(hull) == pytest.approx(1.0)  # counter-clockwise


def test_convex_hull_of_two_soles() -> None:
    right = sole_corners(np.array([0.0, -0.06]), 0.0, 0.12, 0.07)
    left = sole_corners(np.array([0.3, 0.06]), 0.0, 0.12, 0.07)
    hull = convex_hull(np.vstack([right, left]))
    assert len(hull) == 6  # two corners of the rectangles are inside the hull
    assert _signed_area(hull) > 0
    assert signed_distance(np.array([0.15, 0.0]), hull) > 0.0
    assert signed_distance(np.array([0.15, -0.2]), hull) < 0.0


def test_convex_hull_degenerate() -> None:
    assert convex_hull(np.array([[1.0, 2.0]])).shape == (1, 2)
    assert len(convex_hull(np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]]))) == 2


def test_sole_corners() -> None:
    corners = sole_corners(np.array([1.0, 2.0, 0.0]), 0.0, 0.12, 0.07)
    np.testing.assert_allclose(corners, [[1.12, 2.07], [0.88, 2.07], [0.88, 1.93], [1.12, 1.93]])
    assert _signed_area(corners) == pytest.approx(0.24 * 0.14)
    inset = sole_corners(np.zeros(2), 0.0, 0.12, 0.07, inset=0.02)
    np.testing.assert_allclose(np.max(np.abs(inset), axis=0), [0.10, 0.05])
    yawed = sole_corners(np.zeros(2), math.pi / 2, 0.12, 0.07)
    np.testing.assert_allclose(yawed[0], [-0.07, 0.12], atol=1e-12)
    assert _signed_area(yawed) > 0


def test_support_polygon_is_the_hull_of_the_sole_corners() -> None:
    """The plain-float support polygon is the hull of the sole corners by :func:`convex_hull`:
    exactly for unyawed soles (the pattern's), to 1e-15 m at least when yawed."""
    rng = np.random.default_rng(3)
    for k in range(200):
        soles = {"right": rng.normal(size=3), "left": rng.normal(size=3) * 0.2}
        yaw = ({"right": 0.0, "left": 0.0} if k % 2 else
               {"right": float(rng.normal(0, 0.3)), "left": float(rng.normal(0, 0.3))})
        for sides in (["right"], ["left"], ["right", "left"]):
            inset = 0.02 * (k % 3)
            corners = [sole_corners(soles[s], yaw[s], 0.12, 0.07, inset) for s in sides]
            hull = corners[0] if len(sides) == 1 else convex_hull(np.vstack(corners))
            polygon = support_polygon(soles, yaw, sides, 0.12, 0.07, inset)
            assert polygon.shape == hull.shape
            if k % 2:
                np.testing.assert_array_equal(polygon, hull)
            else:
                np.testing.assert_allclose(polygon, hull, rtol=0, atol=1e-15)
            assert _signed_area(polygon) > 0  # counter-clockwise


@pytest.mark.parametrize(
    ("point", "expected"),
    [
        ([0.5, 0.5], 0.5),  # centre
        ([0.2, 0.5], 0.2),  # nearer the left edge
        ([0.5, 0.9], 0.1),
        ([0.5, 0.0], 0.0),  # on an edge
        ([1.0, 1.0], 0.0),  # on a vertex
        ([1.5, 0.5], -0.5),  # outside, facing an edge
        ([-0.3, 0.5], -0.3),
        ([2.0, 2.0], -math.sqrt(2.0)),  # outside, facing a vertex
        ([0.5, -1e-9], -1e-9),
    ],
)
def test_signed_distance(point, expected) -> None:
    assert signed_distance(np.array(point), SQUARE) == pytest.approx(expected, abs=1e-12)


def test_signed_distance_sign_convention() -> None:
    # a point on the boundary counts as inside (>= 0), just outside is < 0
    assert signed_distance(np.array([1.0, 0.5]), SQUARE) >= 0.0
    assert signed_distance(np.array([1.0 + 1e-9, 0.5]), SQUARE) < 0.0


@pytest.mark.parametrize(
    ("point", "expected"),
    [
        ([0.3, 0.4], [0.3, 0.4]),  # inside: unchanged
        ([0.0, 0.4], [0.0, 0.4]),  # on the edge: unchanged
        ([1.7, 0.4], [1.0, 0.4]),  # outside an edge: projected
        ([0.5, -2.0], [0.5, 0.0]),
        ([2.0, 3.0], [1.0, 1.0]),  # outside a corner: the corner
        ([-1.0, -0.5], [0.0, 0.0]),
    ],
)
def test_clip_to_polygon(point, expected) -> None:
    clipped = clip_to_polygon(np.array(point), SQUARE)
    np.testing.assert_allclose(clipped, expected, atol=1e-12)
    assert signed_distance(clipped, SQUARE) >= -1e-12


def test_clip_to_polygon_does_not_alias_input() -> None:
    p = np.array([0.3, 0.4, 7.0])
    clipped = clip_to_polygon(p, SQUARE)
    assert clipped.shape == (2,)
    clipped[0] = 99.0
    assert p[0] == 0.3


@pytest.mark.parametrize(
    ("point", "yaw", "inside"),
    [
        ([0.0, 0.0], 0.0, True),
        ([0.11, 0.06], 0.0, True),
        ([0.12, 0.07], 0.0, True),  # on the corner
        ([0.13, 0.0], 0.0, False),
        ([0.0, 0.08], 0.0, False),
        ([0.0, 0.11], math.pi / 2, True),  # yawed 90 deg: the long side along y
        ([0.11, 0.0], math.pi / 2, False),
        ([0.06, 0.06], math.pi / 4, True),
        ([0.05, -0.09], math.pi / 4, False),
    ],
)
def test_inside_rectangle(point, yaw, inside) -> None:
    assert inside_rectangle(np.array(point), np.zeros(2), yaw, 0.12, 0.07) is inside
    if abs(abs(point[0]) - 0.12) > 1e-6 and abs(abs(point[1]) - 0.07) > 1e-6:
        center = np.array([1.0, -0.5])  # away from the boundary: translation invariant
        assert inside_rectangle(center + np.array(point), center, yaw, 0.12, 0.07) is inside


def test_inside_rectangle_agrees_with_signed_distance() -> None:
    rng = np.random.default_rng(3)
    center, yaw = np.array([0.2, 0.1]), 0.4
    poly = sole_corners(center, yaw, 0.12, 0.07)
    for p in rng.uniform(-0.1, 0.5, (500, 2)):
        assert inside_rectangle(p, center, yaw, 0.12, 0.07) == (signed_distance(p, poly) >= 0)


# -------------------------------------------------------------------------------------- fall
NOMINAL = 0.7


@pytest.mark.parametrize(
    ("state", "reason"),
    [
        (FallState(0.69, NOMINAL, 0.05, False), None),
        (FallState(0.36, NOMINAL, MAX_TILT - 1e-6, False), None),
        (FallState(0.34, NOMINAL, 0.0, False), "waist_low"),
        (FallState(0.69, NOMINAL, math.radians(31.0), False), "tilt"),
        (FallState(0.69, NOMINAL, 0.0, True), "body_contact"),
        # several at once: the first in the documented order
        (FallState(0.1, NOMINAL, math.radians(80.0), True), "waist_low"),
        (FallState(0.69, NOMINAL, math.radians(80.0), True), "tilt"),
    ],
)
def test_fall_reason(state: FallState, reason: str | None) -> None:
    assert fall_reason(state) == reason


def test_fall_thresholds() -> None:
    assert pytest.approx(math.radians(30.0)) == MAX_TILT
    assert fall_reason(FallState(0.5 * NOMINAL, NOMINAL, 0.0, False)) is None
    assert fall_reason(FallState(0.5 * NOMINAL - 1e-6, NOMINAL, 0.0, False)) == "waist_low"


def test_tilt_of() -> None:
    assert tilt_of(np.eye(3)) == pytest.approx(0.0)
    assert tilt_of(rot_x(0.3)) == pytest.approx(0.3)
    assert tilt_of(rot_y(-0.4)) == pytest.approx(0.4)
    assert tilt_of(rot_x(math.pi)) == pytest.approx(math.pi)


# ------------------------------------------------------------------------------------- servo
def _config(**kwargs) -> ServoConfig:
    args = {
        "kp": (1000.0,) * N_JOINTS,
        "kd": (10.0,) * N_JOINTS,
        "torque_limit": (100.0,) * N_JOINTS,
    }
    args.update(kwargs)
    return ServoConfig(**args)


def test_pd_torque_sign() -> None:
    servo = JointServo(_config(), np.zeros(N_JOINTS))
    q = np.zeros(N_JOINTS)
    q[0], q[1] = -0.01, 0.02  # below / above the command
    dq = np.zeros(N_JOINTS)
    dq[2] = 1.0  # moving: damped
    tau = servo.step(q, dq)
    assert tau[0] == pytest.approx(1000.0 * 0.01)
    assert tau[1] == pytest.approx(-1000.0 * 0.02)
    assert tau[2] == pytest.approx(-10.0)
    np.testing.assert_allclose(tau[3:], 0.0)
    np.testing.assert_allclose(servo.error[:2], [0.01, -0.02])
    assert not servo.saturated.any()


def test_torque_clipping_and_saturated_flags() -> None:
    limits = tuple([50.0] * 6 + [100.0] * 6)
    servo = JointServo(_config(torque_limit=limits), np.zeros(N_JOINTS))
    q = np.zeros(N_JOINTS)
    q[0] = -0.2  # 200 Nm wanted, 50 allowed
    q[6] = 0.3  # -300 Nm wanted, -100 allowed
    q[7] = -0.09  # 90 Nm: within the 100 Nm limit
    tau = servo.step(q, np.zeros(N_JOINTS))
    assert tau[0] == pytest.approx(50.0)
    assert tau[6] == pytest.approx(-100.0)
    assert tau[7] == pytest.approx(90.0)
    expected = np.zeros(N_JOINTS, dtype=bool)
    expected[[0, 6]] = True
    np.testing.assert_array_equal(servo.saturated, expected)
    # a weakened motor saturates earlier
    servo.set_torque_limit(7, 45.0)
    tau = servo.step(q, np.zeros(N_JOINTS))
    assert tau[7] == pytest.approx(45.0)
    assert servo.saturated[7]


def test_command_interpolated_over_substeps() -> None:
    servo = JointServo(_config(), np.zeros(N_JOINTS))
    assert servo.substeps == 5
    target = np.linspace(-0.01, 0.01, N_JOINTS)  # small: no saturation
    servo.set_command(target)
    q, dq = np.zeros(N_JOINTS), np.zeros(N_JOINTS)
    for i in range(1, 6):
        tau = servo.step(q, dq)
        np.testing.assert_allclose(servo.command, i / 5 * target, atol=1e-12)
        # PD on the interpolated command plus the ramp's velocity feed-forward
        np.testing.assert_allclose(tau, 1000.0 * i / 5 * target + 10.0 * target / 0.005,
                                   atol=1e-9)
    assert not servo.saturated.any()
    # held afterwards, with no velocity feed-forward
    tau = servo.step(target, dq)
    np.testing.assert_allclose(servo.command, target, atol=1e-12)
    np.testing.assert_allclose(tau, 0.0, atol=1e-9)
    # a new command starts from the current one
    servo.set_command(np.zeros(N_JOINTS))
    servo.step(target, dq)
    np.testing.assert_allclose(servo.command, 0.8 * target, atol=1e-12)


def test_velocity_feed_forward_while_ramping() -> None:
    cfg = _config(kp=(0.0,) * N_JOINTS, kd=(2.0,) * N_JOINTS)
    servo = JointServo(cfg, np.zeros(N_JOINTS))
    servo.set_command(np.full(N_JOINTS, 0.01))  # 2 rad/s over 5 ms
    tau = [servo.step(np.zeros(N_JOINTS), np.zeros(N_JOINTS))[0] for _ in range(6)]
    np.testing.assert_allclose(tau[:5], 2.0 * 0.01 / 0.005)
    assert tau[5] == 0.0


def test_servo_rejects_bad_commands() -> None:
    servo = JointServo(_config(), np.zeros(N_JOINTS))
    with pytest.raises(ServoError):
        servo.set_command(np.zeros(N_JOINTS - 1))
    bad = np.zeros(N_JOINTS)
    bad[3] = np.nan
    with pytest.raises(ServoError):
        servo.set_command(bad)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"command_period": 0.0045},
        {"command_period": 0.0005},
        {"dt": 0.002, "command_period": 0.005},
        {"dt": -0.001},
        {"kp": (1.0,) * (N_JOINTS - 1)},
        {"kd": (1.0,) * (N_JOINTS + 1)},
        {"torque_limit": (1.0,) * 6},
        {"kp": (-1.0,) + (1.0,) * (N_JOINTS - 1)},
        {"kd": (math.nan,) * N_JOINTS},
    ],
)
def test_servo_config_rejects(kwargs) -> None:
    with pytest.raises(ServoError):
        _config(**kwargs)
    assert issubclass(ServoError, ValueError)


def test_servo_config_rejects_zero_dt() -> None:
    with pytest.raises(ServoError):
        _config(dt=0.0)


def test_servo_config_nominal() -> None:
    cfg = ServoConfig.nominal()
    assert len(cfg.kp) == len(cfg.kd) == len(cfg.torque_limit) == N_JOINTS
    assert cfg.kp[:6] == cfg.kp[6:]
    assert cfg.kp[3] == 6000.0  # knee
    double = ServoConfig.nominal(2.0)
    np.testing.assert_allclose(double.kp, 2.0 * np.asarray(cfg.kp))
    assert double.torque_limit == cfg.torque_limit
    # a copy with another command period is checked as the constructor checks it, and the
    # servo interpolates a command over that many of its periods
    slower = dataclasses.replace(cfg, command_period=0.01)
    assert JointServo(slower, np.zeros(N_JOINTS)).substeps == 10
    with pytest.raises(ServoError, match="not a whole multiple"):
        dataclasses.replace(cfg, command_period=0.0015)
