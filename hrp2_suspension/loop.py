"""One-process closed loop: the same core objects the node graph wires, in one Python loop.

Per 1 ms physics step: sensors -> attitude filter -> joint servo -> MuJoCo. Every 5th step:
Pattern Generator -> Motion Suspension System -> Stabilizer -> new joint command.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .core.estimation import AttitudeKalmanFilter, KalmanConfig, foot_cop
from .core.fall import FallState, fall_reason, tilt_of
from .core.gait import GaitParameters, default_gait
from .core.geometry import convex_hull, signed_distance, sole_corners
from .core.pattern import PatternConfig, PatternGenerator
from .core.robot import SIDES, RobotModel
from .core.servo import JointServo, ServoConfig
from .core.stabilizer import Stabilizer, StabilizerConfig
from .core.types import References
from .sim.hardware import MujocoRobot, SensorNoise, TerrainBox


class ConfigurationError(ValueError):
    """Settings that cannot run (bad values, periods that do not divide)."""


@dataclass
class Settings:
    """Every block's configuration (defaults match config/*.yaml)."""

    pattern: PatternConfig = field(default_factory=PatternConfig)
    stabilizer: StabilizerConfig = field(default_factory=StabilizerConfig)
    servo: ServoConfig = field(default_factory=ServoConfig.nominal)
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    physics_dt: float = 0.001


@dataclass
class RunSpec:
    """What to run: a scenario at a speed for a duration, seeded."""

    scenario: str = "walk"
    speed_kmh: float = 1.35
    duration: float = 20.0
    seed: int = 0
    noise: bool = True
    step_period: float | None = None
    ds_ratio: float | None = None
    stand_time: float = 3.0
    step_height: float = 0.04
    swing_margin: float = 0.1
    zmp_offset_x: float = -0.015
    terrain: tuple[TerrainBox, ...] = ()
    floor_height: float = 0.0


@dataclass
class Log:
    """Time series at the 5 ms control rate (ground truth and what the controllers saw)."""

    t: list[float] = field(default_factory=list)
    com: list[np.ndarray] = field(default_factory=list)
    com_ref: list[np.ndarray] = field(default_factory=list)
    zmp_ref: list[np.ndarray] = field(default_factory=list)
    zmp: list[np.ndarray] = field(default_factory=list)  # measured (F/T) ZMP, nan when airborne
    zmp_margin: list[float] = field(default_factory=list)
    attitude: list[np.ndarray] = field(default_factory=list)  # estimated roll, pitch
    tilt: list[float] = field(default_factory=list)
    phase: list[str] = field(default_factory=list)
    contacts: list[tuple[str, ...]] = field(default_factory=list)
    touchdowns: list[tuple[float, str, np.ndarray, float]] = field(default_factory=list)


