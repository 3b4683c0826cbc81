"""Joint Servo: per-joint PD torque law at 1 kHz on interpolated 5 ms joint commands."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from .errors import ModelError
from .robot import N_JOINTS

if TYPE_CHECKING:
    from ..robots.description import RobotDescription


class ServoError(ModelError):
    """Servo configuration or input that cannot be used."""


@dataclass(frozen=True)
class ServoConfig:
    """Gains per joint (right leg then left leg, HRP-2 order) and torque limits."""

    kp: tuple[float, ...]  # Nm/rad
    kd: tuple[float, ...]  # Nms/rad
    torque_limit: tuple[float, ...]  # Nm
    dt: float = 0.001  # servo period, s
    command_period: float = 0.005  # period of the commands it interpolates, s

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "torque_limit"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (N_JOINTS,) or not np.all(np.isfinite(value)) or np.any(value < 0):
                raise ServoError(f"servo {name} needs {N_JOINTS} finite non-negative values")
        if not (self.dt > 0 and self.command_period > 0):
            raise ServoError(f"servo dt {self.dt} s and command_period must be > 0")
        ratio = self.command_period / self.dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ServoError(
                f"command_period {self.command_period} s is not a whole multiple of the servo "
                f"period {self.dt} s"
            )

    @classmethod
    def of_robot(cls, robot: RobotDescription) -> ServoConfig:
        """The gains and limits of a robot file's ``servo`` block, the same for both legs."""
        return cls(robot.kp + robot.kp, robot.kd + robot.kd, robot.torque_limit * 2)

    @classmethod
    def nominal(cls, scale: float = 1.0) -> ServoConfig:
        """The default robot's (hrp2c's file: hip 5000/30, knee 6000/50, ankle 3000/20), its
        gains times ``scale`` (the torque limits as they are)."""
        from ..robots.description import load_description
        from .robot import DEFAULT_ROBOT

        config = cls.of_robot(load_description(DEFAULT_ROBOT))
        if scale == 1.0:
            return config
        return replace(config, kp=tuple(k * scale for k in config.kp),
                       kd=tuple(k * scale for k in config.kd))


class JointServo:
    """PD servo; ``set_command`` at the command rate, ``step`` every servo period."""

    def __init__(self, config: ServoConfig, initial: np.ndarray) -> None:
        self.config = config
        self.kp = np.asarray(config.kp, dtype=float)
        self.kd = np.asarray(config.kd, dtype=float)
        self.limit = np.asarray(config.torque_limit, dtype=float)
        self.substeps = int(round(config.command_period / config.dt))
        q0 = np.asarray(initial, dtype=float).copy()
        self._from = q0
        self._to = q0.copy()
        self._phase = self.substeps
        self.error = np.zeros(N_JOINTS)  # q_cmd - q, rad
        self.saturated = np.zeros(N_JOINTS, dtype=bool)
        self.torque = np.zeros(N_JOINTS)
        self.command = q0.copy()
        self._last_q = q0.copy()  # last finite encoder reading per joint
        self._last_dq = np.zeros(N_JOINTS)
        self.invalid_samples = 0  # steps with a non-finite q or dq
        self._neg_limit = -self.limit
        self._delta = np.zeros(N_JOINTS)  # _to - _from of the command being interpolated
        self._dq_cmd = np.zeros(N_JOINTS)  # its rate over the command period, rad/s
        self._zero = np.zeros(N_JOINTS)

    def set_command(self, q_cmd: np.ndarray) -> None:
        """New joint command (rad); it is reached linearly over one command period."""
        q_cmd = np.asarray(q_cmd, dtype=float)
        if q_cmd.shape != (N_JOINTS,) or not np.all(np.isfinite(q_cmd)):
            raise ServoError("joint command must be 12 finite angles")
        self._from = self.command.copy()
        self._to = q_cmd.copy()
        self._phase = 0
        # constant over the period: computed once here rather than every servo step
        self._delta = self._to - self._from
        self._dq_cmd = self._delta / self.config.command_period

    @property
    def target(self) -> np.ndarray:
        """The joint command being moved to (the last ``set_command``'s), rad."""
        return self._to

    @property
    def measured(self) -> np.ndarray:
        """The joint angles of the last step (rad): its sample, a non-finite joint
        dead-reckoned; the initial command before the first step."""
        return self._last_q

    def set_gains(self, kp: tuple[float, ...], kd: tuple[float, ...]) -> None:
        """New PD gains (N m/rad, N m s/rad per joint) from the next step on (a live
        parameter change)."""
        self.config = replace(self.config, kp=tuple(kp), kd=tuple(kd))
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)

    def set_law(self, kp: np.ndarray, kd: np.ndarray, limit: np.ndarray) -> None:
        """Gains and torque limits of another copy of this law (a motor driver following the
        servo's ``servo/law``), from the next step on."""
        self.set_gains(tuple(float(v) for v in kp), tuple(float(v) for v in kd))
        self.limit = np.array(limit, dtype=float)
        self._neg_limit = -self.limit

    def set_torque_limit(self, index: int, limit: float) -> None:
        """Change one joint's torque limit (fault injection: a weakened motor)."""
        self.limit[index] = limit
        self._neg_limit = -self.limit

    def step(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Torques for measured positions ``q`` (rad) and velocities ``dq`` (rad/s).

        A joint whose reading is not finite is dead-reckoned from its last finite position and
        velocity (the others are not affected), so a corrupt encoder sample never reaches the
        motors as NaN nor drops their torque."""
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        # one sum is finite exactly when every term is (NaN and Inf propagate): cheap at 1 kHz
        # (Python's sum of the lists: a numpy reduction costs more than the whole test)
        if not math.isfinite(sum(q.tolist()) + sum(dq.tolist())):
            self.invalid_samples += 1
            dq = np.where(np.isfinite(dq), dq, self._last_dq)
            q = np.where(np.isfinite(q), q, self._last_q + dq * self.config.dt)
        self._last_q = q.copy()
        self._last_dq = dq.copy()
        moving = self._phase < self.substeps
        if moving:
            self._phase += 1
        s = self._phase / self.substeps
        self.command = self._from + s * self._delta
        # the same elementwise operations as before, with in-place temporaries
        error = np.subtract(self.command, q)
        self.error = error
        raw = np.subtract(self._dq_cmd if moving else self._zero, dq)
        raw *= self.kd
        raw += self.kp * error
        self.torque = np.minimum(np.maximum(raw, self._neg_limit), self.limit)
        np.abs(raw, out=raw)
        self.saturated = raw > self.limit
        return self.torque
