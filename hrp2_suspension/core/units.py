"""The two 5 ms blocks between the Pattern Generator and the Joint Servo, each with the sensor
handling it owns: exactly what the ``motion_suspension`` and ``stabilizer`` nodes run, and what
the one-process loop runs, so both wirings compute the same thing.

Each unit keeps its own attitude filter, fed at the IMU rate with the body acceleration of the
latest reference it handled, and its own sensor monitor.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .capture import CapturePointStop, capture_point
from .errors import ParameterError
from .estimation import (
    AttitudeKalmanFilter,
    CoMEstimator,
    EstimationError,
    KalmanConfig,
    SensorMonitor,
    SlipObserver,
)
from .judge import JudgeConfig, JudgeInputs, JudgeOfSuspension, JudgeState
from .robot import GRAVITY, SIDES, RobotModel, other_side
from .stabilizer import Stabilizer, StabilizerConfig
from .suspension import (
    LinearDecelerationStop,
    MotionSuspensionSystem,
    Stance,
    StepCompletion,
    StopStrategy,
    SuspensionConfig,
    resolve_t_e,
)
from .types import FootWrench, References, SensorReading


def sensor_streams(sensors: SensorReading) -> dict[str, tuple[float, np.ndarray]]:
    """The monitored streams of a reading, named as their topics."""
    w = sensors.wrenches
    return {
        "imu": (sensors.t, np.concatenate([sensors.gyro, sensors.accel])),
        "joint_states": (sensors.t, np.concatenate([sensors.joint_pos, sensors.joint_vel])),
        "foot/right/wrench": (sensors.t, np.concatenate([w["right"].force, w["right"].torque])),
        "foot/left/wrench": (sensors.t, np.concatenate([w["left"].force, w["left"].torque])),
    }


def _finite_imu(gyro: np.ndarray, accel: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(gyro)) and np.all(np.isfinite(accel)))


def _update_if_finite(kalman: AttitudeKalmanFilter, gyro: np.ndarray, accel: np.ndarray,
                      dt: float, body_acc: np.ndarray) -> bool:
    """``kalman.update`` unless the sample is not finite (then False, the filter unchanged).
    The filter rejects such a sample before it changes anything, so its own check is the
    common path's only one (1 kHz)."""
    try:
        kalman.update(gyro, accel, dt, body_acc)
    except EstimationError:
        if _finite_imu(gyro, accel):
            raise
        return False
    return True


CP_VEL_CUTOFF = 10.0  # Hz, low-pass of the estimated CoM velocity (the stabilizer's default)
# s: five time constants of that low-pass, what a capture point measured afresh (the source
# switched on live, encoders finite again) takes before it is judged
CP_SETTLE = 5.0 / (2.0 * math.pi * CP_VEL_CUTOFF)


