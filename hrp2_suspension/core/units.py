"""The two 5 ms blocks between the Pattern Generator and the Joint Servo, each with the sensor
handling it owns: exactly what the ``motion_suspension`` and ``stabilizer`` nodes run, and what
the one-process loop runs, so both wirings compute the same thing.

Each unit keeps its own attitude filter, fed at the IMU rate with the body acceleration of the
latest reference it handled, and its own sensor monitor.
"""

from __future__ import annotations

import numpy as np

from .estimation import AttitudeKalmanFilter, KalmanConfig, SensorMonitor, SlipObserver
from .judge import JudgeConfig, JudgeInputs, JudgeOfSuspension, JudgeState
from .robot import SIDES, RobotModel
from .stabilizer import Stabilizer, StabilizerConfig
from .suspension import LinearDecelerationStop, MotionSuspensionSystem, SuspensionConfig
from .types import References, SensorReading


def sensor_streams(sensors: SensorReading) -> dict[str, tuple[float, np.ndarray]]:
    """The monitored streams of a reading, named as their topics."""
    w = sensors.wrenches
    return {
        "imu": (sensors.t, np.concatenate([sensors.gyro, sensors.accel])),
        "joint_states": (sensors.t, sensors.joint_pos),
        "foot/right/wrench": (sensors.t, np.concatenate([w["right"].force, w["right"].torque])),
        "foot/left/wrench": (sensors.t, np.concatenate([w["left"].force, w["left"].torque])),
    }


def _finite_imu(gyro: np.ndarray, accel: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(gyro)) and np.all(np.isfinite(accel)))


class MotionSuspensionUnit:
    """Judge of Suspension + Suspension Motion Generator with their sensor processing: the
    judge's Kalman filter, the sensor monitor and the slip observer."""

    def __init__(
        self,
        robot: RobotModel,
        judge: JudgeConfig,
        kalman: KalmanConfig,
        suspension: SuspensionConfig,
        z_c: float,
        dt: float,
    ) -> None:
        self.kalman = AttitudeKalmanFilter(kalman)
        self.kalman.reset(np.zeros(2))  # the robot is initialised standing upright
        self.monitor = SensorMonitor(judge.stale_ticks)
        self.slip = SlipObserver(robot, dt, judge.slip_min_force)
        strategy = LinearDecelerationStop(robot, suspension.t_e, z_c, suspension.alpha)
        self.system = MotionSuspensionSystem(JudgeOfSuspension(judge), strategy)
        self._body_acc = np.zeros(3)

    def on_imu(self, gyro: np.ndarray, accel: np.ndarray, dt: float) -> None:
        """One IMU sample; invalid ones are the monitor's business, not the filter's."""
        if _finite_imu(gyro, accel):
            self.kalman.update(gyro, accel, dt, self._body_acc)

    def request_stop(self) -> bool:
        """The operator terminal's request; True if it was new."""
        return self.system.request_stop()

    def tick(
        self,
        ref: References,
        sensors: SensorReading,
        servo_error_max: float,
        servo_saturated: bool,
    ) -> tuple[References, JudgeState]:
        """References for the stabilizer from the pattern's and the latest sensor data."""
        fault = self.monitor.check(sensor_streams(sensors))
        forces = {side: float(sensors.wrenches[side].force[2]) for side in SIDES}
        # the body's yaw from the gyro: it swings a few degrees a step at 2.8 km/h, which would
        # turn the sole-to-sole vector as much as a slip does
        slip = self.slip.update(sensors.joint_pos, self.kalman.angle, self.kalman.yaw, forces)
        inputs = JudgeInputs(
            t=ref.t,
            attitude=self.kalman.angle.copy(),
            foot_force_z=forces,
            slip_speed=slip,
            servo_error_max=servo_error_max,
            servo_saturated=servo_saturated,
            sensor_fault=fault,
            operator_request=False,
        )
        out, state = self.system.step(ref, inputs)
        self._body_acc = out.body_acc
        return out, state


class StabilizerUnit:
    """The Stabilizer with its Kalman filter and an IMU monitor: a stale or invalid IMU is not
    fed back (the stabilizer then takes the attitude of the loaded sole from the encoders)."""

    def __init__(
        self, robot: RobotModel, config: StabilizerConfig, kalman: KalmanConfig, stale_ticks: int
    ) -> None:
        self.kalman = AttitudeKalmanFilter(kalman)
        self.kalman.reset(np.zeros(2))
        self.monitor = SensorMonitor(stale_ticks)
        self.stabilizer = Stabilizer(robot, config)
        self._body_acc = np.zeros(3)

    def on_imu(self, gyro: np.ndarray, accel: np.ndarray, dt: float) -> None:
        if _finite_imu(gyro, accel):
            self.kalman.update(gyro, accel, dt, self._body_acc)

    def tick(self, ref: References, sensors: SensorReading) -> np.ndarray:
        """Joint command (rad) for the servo."""
        imu = sensor_streams(sensors)["imu"]
        self.monitor.check({"imu": imu})
        attitude = None if "imu" in self.monitor.faults else self.kalman.angle
        self._body_acc = ref.body_acc
        return self.stabilizer.step(ref, attitude, sensors.joint_pos, sensors.wrenches)
