"""The plant of a run: the MuJoCo robot in its scenario's world, its timed events, and the
ground-truth record (fall, CoM, measured ZMP against the true support polygon, steps).

The one-process loop and the ``mujoco_bridge`` node both own one :class:`Plant`, so both
wirings simulate, disturb and score a run the same way.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..core.errors import ParameterError
from ..core.estimation import zmp_from_feet
from ..core.fall import FallState, fall_reason, tilt_of
from ..core.gait import GaitParameters
from ..core.geometry import signed_distance, support_polygon
from ..core.robot import SIDES, RobotModel, sole_cop
from ..core.servo import JointServo
from ..core.types import SensorReading
from ..spec import LOG_WINDOW_S, Log, RunSpec, Settings, windowed_log
from .faults import SensorFaults
from .hardware import MujocoRobot, SensorNoise
from .scenarios import Event

if TYPE_CHECKING:
    from ..run_setup import RunSetup

RECORD_MIN_LOAD = 50.0
"""N: the scored (true-sole) ZMP needs this much load; a lighter touch (a swing foot grazing
the floor) gives no ZMP and no margin for that tick rather than one from noise."""


# the sets of soles in contact a log holds, each one tuple (a window keeps references to them)
_CONTACT_SETS: dict[tuple[str, ...], tuple[str, ...]] = {}


@dataclass
class GroundTruth:
    """What only the simulator knows at one instant (scored, never fed to a controller)."""

    t: float
    waist_pos: np.ndarray
    waist_rot: np.ndarray  # 3x3
    com: np.ndarray
    soles: dict[str, tuple[np.ndarray, np.ndarray]]  # true sole (position, rotation)
    contacts: set[str]  # soles touching the floor or terrain
    other_contact: bool  # any other geom touching it
    disturbance_contact: bool  # a sole touches the scenario's disturbance (object, patch...)
    qpos: np.ndarray | None = None  # the full MuJoCo state (for pictures)


class RunRecorder:
    """Scores a run from ground truth + the F/T sensors, tick by tick: fall, CoM, measured ZMP
    against the true support polygon, steps, disturbance onset. Needs no simulator, so a bag's
    ground-truth topic gives the same record as the live run."""

    def __init__(self, spec: RunSpec, settings: Settings, gait: GaitParameters,
                 nominal_waist: float, ground_height: float,
                 initial_soles: dict[str, np.ndarray], sole_half: tuple[float, float],
                 ft_in_sole: dict[str, tuple[float, float, float]],
                 log_window: float = LOG_WINDOW_S) -> None:
        """``ft_in_sole``: each F/T sensor's point in its sole frame, m (the robot's
        :attr:`~hrp2_suspension.core.robot.RobotModel.ft_in_sole`); ``log_window`` (s): the
        ticks the log keeps (the record's whole-run figures are counted as the run goes)."""
        self.spec = spec
        self.settings = settings
        self.gait = gait
        self.nominal_waist = nominal_waist
        self.ground_height = ground_height
        self.sole_half = sole_half
        self.ft_in_sole = ft_in_sole
        self.log_window = log_window
        self.log = windowed_log(max(1, round(log_window / settings.pattern.dt)))
        # the whole run's figures, counted tick by tick (the log keeps a window)
        self.first_com: np.ndarray | None = None
        self.margins_valid = 0  # ticks with a measured ZMP over a support polygon
        self.margins_inside = 0  # ... inside it
        self.max_tilt = 0.0  # rad
        self.steps = 0  # touchdowns
        self.fell: str | None = None
        self.t_fall: float | None = None
        self.t_disturbance: float | None = None
        self._off_since: dict[str, float | None] = {side: None for side in SIDES}
        self._lift_pos = {side: np.asarray(initial_soles[side], dtype=float).copy()
                          for side in SIDES}

    def add(self, truth: GroundTruth, sensors: SensorReading) -> None:
        """Log one control tick (and notice a fall)."""
        log = self.log
        t = round(truth.t * 1e6) / 1e6  # whole microseconds, as stamps carry them
        soles_in_contact = truth.contacts
        if self.t_disturbance is None and truth.disturbance_contact:
            self.t_disturbance = t
        tilt = tilt_of(truth.waist_rot)
        reason = fall_reason(FallState(truth.waist_pos[2] - self.ground_height,
                                       self.nominal_waist, tilt, truth.other_contact))
        if reason and not self.fell:
            self.fell, self.t_fall = reason, t
        # measured ZMP: F/T CoPs placed with the true sole poses
        poses = truth.soles
        hl, hw = self.sole_half
        cops, fz = {}, {}
        for side in SIDES:
            pos, rot = poses[side]
            w = sensors.wrenches[side]
            cop = sole_cop(w.force, w.torque, self.ft_in_sole[side])
            fz[side] = float((rot @ w.force)[2])
            cops[side] = None if cop is None else pos + rot @ np.array([cop[0], cop[1], 0.0])
        zmp = zmp_from_feet(cops, fz, RECORD_MIN_LOAD)
        margin = np.nan
        if zmp is None:
            zmp = np.full(2, np.nan)
        elif soles_in_contact:
            yaw = {}
            for side in soles_in_contact:
                rot = poses[side][1]
                yaw[side] = math.atan2(float(rot[1, 0]), float(rot[0, 0]))
            centres = {side: poses[side][0] for side in soles_in_contact}
            margin = signed_distance(zmp, support_polygon(centres, yaw, list(soles_in_contact),
                                                          hl, hw))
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
                    self.steps += 1
                self._off_since[side] = None
                self._lift_pos[side] = landing.copy()
        com = np.asarray(truth.com, dtype=float).copy()
        if self.first_com is None:
            self.first_com = com
        if math.isfinite(margin):
            self.margins_valid += 1
            self.margins_inside += margin >= 0.0
        # as np.max over the ticks: a NaN stays
        if not tilt <= self.max_tilt and not math.isnan(self.max_tilt):
            self.max_tilt = tilt
        log.t.append(t)
        log.com.append(com)
        log.zmp.append(zmp)
        log.zmp_margin.append(margin)
        log.tilt.append(tilt)
        contact = tuple(sorted(soles_in_contact))
        log.contacts.append(_CONTACT_SETS.setdefault(contact, contact))  # one tuple per set
        log.soles.append({side: poses[side][0].copy() for side in SIDES})
        if truth.qpos is not None:
            log.qpos.append(truth.qpos.copy())
        log.truth_ticks += 1
        if isinstance(log.touchdowns, deque):  # a window: the touchdowns of the ticks it holds
            while log.touchdowns and log.touchdowns[0][0] < log.t[0] - 1e-9:
                log.touchdowns.popleft()

    def steps_between(self, t0: float | None, t1: float = math.inf) -> int | None:
        """Touchdowns from ``t0`` (a reference time: one seen at that instant comes after it)
        to ``t1``, s: 0 for no ``t0``, None when ``t0`` is older than the log's window."""
        if t0 is None:
            return 0
        log = self.log
        if log.truth_ticks > len(log.t) and (not log.t or t0 < log.t[0] - 1e-9):
            return None
        return sum(1 for td in log.touchdowns if t0 - 1e-9 <= td[0] <= t1)

    def settle_log(self) -> Log:
        """The log as lists over the ticks it kept (:meth:`Log.settled`), from now on."""
        self.log = self.log.settled()
        return self.log

    # ------------------------------------------------------------------ the result record
    def result(self, judge: dict, wall: float, mode: str) -> dict:
        """The result record (docs/contracts.md, "The result record") from the ground truth
        and the judge's summary (``suspended``, ``trigger``, ``t_judge``, ``t_start``...)."""
        dropped = self.log.truth_ticks - len(self.log.t)  # ticks older than the window
        log = self.settle_log()
        t = np.asarray(log.t)
        com = np.asarray(log.com)
        margins = np.asarray(log.zmp_margin)
        inside = self.margins_inside / self.margins_valid if self.margins_valid else 0.0
        sim_time = float(t[-1]) if len(t) else 0.0
        walk_time = max(0.0, sim_time - self.gait.stand_time)
        record = {
            "scenario": self.spec.scenario,
            "robot": self.spec.robot,
            "fault": self.spec.options.fault,
            "speed_kmh": self.spec.speed_kmh,
            "seed": self.spec.seed,
            "sim_time_s": sim_time,
            "wall_time_s": wall,
            "real_time_factor": sim_time / wall if wall > 0 else None,
            "fell": self.fell is not None,
            "fall_reason": self.fell,
            "t_fall": self.t_fall,
            "distance_m": float(com[-1, 0] - self.first_com[0]) if len(com) else 0.0,
            "walking_time_s": walk_time,
            "commanded_distance_m": self.gait.speed * walk_time,
            "steps": self.steps,
            "zmp_inside_ratio": inside,
            "max_tilt_deg": float(np.rad2deg(self.max_tilt)) if log.tilt else 0.0,
            "suspended": bool(judge.get("suspended", False)),
            "trigger": judge.get("trigger"),
            "t_disturbance": self.t_disturbance,
            "t_judge": judge.get("t_judge"),
            "t_start": judge.get("t_start"),
            "t_stopped": None,
            "steps_after_judge": None,
            "stop_distance_m": None,
            "zmp_margin_min_m": None,
            "eq13_lhs_m": judge.get("eq13_lhs_m"),
            "eq13_rhs_m": judge.get("eq13_rhs_m"),
            "eq13_satisfied": judge.get("eq13_satisfied"),
            "state": judge.get("state"),
            # the judge's T_e in use: a number even where the parameter says 0 (eq 13's
            # choice) or was set on the running node
            "t_e_s": judge.get("t_e_s") or self.settings.suspension.t_e,
            "stop_strategy": judge.get("stop_strategy") or self.settings.suspension.strategy,
            "mode": mode,
        }
        if judge.get("eq13_v_y_mps") is not None:
            record["eq13_v_y_mps"] = judge["eq13_v_y_mps"]
        if dropped > 0 and len(t):
            # a run longer than its log window: the fields below that need the ticks
            # themselves (steps after the judgement, rest, margins) cover these seconds only
            record["log_from_s"] = float(t[0])
        if "release_count" in judge:  # stops the operator released (the last one above)
            record["release_count"] = judge["release_count"]
        if judge.get("released_stops"):
            # each stop the operator released, with the steps between its judgement and the
            # release (within one step: at most 1)
            record["released_stops"] = [
                r if "steps_after_judge" in r else
                {**r, "steps_after_judge": self.steps_between(r["t_judge"], r["t_release"])}
                for r in judge["released_stops"]]
        t_judge, t_s = record["t_judge"], record["t_start"]
        if t_judge is not None:
            # t_judge is a reference time (the tick's sim time + one period): a touchdown seen
            # at that instant comes after the decision
            record["steps_after_judge"] = self.steps_between(t_judge)
        if t_s is not None and len(t) and t_s >= t[0] - 1e-9:
            i_s = int(np.searchsorted(t, t_s))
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


class Plant:
    """The simulated robot and world of one run."""

    def __init__(self, setup: RunSetup, robot: RobotModel,
                 noise: SensorNoise | None = None, log_window: float = LOG_WINDOW_S) -> None:
        """The robot starts at ``setup.initial``; ``noise`` is the sensor noise when
        ``setup.spec.noise`` is on (default: :class:`SensorNoise`); ``log_window``: the
        seconds of ticks the log keeps."""
        self.log_window = log_window
        spec, settings = setup.spec, setup.settings
        self.spec = spec
        self.settings = settings
        self.robot = robot
        self.plan = setup.plan
        self.scenario = setup.scenario
        self.fault = setup.fault
        self.sensor_faults = SensorFaults(self.fault)
        noise = (noise or SensorNoise()) if spec.noise else SensorNoise.off()
        self.hw = MujocoRobot(spec.seed, noise, self.scenario.terrain, self.scenario.floor_height,
                              description=robot.description)
        if abs(self.hw.dt - settings.physics_dt) > 1e-12:
            raise ParameterError(f"mujoco_bridge.timestep: {settings.physics_dt} s differs from "
                                 f"the model's timestep {self.hw.dt} s")
        q0 = setup.initial
        self.hw.set_configuration(q0[:3], np.array([q0[6], q0[3], q0[4], q0[5]]),
                                  robot.joints_of(q0))
        self.nominal_waist = float(q0[2])
        self._make_recorder()
        self._events = sorted(self.scenario.events, key=lambda e: e.t)
        self._disturbance_ids = {self.hw.model.geom(n).id for n in self.scenario.disturbance_geoms}

    def _make_recorder(self) -> None:
        g = self.robot.geometry
        self.recorder = RunRecorder(
            self.spec, self.settings, self.plan.params, self.nominal_waist,
            self.scenario.ground_height, {side: self.hw.sole_pose(side)[0] for side in SIDES},
            (g.sole_half_length, g.sole_half_width), self.robot.ft_in_sole, self.log_window)

    def settle(self, servo: JointServo) -> None:
        """The robot stands on ``servo`` for the settle time, then the clock restarts at 0."""
        self.hw.settle(servo, self.settings.settle_time)
        self._make_recorder()

    def read_sensors(self) -> SensorReading:
        """What the sensors report now, with the run's sensor fault injected
        (``sensor_faults.dropped``: the streams that send nothing this step)."""
        reading = self.sensor_faults.apply(self.hw.read_sensors())
        fault = self.fault  # any kind: the disturbance onset of the run is the fault's
        if fault is not None and self.recorder.t_disturbance is None and fault.active(reading.t):
            self.recorder.t_disturbance = reading.t
        return reading

    # ------------------------------------------------------------------ events
    def due_events(self) -> list[Event]:
        """Events whose time has come (each returned once); the plant applies its own
        (``imu_freeze``) and returns all of them for the caller's share."""
        t = self.hw.time
        due = []
        while self._events and self._events[0].t <= t + 1e-9:
            due.append(self._events.pop(0))
        return due

    def apply_events(
        self, sensors: SensorReading, handler: Callable[[Event], None] | None = None
    ) -> None:
        for event in self.due_events():
            if self.recorder.t_disturbance is None:
                self.recorder.t_disturbance = self.hw.time
            if event.kind == "imu_freeze":
                self.hw.freeze_imu(sensors)
            elif event.kind == "push":  # the world's, not a controller's: every wiring alike
                self.hw.push(event.force)
            elif handler is not None:
                handler(event)

    @property
    def has_events(self) -> bool:
        return bool(self._events)

    # ------------------------------------------------------------------ ground truth
    def ground_truth(self, with_qpos: bool = True) -> GroundTruth:
        hw = self.hw
        contacts, other = hw.floor_contacts()
        waist_pos, waist_rot = hw.waist_pose()
        return GroundTruth(
            t=hw.time, waist_pos=waist_pos, waist_rot=waist_rot, com=hw.com(),
            soles={side: hw.sole_pose(side) for side in SIDES}, contacts=contacts,
            other_contact=other,
            disturbance_contact=bool(self._disturbance_ids) and self._touching_disturbance(),
            qpos=hw.data.qpos.copy() if with_qpos else None,
        )

    def record(self, sensors: SensorReading) -> GroundTruth:
        """Score this control tick; returns the ground truth it used."""
        truth, scored = self.take_truth(sensors)
        self.score(truth, scored)
        return truth

    def take_truth(self, sensors: SensorReading) -> tuple[GroundTruth, SensorReading]:
        """This instant's ground truth and the reading to score it with (:meth:`score`, now or
        later): the measured ZMP is scored from what the F/T sensors really measured, before
        an injected fault."""
        clean = self.sensor_faults.clean
        return self.ground_truth(), (clean if clean is not None and clean.t == sensors.t
                                     else sensors)

    def score(self, truth: GroundTruth, sensors: SensorReading) -> None:
        """Log a tick taken by :meth:`take_truth` (and notice a fall)."""
        self.recorder.add(truth, sensors)

    @property
    def log(self) -> Log:
        return self.recorder.log

    @property
    def fell(self) -> str | None:
        return self.recorder.fell

    def result(self, judge: dict, wall: float, mode: str) -> dict:
        """The recorder's result record, with the injected fault's time (``fault_at_s``)."""
        record = self.recorder.result(judge, wall, mode)
        record["fault_at_s"] = self.fault.t if self.fault is not None else None
        return record

    def _touching_disturbance(self) -> bool:
        contact = self.hw.data.contact
        soles = self.hw.sole_geoms
        # the active contacts' geoms as two lists, not a struct per contact
        for g1, g2 in zip(contact.geom1.tolist(), contact.geom2.tolist(), strict=True):
            if (g1 in self._disturbance_ids and g2 in soles) or (
                g2 in self._disturbance_ids and g1 in soles
            ):
                return True
        return False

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