def make_strategy(robot: RobotModel, config: SuspensionConfig, z_c: float) -> StopStrategy:
    """The stop strategy ``config.strategy`` names: the paper's linear deceleration (eqs 10-12,
    T_e of ``config.t_e``) or the capture-point stop (core/capture.py)."""
    if config.strategy == "capture_point":
        return CapturePointStop(robot, z_c, config.alpha)
    return LinearDecelerationStop(robot, resolve_t_e(config.t_e, z_c), z_c, config.alpha)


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
        # no reset to upright: the filter starts from the first sample's tilt (the robot stands
        # still at the start, its body 0.4-1 deg off upright once it has settled), which this
        # slow filter would otherwise take some 30 s to forget
        self.monitor = SensorMonitor(judge.stale_ticks)
        self.slip = SlipObserver(robot, dt, judge.slip_min_force)
        self.com = CoMEstimator(robot, steady_anchors=True)  # the measured capture point
        self._cp_settle_ticks = int(math.ceil(CP_SETTLE / dt))
        self._cp_settling = 0  # ticks before the measured capture point is judged again
        self._dt = dt
        self._z_c = z_c
        self._robot = robot
        self.suspension_config = suspension
        self.system = MotionSuspensionSystem(JudgeOfSuspension(judge),
                                             make_strategy(robot, suspension, z_c),
                                             suspension.gate)
        self._body_acc = np.zeros(3)
        self.last_reference: References | None = None  # the pattern's latest
        self.references_missed = 0  # ticks run on a reused reference
        self.invalid_imu_samples = 0  # non-finite IMU samples since the last tick
        # the pattern's steps as seen so far (to finish one if the pattern is lost)
        self._support: str | None = None
        self._ss_start: float | None = None  # when the current single support began, s
        self._ss_duration: float | None = None  # how long the last one lasted, s
        self._lift: np.ndarray | None = None  # where the swing foot lifted from
        self._brake = 0.5 * robot.geometry.sole_half_length  # m ahead of the ZMP reference
        self._t_c = math.sqrt(z_c / GRAVITY)  # s, the inverted pendulum's time constant

    def on_imu(self, gyro: np.ndarray, accel: np.ndarray, dt: float) -> None:
        """One IMU sample. A non-finite one leaves the filter alone and is counted for the next
        tick's sensor source: the monitor looks at the tick's own sample only, and a NaN
        between two ticks was seen by no one."""
        if not _update_if_finite(self.kalman, gyro, accel, dt, self._body_acc):
            self.invalid_imu_samples += 1

    def reconfigure(self, judge: JudgeConfig, suspension: SuspensionConfig) -> None:
        """New judge thresholds and counts and new stop settings (T_e, alpha, strategy, gate),
        from the next tick (a live parameter change). The stop's settings cannot change once
        the stop has begun (eqs 10-11 would jump): :class:`ParameterError` then, and nothing
        changes."""
        old = self.suspension_config
        t_s = self.system.judge.state.t_s
        changed = [name for name in ("t_e", "alpha", "strategy", "gate")
                   if getattr(suspension, name) != getattr(old, name)]
        if changed and t_s is not None:
            strategy = self.system.strategy
            raise ParameterError(
                f"{', '.join('suspension.' + n for n in changed)}: the stop has begun (t_s "
                f"{t_s:.3f} s); it keeps strategy {strategy.name}, T_e {strategy.t_e} s, "
                f"alpha {strategy.alpha} m, gate {self.system.gate}")
        self.system.judge.config = judge
        self.monitor.stale_ticks = judge.stale_ticks
        self.slip.min_force = judge.slip_min_force
        if changed:
            self.system.strategy = make_strategy(self._robot, suspension, self._z_c)
            self.system.gate = suspension.gate
        self.suspension_config = suspension

    def _capture_point_error(self, ref: References, sensors: SensorReading) -> float:
        """The capture-point source's input: 0 while the source is off (no kinematics spent
        on it) or the encoders or the attitude are not finite (the sensor source's case)."""
        self.system.measured_lateral_xi = 0.0  # nothing measured: the references' alone
        angle = self.kalman.angle
        if not (self.system.judge.config.capture_point_source
                and np.all(np.isfinite(sensors.joint_pos)) and np.all(np.isfinite(angle))):
            # not followed meanwhile: the next measurement starts afresh, its velocity filter
            # from rest (a gap's whole displacement in one tick was a false Jflag)
            self.com.reset()
            self._cp_settling = self._cp_settle_ticks
            return 0.0
        error = self.capture_point_error(self.system.judged_reference(ref), sensors.joint_pos)
        if self._cp_settling > 0:  # the velocity filter is still catching up with the walk
            self._cp_settling -= 1
            self.system.measured_lateral_xi = 0.0
            return 0.0
        return error

    def capture_point_error(self, ref: References, joints: np.ndarray) -> float:
        """|xi - xi_ref| (m, x and y): the capture point of the CoM estimated from the encoders
        and the judge's attitude (anchored on the reference's support feet) against the
        reference's own, xi = c + c_dot / omega."""
        com, _, _ = self.com.update(ref, self.kalman.angle, joints, self._dt, CP_VEL_CUTOFF)
        dx, dy = (capture_point(com, self.com.velocity, self._z_c)
                  - capture_point(ref.com, ref.com_vel, self._z_c)).tolist()
        self.system.measured_lateral_xi = dy  # for the stop
        return math.hypot(dx, dy)

    def request_stop(self) -> bool:
        """The operator terminal's request; True if it was new."""
        return self.system.request_stop()

    def release(self) -> Stance:
        """The operator's release (:meth:`MotionSuspensionSystem.release`; ReleaseRefused
        with the reason); the steps seen before the stop are forgotten."""
        stance = self.system.release(make_strategy(self._robot, self.suspension_config,
                                                   self._z_c))
        self._support = self._ss_start = self._ss_duration = self._lift = None
        return stance

    def _follow_steps(self, ref: References) -> None:
        """Remember when single supports begin and end and where the swing foot lifted."""
        if ref.support == self._support:
            return
        if self._support is not None and self._ss_start is not None:
            self._ss_duration = ref.t - self._ss_start
        if ref.support is not None:
            self._ss_start = ref.t
            lifted = other_side(ref.support)
            self._lift = ref.soles[lifted].copy()
        self._support = ref.support

    def step_completion(self, ref: References) -> StepCompletion | None:
        """How to finish the step of ``ref`` (a stand-in in single support) without a pattern:
        the swing foot lands as far ahead of the support foot as it lifted behind it (a
        straight walk), after what is left of a single support as long as the last one."""
        support = ref.support
        if (support is None or self._ss_duration is None or self._ss_start is None
                or self._lift is None):
            return None
        left = self._ss_duration - (ref.t - self._ss_start)
        stance = ref.soles[support]
        target = np.array([2.0 * stance[0] - self._lift[0], self._lift[1], stance[2]])
        # the ZMP moved towards the toe brakes the pendulum during the rest of the step (about
        # the centre, it would land the foot with the body faster than eq 13 can stop it), but
        # not beyond the capture point, or the body would swing back
        capture = ref.com[0] + self._t_c * ref.com_vel[0]
        zmp = ref.zmp.copy()
        zmp[0] = max(zmp[0], min(zmp[0] + self._brake, capture - 0.01))
        return StepCompletion(duration=max(left, 0.05), target=target, zmp=zmp)

    def standin_reference(self, t: float) -> References:
        """The pattern's last reference carried to ``t`` (s) at its body velocity: what a tick
        without a new reference works on (the judge's ``reference`` source is then raised)."""
        last = self.last_reference
        if last is None:
            raise ValueError("no pattern reference yet: nothing to carry on from")
        dt = t - last.t
        shift = last.body_vel * dt
        return replace(last, t=t, body_pos=last.body_pos + shift,
                       com=last.com + np.array([shift[0], shift[1], 0.0]),
                       zmp=last.zmp + shift[:2])

    def tick(
        self,
        ref: References | None,
        sensors: SensorReading,
        servo_error_max: float,
        servo_saturated: bool,
        t: float | None = None,
        rejected_inputs: int = 0,
    ) -> tuple[References, JudgeState]:
        """References for the stabilizer from the pattern's and the latest sensor data.

        ``ref`` None: the pattern's reference of this tick (time ``t``, s) is missing; the last
        one is carried on and the judge sees a ``reference`` error. ``rejected_inputs``:
        malformed sensor messages thrown away since the last tick (a ``sensor`` error).
        """
        lost = ref is None
        if ref is None:
            if t is None:
                raise ValueError("a tick without a reference needs its time t")
            ref = self.standin_reference(t)
            self.references_missed += 1
            self.system.completion = self.step_completion(ref)
        else:
            self.last_reference = ref
            self._follow_steps(ref)
            # a stop that may begin in single support (gate immediate) finishes the step
            self.system.completion = (self.step_completion(ref) if self.system.gate ==
                                      "immediate" and ref.support is not None else None)
        fault = self.monitor.check(sensor_streams(sensors))
        invalid_imu, self.invalid_imu_samples = self.invalid_imu_samples, 0
        if invalid_imu > 0 and not fault:
            fault = True
            self.monitor.reason = f"imu: {invalid_imu} non-finite samples since the last tick"
        if rejected_inputs > 0:
            fault = True
            self.monitor.reason = f"{rejected_inputs} malformed sensor messages"
        # a non-finite force is the sensor source's, not an impact (nor a slip)
        forces = {side: float(sensors.wrenches[side].force[2]) for side in SIDES}
        forces = {side: f if math.isfinite(f) else 0.0 for side, f in forces.items()}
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
            reference_lost=lost,
            capture_point_error=self._capture_point_error(ref, sensors),
        )
        out, state = self.system.step(ref, inputs)
        self._body_acc = out.body_acc
        return out, state


