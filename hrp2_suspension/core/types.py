"""Plain data exchanged between the blocks of Fig 3 (world frame, SI units)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .gait import Phase


@dataclass
class References:
    """One 5 ms sample of references: the Pattern Generator's output, or the Motion Suspension
    System's (same shape), which the Stabilizer tracks."""

    t: float
    joints: np.ndarray
    body_pos: np.ndarray
    body_vel: np.ndarray
    body_acc: np.ndarray
    body_rpy: np.ndarray
    soles: dict[str, np.ndarray]
    sole_rpy: dict[str, np.ndarray]
    zmp: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    phase: Phase
    support: str | None
    step_index: int = 0
    extra: dict[str, float] = field(default_factory=dict)


@dataclass
class FootWrench:
    """Force and torque the ground applies to a foot, at the ankle F/T sensor, foot frame."""

    force: np.ndarray
    torque: np.ndarray


@dataclass
class SensorReading:
    """One sample of every sensor at time ``t``: what the robot's hardware reports."""

    t: float
    joint_pos: np.ndarray  # encoder angles, rad (the robot's joint order)
    joint_vel: np.ndarray  # rad/s
    gyro: np.ndarray  # waist angular velocity, rad/s, body frame
    accel: np.ndarray  # waist specific force, m/s^2, body frame
    wrenches: dict[str, FootWrench] = field(default_factory=dict)
