"""The servo's own stop when its joint commands stop (core/servo_stop.py), ROS-free."""

from __future__ import annotations

import numpy as np
import pytest

from hrp2_suspension.core.robot import RobotModel
from hrp2_suspension.core.servo_stop import (
    ServoStop,
    ServoStopConfig,
    feet_of,
    min_jerk,
)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


def swing_pose(robot: RobotModel, lift: float) -> np.ndarray:
    """Right foot on the floor 0.7 m below the body, the left one ``lift`` m up and 5 cm ahead."""
    y = {s: robot.geometry.hip(s)[1] for s in ("right", "left")}
    soles = {"right": (np.array([0.0, y["right"], -0.7]), np.eye(3)),
             "left": (np.array([0.05, y["left"], -0.7 + lift]), np.eye(3))}
    return robot.legs_ik(np.zeros(3), np.eye(3), soles)


def test_min_jerk_ends_and_is_clamped() -> None:
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0 and min_jerk(0.5) == pytest.approx(0.5)
    assert min_jerk(-1.0) == 0.0 and min_jerk(2.0) == 1.0


def test_lifted_foot_is_lowered_onto_the_support_plane_then_damped(robot: RobotModel) -> None:
    q = swing_pose(robot, 0.04)
    stop = ServoStop(robot, ServoStopConfig())
    report = stop.start(3.0, q, q)
    assert (report.support, report.lifted) == ("right", "left")
    assert report.lift_height == pytest.approx(0.04, abs=1e-6)
    assert "lowering the left foot (4.0 cm up) onto the right sole's plane" in report.text()
    assert stop.landing and not stop.damped
    np.testing.assert_allclose(stop.command(3.0), q, atol=1e-12)  # no jump at the start
    mid = feet_of(robot, stop.command(3.15))["left"][0][2]
    assert -0.7 < mid < -0.66
    end = stop.command(3.3)
    assert not stop.landing and stop.damped
    feet = feet_of(robot, end)
    assert feet["left"][0][2] == pytest.approx(-0.7, abs=1e-6)  # on the support sole's plane
    assert feet["left"][0][0] == pytest.approx(0.05, abs=1e-6)  # where it was, lowered
    np.testing.assert_allclose(end[:6], q[:6])  # the support leg keeps its command


def test_both_feet_down_is_a_damped_hold_at_once(robot: RobotModel) -> None:
    q = swing_pose(robot, 0.002)
    stop = ServoStop(robot, ServoStopConfig())
    report = stop.start(1.0, q, q)
    assert report.lifted is None and stop.damped and not stop.landing
    assert report.text() == "both feet down: a damped hold of the last command"


def test_hold_last_keeps_the_command(robot: RobotModel) -> None:
    q = swing_pose(robot, 0.04)
    stop = ServoStop(robot, ServoStopConfig(mode="hold_last"))
    report = stop.start(1.0, q, q)
    assert not stop.landing and not stop.damped and report.support is None
    assert report.as_dict()["mode"] == "hold_last"


def test_non_finite_measured_joints_use_the_command(robot: RobotModel) -> None:
    q = swing_pose(robot, 0.04)
    measured = q.copy()
    measured[3] = np.nan
    report = ServoStop(robot, ServoStopConfig()).start(0.0, measured, q)
    assert report.lifted == "left"


@pytest.mark.parametrize("field, value, words", [
    ("mode", "freeze", "servo stop mode 'freeze': choose land_and_hold or hold_last"),
    ("landing_time", 0.0, "landing_time must be > 0 s"),
    ("lifted_height", -1.0, "lifted_height must be > 0 m"),
    ("hold_damping", 0.5, "hold_damping must be >= 1"),
])
def test_bad_config_names_the_field(field: str, value: object, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        ServoStopConfig(**{field: value})
