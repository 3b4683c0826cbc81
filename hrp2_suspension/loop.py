"""One-process closed loop: the same core objects the node graph wires, in one Python loop.

Per 1 ms physics step: sensors -> attitude filter -> joint servo -> MuJoCo. Every 5th step:
Pattern Generator -> Motion Suspension System (judge + suspension generator) -> Stabilizer -> new
joint command (Fig 3).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .core.estimation import KalmanConfig, foot_cop
from .core.fall import FallState, fall_reason, tilt_of
from .core.gait import GaitParameters, default_gait
from .core.geometry import convex_hull, signed_distance, sole_corners
from .core.judge import JudgeConfig, Source
from .core.pattern import PatternConfig, PatternGenerator
from .core.robot import SIDES, RobotModel
from .core.servo import JointServo, ServoConfig
from .core.stabilizer import StabilizerConfig
from .core.suspension import SuspensionConfig
from .core.types import References, SensorReading
from .core.units import MotionSuspensionUnit, StabilizerUnit
from .sim.hardware import MujocoRobot, SensorNoise
from .sim.scenarios import ScenarioOptions, build_scenario


class ConfigurationError(ValueError):
    """Settings that cannot run (bad values, periods that do not divide)."""


@dataclass
class Settings:
    """Every block's configuration (defaults match config/*.yaml)."""

    pattern: PatternConfig = field(default_factory=PatternConfig)
    stabilizer: StabilizerConfig = field(default_factory=StabilizerConfig)
    servo: ServoConfig = field(default_factory=ServoConfig.nominal)
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    judge: JudgeConfig = field(default_factory=JudgeConfig)
    # the judge's own filter trusts the gyro longer: walking accelerations must not look like
    # a posture error (the stabilizer's filter is tuned for feedback instead)
    judge_kalman: KalmanConfig = field(default_factory=lambda: KalmanConfig(accel_angle_noise=0.3))
    suspension: SuspensionConfig = field(default_factory=SuspensionConfig)
    physics_dt: float = 0.001
    settle_time: float = 0.5  # s the robot stands on its servos before t = 0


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
    options: ScenarioOptions = field(default_factory=ScenarioOptions)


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
    touchdowns: list[tuple[float, str, np.ndarray]] = field(default_factory=list)
    # Judge of Suspension, per tick (Fig 5)
    value: dict[str, list[float]] = field(default_factory=lambda: {s.value: [] for s in Source})
    eflag: dict[str, list[bool]] = field(default_factory=lambda: {s.value: [] for s in Source})
    count: dict[str, list[int]] = field(default_factory=lambda: {s.value: [] for s in Source})
    jflag: dict[str, list[bool]] = field(default_factory=lambda: {s.value: [] for s in Source})
    aflag: list[bool] = field(default_factory=list)
    sflag: list[bool] = field(default_factory=list)
    state: list[str] = field(default_factory=list)
    soles: list[dict[str, np.ndarray]] = field(default_factory=list)  # true sole positions
    qpos: list[np.ndarray] = field(default_factory=list)  # full MuJoCo state, for frames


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
        if abs(s.stabilizer.dt - s.pattern.dt) > 1e-12:
            raise ConfigurationError("stabilizer dt must equal the pattern dt")
        self.substeps = int(round(ratio))
        self.robot = RobotModel()
        period, ds_ratio = default_gait(spec.speed_kmh)
        self.gait = GaitParameters(
            speed=spec.speed_kmh / 3.6,
            step_period=spec.step_period or period,
            ds_ratio=spec.ds_ratio or ds_ratio,
            stand_time=spec.stand_time,
            walk_until=spec.duration + 5.0,
            step_height=spec.step_height,
            swing_margin=spec.swing_margin,
            zmp_offset_x=spec.zmp_offset_x,
        )
        self.pattern = PatternGenerator(self.robot, self.gait, s.pattern)
        self.scenario = build_scenario(spec.scenario, spec.options, self.pattern.plan,
                                       spec.duration)
        noise = SensorNoise() if spec.noise else SensorNoise.off()
        self.hw = MujocoRobot(spec.seed, noise, self.scenario.terrain,
                              self.scenario.floor_height)
        if abs(self.hw.dt - s.physics_dt) > 1e-12:
            raise ConfigurationError(f"model timestep {self.hw.dt} s != physics_dt")
        q0 = self.pattern.initial
        self.hw.set_configuration(q0[:3], np.array([q0[6], q0[3], q0[4], q0[5]]), q0[7:])
        self.servo = JointServo(s.servo, q0[7:])
        self.hw.settle(self.servo, s.settle_time)
        self.stabilizer_unit = StabilizerUnit(
            self.robot, s.stabilizer, s.kalman, s.judge.stale_ticks
        )
        self.suspension_unit = MotionSuspensionUnit(
            self.robot, s.judge, s.judge_kalman, s.suspension, self.pattern.z_c, s.pattern.dt
        )
        # short names for the blocks inside the units (benchmarks, tests, plots)
        self.stabilizer = self.stabilizer_unit.stabilizer
        self.kalman = self.stabilizer_unit.kalman
        self.judge_kalman = self.suspension_unit.kalman
        self.monitor = self.suspension_unit.monitor
        self.slip_observer = self.suspension_unit.slip
        self.suspension = self.suspension_unit.system
        self.nominal_waist = float(q0[2])
        self.log = Log()
        self.fell: str | None = None
        self.t_fall: float | None = None
        self.t_disturbance: float | None = None
        self.reference: References | None = None
        self._off_since: dict[str, float | None] = {side: None for side in SIDES}
        self._lift_pos = {side: self.hw.sole_pose(side)[0] for side in SIDES}
        self._events = sorted(self.scenario.events, key=lambda e: e.t)
        self._disturbance_ids = {self.hw.model.geom(n).id for n in self.scenario.disturbance_geoms}
        self._operator_request = False

    # ------------------------------------------------------------------ events
    def _apply_events(self, sensors: SensorReading) -> None:
        t = self.hw.time
        while self._events and self._events[0].t <= t + 1e-9:
            event = self._events.pop(0)
            if self.t_disturbance is None:
                self.t_disturbance = t
            if event.kind == "operator_stop":
                self._operator_request = True
            elif event.kind == "imu_freeze":
                self.hw.freeze_imu(sensors)
            elif event.kind == "servo_weak":
                self.servo.set_torque_limit(
                    event.joint, event.fraction * self.servo.config.torque_limit[event.joint]
                )

    # ------------------------------------------------------------------ one control period
    def control_tick(self, sensors: SensorReading) -> None:
        """One 5 ms period: Pattern Generator -> Motion Suspension System -> Stabilizer."""
        ref = self.pattern.tick()
        if self._operator_request:
            self.suspension_unit.request_stop()
            self._operator_request = False
        out, _ = self.suspension_unit.tick(
            ref,
            sensors,
            float(np.max(np.abs(self.servo.error))),
            bool(np.any(self.servo.saturated)),
        )
        self.reference = out
        self.servo.set_command(self.stabilizer_unit.tick(out, sensors))

    def run(self) -> dict:
        spec = self.spec
        n_steps = int(round(spec.duration / self.settings.physics_dt))
        wall0 = time.perf_counter()
        sensors = self.hw.read_sensors()
        dt = self.settings.physics_dt
        for i in range(n_steps):
            if self._events:
                self._apply_events(sensors)
            if i % self.substeps == 0:
                self.control_tick(sensors)
                self._record(sensors)
                if self.fell:
                    break
            tau = self.servo.step(sensors.joint_pos, sensors.joint_vel)
            self.hw.step(tau)
            sensors = self.hw.read_sensors()
            self.stabilizer_unit.on_imu(sensors.gyro, sensors.accel, dt)
            self.suspension_unit.on_imu(sensors.gyro, sensors.accel, dt)
        wall = time.perf_counter() - wall0
        return self.result(wall)

    # ------------------------------------------------------------------ logging and metrics
    def _record(self, sensors: SensorReading) -> None:
        hw, log, g = self.hw, self.log, self.robot.geometry
        t = hw.time
        soles_in_contact, other = hw.floor_contacts()
        if self.t_disturbance is None and self._disturbance_ids and self._touching_disturbance():
            self.t_disturbance = t
        waist_pos, waist_rot = hw.waist_pose()
        tilt = tilt_of(waist_rot)
        reason = fall_reason(
            FallState(waist_pos[2] - self.scenario.ground_height, self.nominal_waist, tilt, other)
        )
        if reason and not self.fell:
            self.fell, self.t_fall = reason, t
        # measured ZMP: F/T CoPs placed with the true sole poses
        poses = {side: hw.sole_pose(side) for side in SIDES}
        cops, fz = {}, {}
        for side in SIDES:
            pos, rot = poses[side]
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
                    pos, rot = poses[side]
                    yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
                    corners.append(sole_corners(pos, yaw, g.sole_half_length, g.sole_half_width))
                polygon = corners[0] if len(corners) == 1 else convex_hull(np.vstack(corners))
                margin = signed_distance(zmp, polygon)
        # steps from ground-truth contact: a sole off the floor >= 50 ms that lands >= 5 cm
        # from where it lifted (a rear foot that only rocks up and down in place is no step)
        for side in SIDES:
            if side not in soles_in_contact:
                if self._off_since[side] is None:
                    self._off_since[side] = t
            else:
                off = self._off_since[side]
                lifted = self._lift_pos[side]
                landing = poses[side][0]
                if (
                    off is not None
                    and t - off >= 0.05
                    and float(np.hypot(*(landing[:2] - lifted[:2]))) >= 0.05
                ):
                    log.touchdowns.append((t, side, landing.copy()))
                self._off_since[side] = None
                self._lift_pos[side] = landing.copy()
        ref = self.reference
        js = self.suspension.judge.state
        log.t.append(t)
        log.com.append(hw.com())
        log.com_ref.append(ref.com.copy())
        log.zmp_ref.append(ref.zmp.copy())
        log.zmp.append(zmp)
        log.zmp_margin.append(margin)
        log.attitude.append(self.judge_kalman.angle.copy())
        log.tilt.append(tilt)
        log.phase.append(ref.phase.value)
        log.contacts.append(tuple(sorted(soles_in_contact)))
        for source, st in js.sources.items():
            log.value[source.value].append(st.value)
            log.eflag[source.value].append(st.eflag)
            log.count[source.value].append(st.count)
            log.jflag[source.value].append(st.jflag)
        log.aflag.append(js.aflag)
        log.sflag.append(js.sflag)
        log.state.append(self.suspension.state.value)
        log.soles.append({side: poses[side][0].copy() for side in SIDES})
        log.qpos.append(hw.data.qpos.copy())

    def _touching_disturbance(self) -> bool:
        d = self.hw.data
        soles = self.hw.sole_geoms
        for i in range(d.ncon):
            g1, g2 = int(d.contact[i].geom1), int(d.contact[i].geom2)
            if (g1 in self._disturbance_ids and g2 in soles) or (
                g2 in self._disturbance_ids and g1 in soles
            ):
                return True
        return False

    def result(self, wall: float) -> dict:
        log = self.log
        t = np.asarray(log.t)
        com = np.asarray(log.com)
        margins = np.asarray(log.zmp_margin)
        valid = np.isfinite(margins)
        inside = float(np.mean(margins[valid] >= 0.0)) if valid.any() else 0.0
        sim_time = float(t[-1]) if len(t) else 0.0
        walk_time = max(0.0, sim_time - self.gait.stand_time)
        js = self.suspension.judge.state
        record = {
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
            "suspended": bool(js.sflag),
            "trigger": js.trigger.value if js.trigger else None,
            "t_disturbance": self.t_disturbance,
            "t_judge": js.t_judge,
            "t_start": js.t_s,
            "t_stopped": None,
            "steps_after_judge": None,
            "stop_distance_m": None,
            "zmp_margin_min_m": None,
            "eq13_lhs_m": None,
            "eq13_rhs_m": None,
            "eq13_satisfied": None,
            "state": self.suspension.state.value,
            "t_e_s": self.settings.suspension.t_e,
            "stop_strategy": self.suspension.strategy.name,
            "mode": "in-process",
        }
        if js.t_judge is not None:
            record["steps_after_judge"] = sum(1 for td in log.touchdowns if td[0] > js.t_judge)
        if js.t_s is not None and len(t):
            eq = self.suspension.eq13
            if eq is not None:
                record.update(eq13_lhs_m=eq.lhs, eq13_rhs_m=eq.rhs,
                              eq13_satisfied=bool(eq.satisfied), eq13_v_y_mps=eq.v_y)
            i_s = int(np.searchsorted(t, js.t_s))
            t_rest = rest_time(t, com, log.contacts, i_s)
            record["t_stopped"] = t_rest
            i_end = int(np.searchsorted(t, t_rest)) if t_rest is not None else len(t) - 1
            i_end = max(i_end, i_s)
            seg = margins[i_s : i_end + 1]
            seg = seg[np.isfinite(seg)]
            record["zmp_margin_min_m"] = float(seg.min()) if len(seg) else None
            if t_rest is not None:
                record["stop_distance_m"] = float(np.hypot(*(com[i_end, :2] - com[i_s, :2])))
        return record


def rest_time(
    t: np.ndarray, com: np.ndarray, contacts: list[tuple[str, ...]], start: int,
    speed: float = 0.01, hold: float = 1.0,
) -> float | None:
    """First time after index ``start`` from which the CoM speed stays below ``speed`` (m/s)
    with both soles on the floor for ``hold`` s: "at rest in double support"."""
    if len(t) < 3:
        return None
    dt = float(t[1] - t[0])
    vel = np.linalg.norm(np.diff(com[:, :2], axis=0), axis=1) / dt
    # a 50 ms moving average keeps sensor-free ground truth but ignores contact chatter
    k = max(1, int(round(0.05 / dt)))
    vel = np.convolve(vel, np.ones(k) / k, mode="same")
    still = (vel < speed) & np.array([len(c) == 2 for c in contacts[1:]])
    need = int(round(hold / dt))
    run = 0
    for i in range(max(start, 0), len(still)):
        run = run + 1 if still[i] else 0
        if run >= need:
            return float(t[i - need + 1])
    return None
