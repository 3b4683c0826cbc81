"""State estimation: attitude Kalman filter, foot centre of pressure, whole-robot ZMP."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrp2_suspension.core.estimation import (
    AttitudeKalmanFilter,
    EstimationError,
    KalmanConfig,
    zmp_from_feet,
)
from hrp2_suspension.core.robot import GRAVITY, rpy_to_matrix, sole_cop

DT = 0.001


def _specific_force(roll: float, pitch: float, acc_world=(0.0, 0.0, 0.0)) -> np.ndarray:
    """What a resting (or accelerating) accelerometer reads in a body tilted by roll, pitch."""
    rot = rpy_to_matrix(np.array([roll, pitch, 0.0]))
    return rot.T @ (np.asarray(acc_world) + np.array([0.0, 0.0, GRAVITY]))


def _dither(k: int) -> np.ndarray:
    """A 1e-12 m/s^2 wobble: a real IMU never repeats a sample bit for bit, and the filter
    ignores one that does (a frozen sensor)."""
    return np.array([1e-12 if k % 2 else -1e-12, 0.0, 0.0])


def test_first_sample_initialises_from_accelerometer() -> None:
    kf = AttitudeKalmanFilter()
    assert not kf.initialised
    angle = kf.update(np.zeros(3), _specific_force(0.1, -0.2), DT)
    assert kf.initialised
    np.testing.assert_allclose(angle, [0.1, -0.2], atol=1e-9)


def test_converges_to_constant_tilt_from_accelerometer() -> None:
    kf = AttitudeKalmanFilter()
    kf.update(np.zeros(3), _specific_force(0.0, 0.0), DT)  # initialised level
    np.testing.assert_allclose(kf.angle, 0.0, atol=1e-12)
    accel = _specific_force(0.1, -0.05)  # then the body is tilted
    errors = []
    for k in range(3000):
        angle = kf.update(np.zeros(3), accel + _dither(k), DT)
        errors.append(np.max(np.abs(angle - [0.1, -0.05])))
    assert errors[0] > 0.04  # it does not jump: the measurement is filtered
    assert errors[300] < 0.5 * errors[0]
    assert errors[-1] < 2e-3
    # monotone approach on this noiseless input (no sign error, no oscillation)
    assert all(b <= a + 1e-12 for a, b in zip(errors[:500], errors[1:500], strict=False))


def test_integrates_gyro_rates() -> None:
    # accelerometer all but ignored: the angle must come from the gyro
    kf = AttitudeKalmanFilter(KalmanConfig(accel_angle_noise=1e4))
    kf.reset(np.zeros(2))
    upright = _specific_force(0.0, 0.0)
    for k in range(1000):  # 1 s at 0.2 rad/s about x
        kf.update(np.array([0.2, 0.0, 0.0]), upright + _dither(k), DT)
    assert kf.angle[0] == pytest.approx(0.2, abs=2e-3)
    assert kf.angle[1] == pytest.approx(0.0, abs=1e-6)
    for k in range(500):  # then 0.5 s at -0.3 rad/s about y
        kf.update(np.array([0.0, -0.3, 0.0]), upright + _dither(k), DT)
    assert kf.angle[1] == pytest.approx(-0.3 * 0.5 * math.cos(0.2), abs=3e-3)


def test_tracks_rotation_with_consistent_sensors() -> None:
    kf = AttitudeKalmanFilter()
    worst = 0.0
    for k in range(4000):
        t = k * DT
        roll = 0.1 * math.sin(2 * math.pi * 0.5 * t)
        roll_rate = 0.1 * 2 * math.pi * 0.5 * math.cos(2 * math.pi * 0.5 * t)
        angle = kf.update(np.array([roll_rate, 0.0, 0.0]), _specific_force(roll, 0.0), DT)
        worst = max(worst, abs(angle[0] - roll))
    assert worst < 2e-3


def test_estimates_constant_gyro_bias() -> None:
    kf = AttitudeKalmanFilter()
    bias = np.array([0.02, -0.01, 0.0])
    accel = _specific_force(0.0, 0.1)  # at rest, pitched (rates map 1:1 to Euler rates)
    errors = []
    for k in range(1, 60001):  # 60 s at rest: the bias is a slow state by design
        kf.update(bias, accel + _dither(k), DT)
        if k % 10000 == 0:
            errors.append(float(np.max(np.abs(kf.bias - bias[:2]) / np.abs(bias[:2]))))
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False)), errors
    assert errors[-1] < 0.15, errors
    # with the bias learnt the angle is back on the accelerometer's
    np.testing.assert_allclose(kf.angle, [0.0, 0.1], atol=8e-3)
    assert np.all(np.sign(kf.bias) == np.sign(bias[:2]))


def test_removes_commanded_body_acceleration() -> None:
    acc = np.array([1.5, -0.8, 0.0])
    accel = _specific_force(0.05, 0.08, acc)
    compensated, raw = AttitudeKalmanFilter(), AttitudeKalmanFilter()
    for kf in (compensated, raw):
        kf.reset(np.array([0.05, 0.08]))
    for k in range(3000):
        compensated.update(np.zeros(3), accel + _dither(k), DT, body_acc_world=acc)
        raw.update(np.zeros(3), accel + _dither(k), DT)
    np.testing.assert_allclose(compensated.angle, [0.05, 0.08], atol=1e-3)
    assert np.max(np.abs(raw.angle - [0.05, 0.08])) > 0.05


def _heel_strikes(k: int) -> np.ndarray:
    """A zero-mean world acceleration the pattern did not command, its forward and vertical parts
    correlated as at a heel strike (braking while pushed up): 3 m/s^2 back and up for 40 ms
    of every 400, the rest of the period the opposite at a ninth of it."""
    a = 3.0 if k % 400 < 40 else -3.0 / 9.0
    return np.array([-a, 0.0, a])


@pytest.mark.parametrize(
    ("model", "unbiased"), [("gravity", True), ("direction", False)],
)
def test_tilt_measurement_bias_under_correlated_accelerations(model: str, unbiased: bool) -> None:
    """The unmodelled acceleration adds to the specific force: ``gravity`` (linear in it) keeps
    the mean tilt, ``direction`` (the vector's angle) is biased by the forward-vertical
    correlation."""
    roll, pitch = 0.02, 0.01
    kf = AttitudeKalmanFilter(KalmanConfig(accel_angle_noise=0.03, tilt_measurement=model))
    kf.reset(np.array([roll, pitch]))
    errors = []
    for k in range(20000):
        kf.update(np.zeros(3), _specific_force(roll, pitch, _heel_strikes(k)) + _dither(k), DT)
        if k >= 10000:
            errors.append(kf.angle - [roll, pitch])
    bias = np.mean(errors, axis=0)
    if unbiased:
        assert np.max(np.abs(bias)) < 5e-4
    else:
        assert bias[1] < -5e-3  # pitch: about E[dx dz] / g^2 = -1.0 / 96
    assert abs(bias[0]) < 5e-4  # roll: nothing lateral here, either model


def test_unknown_tilt_measurement_is_refused() -> None:
    with pytest.raises(ValueError, match="kalman.tilt_measurement"):
        KalmanConfig(tilt_measurement="atan")


@pytest.mark.parametrize(
    ("gyro", "accel", "dt"),
    [
        ([np.nan, 0.0, 0.0], [0.0, 0.0, 9.81], DT),
        ([0.0, 0.0, 0.0], [0.0, np.inf, 9.81], DT),
        ([0.0, 0.0, 0.0], [0.0, 0.0, np.nan], DT),
        ([0.01, 0.0, 0.0], [0.0, 0.0, 9.81], 0.0),
        ([0.01, 0.0, 0.0], [0.0, 0.0, 9.81], -DT),
        ([0.01, 0.0, 0.0], [0.0, 0.0, 9.81], math.nan),
    ],
)
def test_rejects_bad_input(gyro, accel, dt) -> None:
    kf = AttitudeKalmanFilter()
    kf.update(np.zeros(3), _specific_force(0.0, 0.0), DT)
    before = (kf.angle.copy(), kf.bias.copy())
    with pytest.raises(EstimationError):
        kf.update(np.array(gyro), np.array(accel), dt)
    # the estimate is untouched by a rejected sample
    np.testing.assert_array_equal(kf.angle, before[0])
    np.testing.assert_array_equal(kf.bias, before[1])
    assert issubclass(EstimationError, ValueError)


def test_repeated_sample_is_ignored() -> None:
    kf = AttitudeKalmanFilter()
    gyro, accel = np.array([0.3, 0.0, 0.0]), _specific_force(0.05, 0.0)
    kf.update(gyro, accel, DT)
    angle = kf.update(gyro, accel + _dither(1), DT)
    # a frozen sensor repeating the last sample bit for bit does not move the estimate
    for _ in range(100):
        np.testing.assert_array_equal(kf.update(gyro, accel + _dither(1), DT), angle)
    assert kf.repeated == 100
    assert kf.update(gyro, accel, DT)[0] > angle[0]  # a new sample is integrated again


@pytest.mark.parametrize("dt", [0.0, -DT, math.nan])
def test_rejects_bad_dt_even_for_repeated_sample(dt) -> None:
    kf = AttitudeKalmanFilter()
    sample = (np.zeros(3), _specific_force(0.0, 0.0))
    kf.update(*sample, DT)
    with pytest.raises(EstimationError):
        kf.update(*sample, dt)


def _wrench_of_point_force(force: np.ndarray, cop: np.ndarray, depth: float):
    """Torque about a sensor ``depth`` m above the sole of a force applied at ``cop`` on it."""
    lever = np.array([cop[0], cop[1], -depth])
    return np.asarray(force, dtype=float), np.cross(lever, force)


@pytest.mark.parametrize(
    ("force", "cop"),
    [
        ([0.0, 0.0, 500.0], [0.0, 0.0]),
        ([0.0, 0.0, 300.0], [0.05, -0.02]),
        ([20.0, -15.0, 400.0], [-0.08, 0.03]),
        ([-40.0, 30.0, 250.0], [0.11, 0.06]),
    ],
)
def test_foot_cop_recovers_point_of_application(force, cop) -> None:
    depth = 0.105
    f, tau = _wrench_of_point_force(np.array(force), np.array(cop), depth)
    np.testing.assert_allclose(sole_cop(f, tau, (0.0, 0.0, depth)), cop, atol=1e-12)


def test_foot_cop_unloaded() -> None:
    assert sole_cop(np.array([0.0, 0.0, 0.5]), np.array([1.0, 1.0, 0.0]), (0, 0, 0.105)) is None
    assert sole_cop(np.array([5.0, 0.0, -100.0]), np.zeros(3), (0.0, 0.0, 0.105)) is None


def test_zmp_from_feet_weighted_mean() -> None:
    cops = {"right": np.array([0.1, -0.06, 0.0]), "left": np.array([0.3, 0.06, 0.0])}
    zmp = zmp_from_feet(cops, {"right": 300.0, "left": 100.0})
    np.testing.assert_allclose(zmp, [0.15, -0.03], atol=1e-12)
    # a foot pulling off the floor (or without a CoP): the other foot's CoP
    np.testing.assert_allclose(zmp_from_feet(cops, {"right": -5.0, "left": 200.0}), [0.3, 0.06])
    np.testing.assert_allclose(
        zmp_from_feet({"right": None, "left": cops["left"]}, {"right": 300.0, "left": 200.0}),
        [0.3, 0.06],
    )
    assert zmp_from_feet(cops, {"right": 0.0, "left": 1.0}) is None  # MIN_ZMP_LOAD
    assert zmp_from_feet(cops, {"right": 30.0, "left": 10.0}, min_load=50.0) is None
    assert zmp_from_feet({"right": None, "left": None}, {"right": 300.0, "left": 300.0}) is None
