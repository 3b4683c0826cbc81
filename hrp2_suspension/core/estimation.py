"""State estimation: body attitude (Kalman filter on gyro + accelerometer), ZMP from F/T, and
the actual CoM from the encoders.

The paper's Judge of Suspension compares the reference body posture with "a real angle of body
posture calculated in our Kalman filter from a 3-axis angular velocity sensor and a 3-axis
acceleration sensor" (§4.1). The accelerometer measures gravity plus the body's own acceleration;
the commanded body acceleration of the pattern is removed first, without which the walking
estimate is several times worse.

What is left of the accelerometer while walking is gravity plus the acceleration the pattern did
not command (landing impacts, the waist's bounce), and that rest is additive in the specific force.
Two measurement models of the tilt (``KalmanConfig.tilt_measurement``):

- ``direction``: the angle of the specific-force vector, ``atan2(-a_x, |(a_y, a_z)|)``. Its mean
  is biased wherever the forward and the vertical rests are correlated (heel strike: braking and
  pushing up at once): at 2.8 km/h by -0.014 rad, which a slow filter converges to.
- ``gravity``: the horizontal specific force over g, ``-a_x / g = sin(pitch)`` (``a_y / (g cos
  pitch) = sin(roll)``), linear in the rest and so unbiased in the mean; the filter's innovation
  is taken through ``sin`` (an extended Kalman filter with ``H = cos(angle)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ModelError, ParameterError
from .robot import GRAVITY, SIDES, RobotModel, rpy_to_matrix
from .types import References


class EstimationError(ModelError):
    """Input that no estimate can be made from (non-finite, wrong shape)."""


@dataclass(frozen=True)
class KalmanConfig:
    """Noise model of the attitude filter (per axis: state = angle, gyro bias)."""

    gyro_noise: float = 0.01  # rad/s, white noise on the gyro
    bias_walk: float = 1e-5  # rad/s per sqrt(s), gyro bias random walk
    accel_angle_noise: float = 0.03  # rad, accelerometer tilt after removing the commanded accel
    tilt_measurement: str = "direction"  # or "gravity": see the module's docstring

    def __post_init__(self) -> None:
        if self.tilt_measurement not in TILT_MEASUREMENTS:
            raise ParameterError(f"kalman.tilt_measurement: unknown model "
                                 f"'{self.tilt_measurement}' ({', '.join(TILT_MEASUREMENTS)})")


TILT_MEASUREMENTS = ("direction", "gravity")

# the judge's own filter trusts the gyro longer (a time constant of about 30 s): walking
# accelerations must not look like a posture error, and over 30 s only an unbiased tilt keeps the
# estimate on the true posture (with ``direction``, a 2.8 km/h walk was judged by posture after
# 33-35 s on a drift of the estimate alone). The stabilizer's filter is a feedback filter, tuned
# with ``direction``.
JUDGE_KALMAN = KalmanConfig(accel_angle_noise=0.3, tilt_measurement="gravity")


def _tilt_direction(ax: float, ay: float, az: float) -> tuple[float, float]:
    """(roll, pitch) of the specific force's direction, rad (exact for a body at rest)."""
    return math.atan2(ay, az), math.atan2(-ax, math.hypot(ay, az))