class StabilizerUnit:
    """The Stabilizer with its Kalman filter and a sensor monitor. A stale or invalid IMU is not
    fed back (the stabilizer then takes the attitude of the loaded sole from the encoders); a
    stale or invalid foot F/T sensor is replaced by the weight the other foot does not carry, a
    load without a centre of pressure (no ankle damping on that foot, no measured ZMP); a
    non-finite encoder reading by that joint's last valid one carried on at its speed. Whatever
    the sensors do, the joint command stays finite."""

    def __init__(
        self, robot: RobotModel, config: StabilizerConfig, kalman: KalmanConfig, stale_ticks: int
    ) -> None:
        self.kalman = AttitudeKalmanFilter(kalman)
        self.kalman.reset(np.zeros(2))
        self.monitor = SensorMonitor(stale_ticks)
        self.stabilizer = Stabilizer(robot, config)
        self._body_acc = np.zeros(3)
        self._last_joints: np.ndarray | None = None
        self._weight = robot.mass * GRAVITY  # N, what the feet carry together when standing

    def on_imu(self, gyro: np.ndarray, accel: np.ndarray, dt: float) -> None:
        _update_if_finite(self.kalman, gyro, accel, dt, self._body_acc)

    def reconfigure(self, config: StabilizerConfig) -> None:
        """New gains and limits, from the next tick (a live parameter change)."""
        self.stabilizer.config = config

    def tick(self, ref: References, sensors: SensorReading) -> np.ndarray:
        """Joint command (rad) for the servo."""
        streams = sensor_streams(sensors)
        self.monitor.check({k: v for k, v in streams.items() if k != "joint_states"})
        faults = self.monitor.faults
        attitude = None if "imu" in faults else self.kalman.angle
        wrenches = dict(sensors.wrenches)
        bad = [side for side in SIDES if f"foot/{side}/wrench" in faults]
        if bad:
            # a faulty foot carries what the other does not (vertical force, centred CoP):
            # biased but still feedback, and finite
            good = [side for side in SIDES if side not in bad]
            other = sum(float(wrenches[side].force[2]) for side in good)
            load = max(self._weight - other, 0.0) / len(bad)
            for side in bad:
                wrenches[side] = FootWrench(np.array([0.0, 0.0, load]), np.zeros(3))
        joints = np.asarray(sensors.joint_pos, dtype=float)
        # a finite sum means finite angles (the full test only when not: NaN, Inf, overflow)
        if not math.isfinite(sum(joints.tolist())) and not np.all(np.isfinite(joints)):
            # a corrupt encoder sample: the last valid angle carried on at the measured speed
            last = self._last_joints if self._last_joints is not None else ref.joints
            vel = np.asarray(sensors.joint_vel, dtype=float)
            guess = last + np.where(np.isfinite(vel), vel, 0.0) * self.stabilizer.config.dt
            joints = np.where(np.isfinite(joints), joints, guess)
        self._last_joints = joints.copy()
        self._body_acc = ref.body_acc
        return self.stabilizer.step(ref, attitude, joints, wrenches, bad)
