"""State estimation: body attitude (Kalman filter on gyro + accelerometer) and ZMP from F/T.

The paper's Judge of Suspension compares the reference body posture with "a real angle of body
posture calculated in our Kalman filter from a 3-axis angular velocity sensor and a 3-axis
acceleration sensor" (§4.1). The accelerometer measures gravity plus the body's own acceleration;
the commanded body acceleration of the pattern is removed first, without which the walking
estimate is several times worse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robot import GRAVITY


class EstimationError(ValueError):
    """Input that no estimate can be made from (non-finite, wrong shape)."""


@dataclass(frozen=True)
class KalmanConfig:
    """Noise model of the attitude filter (per axis: state = angle, gyro bias)."""

    gyro_noise: float = 0.01  # rad/s, white noise on the gyro
    bias_walk: float = 1e-5  # rad/s per sqrt(s), gyro bias random walk
    accel_angle_noise: float = 0.03  # rad, accelerometer tilt after removing the commanded accel


class AttitudeKalmanFilter:
    """Roll and pitch from gyro + accelerometer: two 2-state Kalman filters (angle, bias)."""

    def __init__(self, config: KalmanConfig | None = None) -> None:
        self.config = config or KalmanConfig()
        self.angle = np.zeros(2)  # roll, pitch (rad)
        self.bias = np.zeros(2)  # gyro bias about x, y (rad/s)
        self.yaw = 0.0
        self.cov = np.array([np.diag([1e-4, 1e-6]), np.diag([1e-4, 1e-6])])
        self.initialised = False

    def reset(self, roll_pitch: np.ndarray) -> None:
        self.angle = np.asarray(roll_pitch, dtype=float).copy()
        self.initialised = True

    @staticmethod
    def accel_tilt(accel: np.ndarray) -> np.ndarray:
        """Roll and pitch of the gravity direction seen in a specific-force measurement."""
        ax, ay, az = accel
        return np.array([np.arctan2(ay, az), np.arctan2(-ax, np.hypot(ay, az))])

    def update(
        self,
        gyro: np.ndarray,
        accel: np.ndarray,
        dt: float,
        body_acc_world: np.ndarray | None = None,
    ) -> np.ndarray:
        """Fuse one IMU sample taken ``dt`` s after the previous one; returns (roll, pitch)."""
        gyro = np.asarray(gyro, dtype=float)
        accel = np.asarray(accel, dtype=float)
        if gyro.shape != (3,) or accel.shape != (3,) or not (
            np.all(np.isfinite(gyro)) and np.all(np.isfinite(accel))
        ):
            raise EstimationError("IMU sample is not two finite 3-vectors")
        if not dt > 0.0:
            raise EstimationError(f"IMU dt must be > 0, got {dt}")
        roll, pitch = self.angle
        if body_acc_world is not None:
            # remove the commanded acceleration, rotated into the body frame (R^T a)
            cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
            rot = np.array(
                [[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]]
            )  # Ry(pitch) Rx(roll), yaw-free
            accel = accel - rot.T @ np.asarray(body_acc_world, dtype=float)
        measured = self.accel_tilt(accel)
        if not self.initialised:
            self.reset(measured)
        # Euler-angle rates from the body rates (roll-pitch part of E^-1 w)
        tp = np.tan(pitch)
        rates = np.array(
            [
                gyro[0] + np.sin(roll) * tp * gyro[1] + np.cos(roll) * tp * gyro[2],
                np.cos(roll) * gyro[1] - np.sin(roll) * gyro[2],
            ]
        )
        self.yaw += (np.sin(roll) * gyro[1] + np.cos(roll) * gyro[2]) / np.cos(pitch) * dt
        c = self.config
        q = np.diag([(c.gyro_noise * dt) ** 2, c.bias_walk**2 * dt])
        r = c.accel_angle_noise**2
        f = np.array([[1.0, -dt], [0.0, 1.0]])
        for i in range(2):
            self.angle[i] += (rates[i] - self.bias[i]) * dt
            p = f @ self.cov[i] @ f.T + q
            s = p[0, 0] + r
            k = p[:, 0] / s
            innovation = measured[i] - self.angle[i]
            self.angle[i] += k[0] * innovation
            self.bias[i] += k[1] * innovation
            self.cov[i] = p - np.outer(k, p[0, :])
        return self.angle.copy()


def foot_cop(force: np.ndarray, torque: np.ndarray, sensor_height: float) -> np.ndarray | None:
    """Centre of pressure in the foot frame from a wrench measured ``sensor_height`` m above
    the sole (force and torque that the ground applies to the foot, about the sensor point).

    p_x = (-tau_y - f_x d) / f_z,  p_y = (tau_x - f_y d) / f_z.  None when unloaded.
    """
    if force[2] <= 1.0:
        return None
    d = sensor_height
    return np.array(
        [(-torque[1] - force[0] * d) / force[2], (torque[0] - force[1] * d) / force[2]]
    )


def zmp_from_feet(
    cops_world: dict[str, np.ndarray | None], normal_forces: dict[str, float]
) -> np.ndarray | None:
    """Whole-robot ZMP: the normal-force-weighted mean of the feet's CoPs (world frame)."""
    total = 0.0
    acc = np.zeros(2)
    for side, cop in cops_world.items():
        fz = normal_forces[side]
        if cop is None or fz <= 1.0:
            continue
        acc += fz * cop[:2]
        total += fz
    if total <= 0.0:
        return None
    return acc / total


GRAVITY_VECTOR = np.array([0.0, 0.0, GRAVITY])