class AttitudeKalmanFilter:
    """Roll and pitch from gyro + accelerometer: two 2-state Kalman filters (angle, bias)."""

    def __init__(self, config: KalmanConfig | None = None) -> None:
        self.config = config or KalmanConfig()
        self.angle = np.zeros(2)  # roll, pitch (rad)
        self.bias = np.zeros(2)  # gyro bias about x, y (rad/s)
        self.yaw = 0.0
        # covariance (P00, P01, P11) per axis
        self._p = [(1e-4, 0.0, 1e-6), (1e-4, 0.0, 1e-6)]
        self.initialised = False
        self._last_sample: tuple[float, ...] | None = None
        self.repeated = 0  # samples ignored because they repeated the previous one
        self._noise_dt: float | None = None  # dt of the cached (Q_angle, Q_bias, R)
        self._noise: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._linear_tilt = self.config.tilt_measurement == "gravity"

    def reset(self, roll_pitch: np.ndarray, variance: float = 1e-8) -> None:
        """Start from a known attitude (rad) with the given angle variance (rad^2)."""
        self.angle = np.asarray(roll_pitch, dtype=float).copy()
        self._p = [(variance, 0.0, 1e-8), (variance, 0.0, 1e-8)]
        self.initialised = True

    def update(
        self,
        gyro: np.ndarray,
        accel: np.ndarray,
        dt: float,
        body_acc_world: np.ndarray | None = None,
    ) -> np.ndarray:
        """Fuse one IMU sample taken ``dt`` s after the previous one; returns (roll, pitch)."""
        # tolist: plain floats at once (this runs twice per 1 ms step)
        gx, gy, gz = gyro.tolist() if isinstance(gyro, np.ndarray) else (float(v) for v in gyro)
        ax, ay, az = (accel.tolist() if isinstance(accel, np.ndarray)
                      else (float(v) for v in accel))
        # a finite sum means finite terms; a non-finite one (or an overflow) is looked at closely
        if not math.isfinite(gx + gy + gz + ax + ay + az) and not all(
            math.isfinite(v) for v in (gx, gy, gz, ax, ay, az)
        ):
            raise EstimationError("IMU sample is not finite")
        if not dt > 0.0:
            raise EstimationError(f"IMU dt must be > 0, got {dt}")
        sample = (gx, gy, gz, ax, ay, az)
        if sample == self._last_sample:
            # a bit-identical sample is a frozen or repeated sensor, not news: integrating its
            # gyro would drift the estimate (the judge's SensorMonitor reports the fault)
            self.repeated += 1
            return self.angle.copy()
        self._last_sample = sample
        roll, pitch = self.angle.tolist()
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        if body_acc_world is not None:
            # remove the commanded acceleration rotated into the body frame: R^T a, with
            # R = Ry(pitch) Rx(roll) (yaw does not change the tilt)
            bx, by, bz = (body_acc_world.tolist() if isinstance(body_acc_world, np.ndarray)
                          else (float(v) for v in body_acc_world))
            ax -= cp * bx - sp * bz
            ay -= sp * sr * bx + cr * by + cp * sr * bz
            az -= sp * cr * bx - sr * by + cp * cr * bz
        if not self.initialised:
            roll, pitch = _tilt_direction(ax, ay, az)
            self.reset(np.array([roll, pitch]), 1e-4)
            cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        if self._linear_tilt:
            # sin(roll) cos(pitch) = a_y / g and sin(pitch) = -a_x / g (see the docstring)
            sines = (ay / (GRAVITY * cp), -ax / GRAVITY)
        else:
            measured = _tilt_direction(ax, ay, az)
        # Euler-angle rates from the body rates (roll-pitch rows of E^-1 w)
        tp = sp / cp
        rates = (gx + sr * tp * gy + cr * tp * gz, cr * gy - sr * gz)
        self.yaw += (sr * gy + cr * gz) / cp * dt
        if dt != self._noise_dt:  # the noise terms depend on dt only: computed once
            c = self.config
            self._noise = ((c.gyro_noise * dt) ** 2, c.bias_walk**2 * dt, c.accel_angle_noise**2)
            self._noise_dt = dt
        q_angle, q_bias, r = self._noise
        angles = self.angle.tolist()
        biases = self.bias.tolist()
        for i in range(2):
            # predict: angle += (rate - bias) dt ; P = F P F^T + Q with F = [[1, -dt], [0, 1]]
            p00, p01, p11 = self._p[i]
            angle = angles[i] + (rates[i] - biases[i]) * dt
            p00 = p00 - dt * (2.0 * p01) + dt * dt * p11 + q_angle
            p01 = p01 - dt * p11
            p11 = p11 + q_bias
            # update with the accelerometer tilt
            s = p00 + r
            k0, k1 = p00 / s, p01 / s
            if self._linear_tilt:
                innovation = (sines[i] - math.sin(angle)) / math.cos(angle)
            else:
                innovation = measured[i] - angle
            angles[i] = angle + k0 * innovation
            biases[i] += k1 * innovation
            self._p[i] = (p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01)
        # written in place: holders of ``angle`` (the units, the judge) see the new estimate
        self.angle[0], self.angle[1] = angles
        self.bias[0], self.bias[1] = biases
        return self.angle.copy()


MIN_ZMP_LOAD = 1.0
"""N: below this total normal force no foot is loaded (airborne, or a dead sensor): no ZMP."""