class ClosedLoop:
    """Build every block for a :class:`RunSpec` and run it."""

    def __init__(self, spec: RunSpec, settings: Settings | None = None) -> None:
        self.spec = spec
        self.settings = settings or Settings()
        s = self.settings
        ratio = s.pattern.dt / s.physics_dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigurationError(
                f"pattern dt {s.pattern.dt} s is not a whole multiple of physics dt "
                f"{s.physics_dt} s"
            )
        if abs(s.servo.dt - s.physics_dt) > 1e-12:
            raise ConfigurationError("the joint servo must run at the physics timestep")
        if abs(s.servo.command_period - s.pattern.dt) > 1e-12:
            raise ConfigurationError("servo command_period must equal the pattern dt")
        self.substeps = int(round(ratio))
        self.robot = RobotModel()
        period, ds_ratio = default_gait(spec.speed_kmh)
        self.gait = GaitParameters(
            speed=spec.speed_kmh / 3.6,
            step_period=spec.step_period or period,
            ds_ratio=spec.ds_ratio or ds_ratio,
            stand_time=spec.stand_time,
            step_height=spec.step_height,
            swing_margin=spec.swing_margin,
            zmp_offset_x=spec.zmp_offset_x,
            walk_until=spec.duration + 5.0,
        )
        self.pattern = PatternGenerator(self.robot, self.gait, s.pattern)
        noise = SensorNoise() if spec.noise else SensorNoise.off()
        self.hw = MujocoRobot(spec.seed, noise, spec.terrain, spec.floor_height)
        if abs(self.hw.dt - s.physics_dt) > 1e-12:
            raise ConfigurationError(f"model timestep {self.hw.dt} s != physics_dt")
        q0 = self.pattern.initial
        self.hw.set_configuration(q0[:3], np.array([q0[6], q0[3], q0[4], q0[5]]), q0[7:])
        self.servo = JointServo(s.servo, q0[7:])
        self.stabilizer = Stabilizer(self.robot, s.stabilizer)
        self.kalman = AttitudeKalmanFilter(s.kalman)
        self.nominal_waist = float(q0[2])
        self.log = Log()
        self.fell: str | None = None
        self.t_fall: float | None = None
        self.reference: References | None = None
        self._off_since: dict[str, float | None] = {s: None for s in SIDES}

    # ------------------------------------------------------------------ one control period
    def control_tick(self, sensors_joint_pos: np.ndarray, wrenches: dict) -> None:
        ref = self.pattern.tick()
        self.reference = ref
        q_cmd = self.stabilizer.step(ref, self.kalman.angle, sensors_joint_pos, wrenches)
        self.servo.set_command(q_cmd)

    def run(self) -> dict:
        spec = self.spec
        n_steps = int(round(spec.duration / self.settings.physics_dt))
        wall0 = time.perf_counter()
        sensors = self.hw.read_sensors()
        body_acc = np.zeros(3)
        for i in range(n_steps):
            if i % self.substeps == 0:
                self.control_tick(sensors.joint_pos, sensors.wrenches)
                body_acc = self.reference.body_acc
                self._record(sensors)
                if self.fell:
                    break
            tau = self.servo.step(sensors.joint_pos, sensors.joint_vel)
            self.hw.step(tau)
            sensors = self.hw.read_sensors()
            self.kalman.update(sensors.gyro, sensors.accel, self.settings.physics_dt, body_acc)
        wall = time.perf_counter() - wall0
        return self.result(wall)

    # ------------------------------------------------------------------ logging and metrics
    def _record(self, sensors) -> None:
        hw, log, g = self.hw, self.log, self.robot.geometry
        t = hw.time
        soles_in_contact, other = hw.floor_contacts()
        waist_pos, waist_rot = hw.waist_pose()
        tilt = tilt_of(waist_rot)
        reason = fall_reason(
            FallState(waist_pos[2] - self.spec.floor_height, self.nominal_waist, tilt, other)
        )
        if reason and not self.fell:
            self.fell, self.t_fall = reason, t
        # measured ZMP: F/T CoPs placed with the true sole poses
        cops, fz = {}, {}
        for side in SIDES:
            pos, rot = hw.sole_pose(side)
            w = sensors.wrenches[side]
            cop = foot_cop(w.force, w.torque, g.ankle_height)
            fz[side] = float((rot @ w.force)[2])
            cops[side] = None if cop is None else pos + rot @ np.array([cop[0], cop[1], 0.0])
        total = sum(max(fz[s], 0.0) for s in SIDES if cops[s] is not None)
        zmp = np.full(2, np.nan)
        margin = np.nan
        if total > 50.0:
            zmp = sum(max(fz[s], 0.0) * cops[s][:2] for s in SIDES if cops[s] is not None) / total
            if soles_in_contact:
                corners = []
                for side in soles_in_contact:
                    pos, rot = hw.sole_pose(side)
                    yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
                    corners.append(sole_corners(pos, yaw, g.sole_half_length, g.sole_half_width))
                margin = signed_distance(zmp, convex_hull(np.vstack(corners)))
        # touchdowns from ground-truth contact: a sole off the floor >= 50 ms, then on it
        for side in SIDES:
            if side not in soles_in_contact:
                if self._off_since[side] is None:
                    self._off_since[side] = t
            else:
                off = self._off_since[side]
                if off is not None and t - off >= 0.05:
                    pos, _ = hw.sole_pose(side)
                    log.touchdowns.append((t, side, pos, 0.0))
                self._off_since[side] = None
        ref = self.reference
        log.t.append(t)
        log.com.append(hw.com())
        log.com_ref.append(ref.com.copy())
        log.zmp_ref.append(ref.zmp.copy())
        log.zmp.append(zmp)
        log.zmp_margin.append(margin)
        log.attitude.append(self.kalman.angle.copy())
        log.tilt.append(tilt)
        log.phase.append(ref.phase.value)
        log.contacts.append(tuple(sorted(soles_in_contact)))

    def result(self, wall: float) -> dict:
        log = self.log
        com = np.array(log.com)
        margins = np.array(log.zmp_margin)
        valid = np.isfinite(margins)
        inside = float(np.mean(margins[valid] >= 0.0)) if valid.any() else 0.0
        sim_time = log.t[-1] if log.t else 0.0
        walk_time = max(0.0, sim_time - self.gait.stand_time)
        return {
            "scenario": self.spec.scenario,
            "speed_kmh": self.spec.speed_kmh,
            "seed": self.spec.seed,
            "sim_time_s": sim_time,
            "wall_time_s": wall,
            "real_time_factor": sim_time / wall if wall > 0 else None,
            "fell": self.fell is not None,
            "fall_reason": self.fell,
            "t_fall": self.t_fall,
            "distance_m": float(com[-1, 0] - com[0, 0]) if len(com) else 0.0,
            "walking_time_s": walk_time,
            "commanded_distance_m": self.gait.speed * walk_time,
            "steps": len(log.touchdowns),
            "zmp_inside_ratio": inside,
            "max_tilt_deg": float(np.rad2deg(np.max(log.tilt))) if log.tilt else 0.0,
            "suspended": False,
            "trigger": None,
            "t_disturbance": None,
            "t_judge": None,
            "t_start": None,
            "t_stopped": None,
            "steps_after_judge": None,
            "stop_distance_m": None,
            "zmp_margin_min_m": None,
            "eq13_lhs_m": None,
            "eq13_rhs_m": None,
            "eq13_satisfied": None,
            "mode": "in-process",
        }
