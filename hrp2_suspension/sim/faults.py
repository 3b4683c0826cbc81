"""Fault injection (``--fault KIND --fault-at S [--fault-duration S]``).

Three families, each injected where it happens on a real robot:

* sensor faults, by the simulated hardware (:class:`SensorFaults`, owned by the plant, so the
  one-process loop and the ``mujoco_bridge`` node inject the same thing);
* reference faults, by the pattern generator's output (the node drops or delays its messages;
  the one-process loop hands the Motion Suspension System no reference for those ticks);
* node deaths, by the graph runner (SIGKILL of one process at sim time ``fault_at``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import ScenarioError
from ..core.types import FootWrench, SensorReading

# kind -> (what it does, default duration in s (None: until the end), judge source expected)
FAULTS: dict[str, tuple[str, float | None, str | None]] = {
    "imu_freeze": ("the IMU repeats its last sample", None, "sensor"),
    "imu_dropout": ("the IMU sends no messages", None, "sensor"),
    "imu_nan": ("NaN in the IMU's gyro and accelerometer", 0.1, "sensor"),
    "imu_inf": ("+Inf in the IMU's accelerometer", 0.1, "sensor"),
    "joint_nan": ("NaN in one joint's encoder reading (RLEG_KNEE)", 0.1, "sensor"),
    "joint_inf": ("+Inf in one joint's encoder velocity (RLEG_KNEE)", 0.1, "sensor"),
    "wrench_nan": ("NaN in the right foot's F/T force", 0.1, "sensor"),
    "wrench_inf": ("+Inf in the right foot's vertical F/T force", 0.1, "sensor"),
    "ft_dead": ("the right foot's F/T sensor reads exactly zero", None, "sensor"),
    "ref_drop": ("the pattern generator's references are lost", 0.05, "reference"),
    "ref_delay": ("the pattern generator's references arrive --fault-delay s late", None,
                  "reference"),
    "kill_pattern_generator": ("SIGKILL of pattern_generator", None, "reference"),
    # no judge can stop the robot without its stabilizer or servo: the watchdogs downstream
    # must act (the servo holds its last command; the bridge's damped hold)
    "kill_motion_suspension": ("SIGKILL of motion_suspension", None, None),
    "kill_stabilizer": ("SIGKILL of stabilizer", None, None),
    "kill_joint_servo": ("SIGKILL of joint_servo", None, None),
}
SENSOR_FAULTS = ("imu_freeze", "imu_dropout", "imu_nan", "imu_inf", "joint_nan", "joint_inf",
                 "wrench_nan", "wrench_inf", "ft_dead")
REFERENCE_FAULTS = ("ref_drop", "ref_delay")
KILL_FAULTS = tuple(k for k in FAULTS if k.startswith("kill_"))
FAULTY_JOINT = 3  # the right knee: the 4th joint of the right leg (hip to ankle)


class FaultError(ScenarioError):
    """A fault that cannot be injected as asked (reported to the user, exit 2)."""


@dataclass(frozen=True)
class FaultSpec:
    """One injected fault: ``kind`` from ``t`` (s) for ``duration`` s (None: to the end)."""

    kind: str
    t: float
    duration: float | None = None
    delay: float = 0.05  # s, ref_delay only

    def __post_init__(self) -> None:
        if self.kind not in FAULTS:
            raise FaultError(f"unknown fault '{self.kind}'; choose one of: {', '.join(FAULTS)}")
        if not (math.isfinite(self.t) and self.t >= 0.0):
            raise FaultError(f"--fault-at must be a time >= 0 s, got {self.t}")
        if self.duration is not None and not (math.isfinite(self.duration)
                                              and self.duration > 0.0):
            raise FaultError(f"--fault-duration must be > 0 s, got {self.duration}")
        if not (math.isfinite(self.delay) and 0.0 < self.delay <= 10.0):
            raise FaultError(f"--fault-delay must be in (0, 10] s, got {self.delay}")

    @classmethod
    def make(cls, kind: str, t: float, duration: float | None = None,
             delay: float | None = None) -> FaultSpec:
        """With the kind's default duration when none is given."""
        if kind not in FAULTS:
            raise FaultError(f"unknown fault '{kind}'; choose one of: {', '.join(FAULTS)}")
        return cls(kind, t, FAULTS[kind][1] if duration is None else duration,
                   0.05 if delay is None else delay)

    @property
    def expected_source(self) -> str | None:
        """The judge source this fault must be suspended by (None: the judge cannot see it)."""
        return FAULTS[self.kind][2]

    def active(self, t: float) -> bool:
        """The fault acts at time t (s)."""
        end = math.inf if self.duration is None else self.t + self.duration
        return self.t - 1e-9 <= t < end - 1e-9


class SensorFaults:
    """What the hardware reports with a sensor fault: applied to every reading before anything
    sees it. ``dropped`` names the streams that send no message for this reading; the reading
    then carries their last sent sample (what a consumer that keeps the latest would hold)."""

    def __init__(self, fault: FaultSpec | None) -> None:
        self.fault = fault if fault is not None and fault.kind in SENSOR_FAULTS else None
        self._last_imu: tuple[np.ndarray, np.ndarray, float] | None = None
        self.dropped: set[str] = set()
        self.injected = 0  # readings altered
        self.clean: SensorReading | None = None  # the last reading as the sensors measured it

    def apply(self, reading: SensorReading) -> SensorReading:
        f = self.fault
        self.clean = reading
        if f is None:  # every 1 ms of every run: nothing to keep
            return reading
        self.dropped = set()
        if not f.active(reading.t):
            self._last_imu = (reading.gyro.copy(), reading.accel.copy(), reading.t)
            return reading
        self.injected += 1
        gyro, accel = reading.gyro.copy(), reading.accel.copy()
        pos, vel = reading.joint_pos.copy(), reading.joint_vel.copy()
        wrenches = dict(reading.wrenches)
        kind = f.kind
        if kind in ("imu_freeze", "imu_dropout") and self._last_imu is not None:
            gyro, accel = self._last_imu[0].copy(), self._last_imu[1].copy()
            if kind == "imu_dropout":
                self.dropped = {"imu"}
        elif kind == "imu_nan":
            gyro[:], accel[:] = np.nan, np.nan
        elif kind == "imu_inf":
            accel[2] = np.inf
        elif kind == "joint_nan":
            pos[FAULTY_JOINT] = np.nan
        elif kind == "joint_inf":
            vel[FAULTY_JOINT] = np.inf
        elif kind == "wrench_nan":
            w = wrenches["right"]
            wrenches["right"] = FootWrench(np.full(3, np.nan), w.torque.copy())
        elif kind == "wrench_inf":
            w = wrenches["right"]
            wrenches["right"] = FootWrench(np.array([w.force[0], w.force[1], np.inf]),
                                           w.torque.copy())
        elif kind == "ft_dead":
            wrenches["right"] = FootWrench(np.zeros(3), np.zeros(3))
        if kind not in ("imu_freeze", "imu_dropout"):
            self._last_imu = (gyro.copy(), accel.copy(), reading.t)
        return SensorReading(t=reading.t, joint_pos=pos, joint_vel=vel,
                             gyro=gyro, accel=accel, wrenches=wrenches)