def zmp_from_feet(
    cops_world: dict[str, np.ndarray | None],
    normal_forces: dict[str, float],
    min_load: float = MIN_ZMP_LOAD,
) -> np.ndarray | None:
    """Whole-robot ZMP (x, y): the normal-force-weighted mean of the CoPs of the feet that have
    one and push on the floor (normal force > 0); None when their total is <= ``min_load`` N."""
    # on plain floats (a 2-vector's numpy operations cost more than the arithmetic)
    loaded = [(normal_forces[s], cop[:2].tolist()) for s, cop in cops_world.items()
              if cop is not None and normal_forces[s] > 0.0]
    total = sum(f for f, _ in loaded)
    if total <= min_load:
        return None
    return np.array([sum(f * p[i] for f, p in loaded) / total for i in range(2)])


class SensorMonitor:
    """Invalid or stale sensor data, once per 5 ms tick: the judge's "sensor" source.

    Invalid: any NaN/Inf in the IMU, F/T or encoder sample. Stale ("disconnection"): no new
    sample (the stamp did not advance), or a bit-identical sample, for ``stale_ticks`` ticks in a
    row. Noise makes two real samples differ, so an identical one is a frozen sensor.
    """

    def __init__(self, stale_ticks: int) -> None:
        if stale_ticks < 1:
            raise ValueError("stale_ticks must be >= 1")
        self.stale_ticks = stale_ticks
        self._last: dict[str, tuple[float, bytes]] = {}
        self._same: dict[str, int] = {}
        self.faults: dict[str, str] = {}
        self.reason: str | None = None

    def check(self, samples: dict[str, tuple[float, np.ndarray]]) -> bool:
        """``samples`` maps a stream name to (stamp, values). True when a fault is seen now;
        ``faults`` then names each faulty stream and why."""
        faults: dict[str, str] = {}
        for name, (stamp, values) in samples.items():
            values = np.asarray(values, dtype=float)
            # a finite sum means finite values (the full test only when not: NaN, Inf, overflow)
            if not (math.isfinite(stamp) and (math.isfinite(sum(values.ravel().tolist()))
                                              or bool(np.all(np.isfinite(values))))):
                faults[name] = "non-finite data"
                continue
            key = values.tobytes()
            last = self._last.get(name)
            if last is not None and (stamp <= last[0] or key == last[1]):
                self._same[name] = self._same.get(name, 0) + 1
            else:
                self._same[name] = 0
            self._last[name] = (stamp, key)
            if self._same[name] >= self.stale_ticks:
                faults[name] = f"stale for {self._same[name]} ticks"
        self.faults = faults
        self.reason = next((f"{n}: {r}" for n, r in faults.items()), None)
        return bool(faults)


class SlipObserver:
    """Slip observer: the speed at which the two loaded soles move apart or together, m/s.

    With both feet on the floor neither should move; the sole-to-sole vector measured through
    the legs (encoders + body attitude) then stays constant whatever the body does. A sliding
    foot changes it. Landing errors do not count (only the change within double support does).
    """

    def __init__(
        self, robot: RobotModel, dt: float, min_force: float, settle_time: float = 0.03
    ) -> None:
        self.robot = robot
        self.dt = dt
        self.min_force = min_force
        self.settle_ticks = int(round(settle_time / dt))  # a landing foot still settles
        self._last: np.ndarray | None = None
        self._loaded_ticks = 0
        self.speed = 0.0

    def update(
        self,
        joints: np.ndarray,
        attitude: np.ndarray,
        yaw: float,
        normal_forces: dict[str, float],
    ) -> float | None:
        """Relative sole speed this tick, or None when a foot is not loaded or a reading is
        not finite (the sensor monitor reports that; the observer starts over)."""
        # (Python sums of plain floats: two numpy reductions cost more than this whole test)
        finite = math.isfinite(sum(np.asarray(joints, dtype=float).tolist())
                               + sum(np.asarray(attitude, dtype=float).tolist()) + yaw
                               + sum(normal_forces.values()))
        if not finite or min(normal_forces.values()) < self.min_force:
            self._last = None
            self._loaded_ticks = 0
            return None
        self._loaded_ticks += 1
        rot = rpy_to_matrix(np.array([attitude[0], attitude[1], yaw]))
        robot = self.robot
        robot.forward(robot.configuration(np.zeros(3), rot, joints))
        vector = (robot.sole_pose("left")[0] - robot.sole_pose("right")[0])[:2]
        speed = None
        if self._last is not None and self._loaded_ticks > self.settle_ticks:
            d = vector - self._last
            speed = float(math.hypot(d[0], d[1])) / self.dt
        self._last = vector
        self.speed = speed or 0.0
        return speed


