"""The joint servo's own stop, for when its joint commands stop coming (the stabilizer, or the
judge that feeds it, died or hangs): the servo side brings the robot to rest by itself instead
of holding a walking posture with a foot in the air.

ROS-free. It knows only the joint angles, so it works in the body frame: forward kinematics of
the measured joints gives both soles relative to the waist; the lower one is the support foot
(on the floor). A sole more than :attr:`ServoStopConfig.lifted_height` above the support
sole's plane is lowered onto that plane, level with the support sole, along a minimum-jerk path
over :attr:`ServoStopConfig.landing_time` (leg IK of that leg only; the support leg keeps its
command). Then the servo holds that command with ``hold_damping`` times its kd (a damped hold:
the robot sags onto both feet instead of pushing). ``hold_last`` keeps today's plain hold of the
last command instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robot import SIDES, RobotModel, other_side

STOP_MODES: tuple[str, ...] = ("land_and_hold", "hold_last")
STOP_LOG_MARK = "servo stop:"
"""What the servo's log line of a stop starts its account with (the fault matrix looks for it)."""


@dataclass(frozen=True)
class ServoStopConfig:
    """``mode`` one of :data:`STOP_MODES`; ``landing_time`` (s) to lower a lifted foot;
    ``lifted_height`` (m) above the support sole's plane from which a sole counts as lifted;
    ``hold_damping``: the damped hold's kd over the servo's."""

    mode: str = "land_and_hold"
    landing_time: float = 0.3
    lifted_height: float = 0.005
    hold_damping: float = 2.0

    def __post_init__(self) -> None:
        if self.mode not in STOP_MODES:
            raise ValueError(f"servo stop mode {self.mode!r}: choose {' or '.join(STOP_MODES)}")
        if not self.landing_time > 0.0:
            raise ValueError(f"servo stop landing_time must be > 0 s, got {self.landing_time}")
        if not self.lifted_height > 0.0:
            raise ValueError(f"servo stop lifted_height must be > 0 m, got {self.lifted_height}")
        if not self.hold_damping >= 1.0:
            raise ValueError(f"servo stop hold_damping must be >= 1, got {self.hold_damping}")


def feet_of(robot: RobotModel, joints: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Both soles' (position, rotation) in the body frame for the joint angles ``joints``."""
    robot.forward(robot.configuration(np.zeros(3), np.eye(3), np.asarray(joints, dtype=float)))
    return {side: robot.sole_pose(side) for side in SIDES}


def min_jerk(s: float) -> float:
    """The minimum-jerk blend 10 s^3 - 15 s^4 + 6 s^5 of s in [0, 1] (clamped)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


@dataclass(frozen=True)
class StopReport:
    """What the stop does, for the log and the result record."""

    t: float  # s, the instant of the sensors it started from
    mode: str
    support: str | None  # the foot on the floor; None for hold_last
    lifted: str | None  # the foot lowered; None when both were down (or hold_last)
    lift_height: float  # m, the lowered sole above the support sole's plane at the start
    landing_time: float  # s, 0 when nothing is lowered

    def as_dict(self) -> dict[str, object]:
        return {"t": round(self.t, 6), "mode": self.mode, "support": self.support,
                "lifted": self.lifted, "lift_height": round(self.lift_height, 6),
                "landing_time": self.landing_time}

    def text(self) -> str:
        if self.mode == "hold_last":
            return "holding the last command (watchdog.stop_on_command_loss hold_last)"
        if self.lifted is None:
            return "both feet down: a damped hold of the last command"
        return (f"lowering the {self.lifted} foot ({self.lift_height * 100:.1f} cm up) onto the "
                f"{self.support} sole's plane in {self.landing_time:g} s, then a damped hold")


class ServoStop:
    """One stop: :meth:`start` once, then :meth:`command` per tick while :attr:`landing`."""

    def __init__(self, robot: RobotModel, config: ServoStopConfig) -> None:
        self.robot = robot
        self.config = config
        self.report: StopReport | None = None
        self._t0 = 0.0
        self._from = np.zeros(0)
        self._to = np.zeros(0)
        self._landing = False
        self._damped = False

    @property
    def landing(self) -> bool:
        """A lifted foot is being lowered (its command comes from :meth:`command`)."""
        return self._landing

    @property
    def damped(self) -> bool:
        """The damped hold is on (the servo's kd times ``hold_damping``)."""
        return self._damped

    def start(self, t: float, measured: np.ndarray, command: np.ndarray) -> StopReport:
        """The stop from the sensors' instant ``t`` (s), the ``measured`` joint angles and the
        ``command`` in effect (rad)."""
        cfg = self.config
        command = np.array(command, dtype=float)
        self._t0, self._from, self._to = t, command, command
        if cfg.mode == "hold_last":
            self.report = StopReport(t, cfg.mode, None, None, 0.0, 0.0)
            return self.report
        feet = feet_of(self.robot, np.where(np.isfinite(measured), measured, command))
        support = min(SIDES, key=lambda s: feet[s][0][2])
        lifted = other_side(support)
        s_pos, s_rot = feet[support]
        l_pos = feet[lifted][0]
        normal = s_rot[:, 2]  # the support sole's plane: its point s_pos, this normal
        height = float(normal @ (l_pos - s_pos))
        if height <= cfg.lifted_height:
            self._damped = True
            self.report = StopReport(t, cfg.mode, support, None, max(height, 0.0), 0.0)
            return self.report
        target = l_pos - height * normal
        leg = self.robot.leg_ik(lifted, np.zeros(3), np.eye(3), target, s_rot, strict=False)
        start = SIDES.index(lifted) * len(leg)
        self._to = command.copy()
        self._to[start:start + len(leg)] = leg
        self._landing = True
        self.report = StopReport(t, cfg.mode, support, lifted, height, cfg.landing_time)
        return self.report

    def command(self, t: float) -> np.ndarray:
        """The joint command (rad) at ``t`` (s); the landing ends (the damped hold begins) at
        ``landing_time`` after the start."""
        s = (t - self._t0) / self.config.landing_time
        if s >= 1.0 - 1e-9 and self._landing:  # tick instants are ns: 0.3 s may be 0.2999...
            s = 1.0
            self._landing = False
            self._damped = True
        return self._from + min_jerk(s) * (self._to - self._from)