class CoMEstimator:
    """The actual CoM from the encoders and the body attitude, in the frame of the reference
    support: the robot's kinematics with the body at the origin, shifted so that the soles the
    reference stands on (both in double support) are where the reference puts them; its
    velocity (x, y) through a first-order low-pass. Shared by the stabilizer (its CoM and ZMP
    feedback) and the judge (the measured capture point).

    ``steady_anchors``: the velocity of a tick whose support feet changed (a touchdown, a
    lift-off) is taken with the previous tick's feet, so that the landing foot's offset from
    its reference does not show as a jump of the CoM (measured: a 0.1 m spike of the capture
    point at every touchdown at 2.8 km/h without it). The stabilizer keeps the plain form.
    """

    def __init__(self, robot: RobotModel, steady_anchors: bool = False) -> None:
        self.robot = robot
        self.steady_anchors = steady_anchors
        self._prev: np.ndarray | None = None
        self._prev_anchors: list[str] | None = None
        self.velocity = np.zeros(2)  # m/s, filtered

    def reset(self) -> None:
        """Forget the last estimate: the next :meth:`update` starts afresh, at rest."""
        self._prev = None
        self._prev_anchors = None
        self.velocity = np.zeros(2)

    def update(self, ref: References, attitude: np.ndarray, joints: np.ndarray, dt: float,
               cutoff: float) -> tuple[np.ndarray, np.ndarray, dict[str, tuple[np.ndarray,
                                                                                 np.ndarray]]]:
        """(CoM (3,), the shift of the kinematics onto the reference support (3,), each sole's
        (position, rotation) before the shift) for body (roll, pitch) ``attitude`` and the
        joint angles; the velocity filter (``cutoff`` Hz) steps by ``dt`` s."""
        robot = self.robot
        body_rot = rpy_to_matrix(np.array([attitude[0], attitude[1], ref.body_rpy[2]]))
        q = robot.configuration(np.zeros(3), body_rot, joints)
        robot.forward(q)
        soles_b = {s: robot.sole_pose(s) for s in SIDES}
        com_b = robot.com_after_forward()
        anchors = [ref.support] if ref.support is not None else list(SIDES)
        # on plain floats: the same sums (from 0, in anchor order), differences and quotients
        # as on the 3-vectors, without an array per step
        n_a = len(anchors)
        ref_pts = [ref.soles[s].tolist() for s in anchors]
        act_pts = [soles_b[s][0].tolist() for s in anchors]
        shift_l = [sum(p[i] for p in ref_pts) / n_a - sum(p[i] for p in act_pts) / n_a
                   for i in range(3)]
        shift = np.array(shift_l)
        act_l = [v + d for v, d in zip(com_b.tolist(), shift_l, strict=True)]
        act_com = np.array(act_l)
        if self._prev is None:
            self._prev = act_com.copy()
        moved = act_l
        prev_anchors = self._prev_anchors
        if self.steady_anchors and prev_anchors is not None and prev_anchors != anchors:
            n_p = len(prev_anchors)
            ref_p = [ref.soles[s].tolist() for s in prev_anchors]
            act_p = [soles_b[s][0].tolist() for s in prev_anchors]
            moved = [v + sum(p[i] for p in ref_p) / n_p - sum(p[i] for p in act_p) / n_p
                     for i, v in enumerate(com_b.tolist())]
        self._prev_anchors = anchors
        prev_x, prev_y = self._prev[:2].tolist()
        alpha = dt / (dt + 1.0 / (2.0 * np.pi * cutoff))
        vel_x, vel_y = self.velocity.tolist()
        vel_x += alpha * ((moved[0] - prev_x) / dt - vel_x)
        vel_y += alpha * ((moved[1] - prev_y) / dt - vel_y)
        self.velocity[0], self.velocity[1] = vel_x, vel_y
        self._prev = act_com.copy()
        return act_com, shift, soles_b
