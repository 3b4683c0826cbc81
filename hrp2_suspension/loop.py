"""One-process closed loop: the same core objects the node graph wires, in one Python loop.

Per 1 ms physics step: sensors -> attitude filters -> joint servo -> MuJoCo. Every 5th step:
Pattern Generator -> Motion Suspension System (judge + suspension generator) -> Stabilizer -> new
joint command (Fig 3).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .core.errors import ReleaseRefused, ScenarioError
from .core.judge import JudgeState
from .core.pattern import PatternGenerator
from .core.robot import RobotModel
from .core.servo import JointServo
from .core.suspension import MotionSuspensionSystem
from .core.types import References, SensorReading
from .core.units import MotionSuspensionUnit, StabilizerUnit
from .params import check_periods, robot_settings
from .run_setup import RunSetup
from .sim.faults import KILL_FAULTS, REFERENCE_FAULTS
from .sim.plant import Plant
from .sim.scenarios import Event
from .spec import LOG_WINDOW_S, Log, RunSpec, Settings

if TYPE_CHECKING:
    from .bags.folder import BagTarget

__all__ = ["ClosedLoop", "Log", "RunSpec", "Settings", "judge_summary"]


def judge_summary(system: MotionSuspensionSystem) -> dict:
    """The judge's part of the result record."""
    js = system.judge.state
    out = {
        "suspended": bool(js.sflag),
        "trigger": js.trigger.value if js.trigger else None,
        "t_judge": js.t_judge,
        "t_start": js.t_s,
        "state": system.state.value,
        "t_e_s": system.strategy.t_e,
        "stop_strategy": system.strategy.name,
        # stops the operator released (the last stop is the one above)
        "released_stops": [{"trigger": r.trigger, "t_judge": r.t_judge, "t_start": r.t_s,
                            "t_release": r.t_release} for r in system.released],
        "release_count": len(system.released),
    }
    if system.eq13 is not None:
        out.update(eq13_lhs_m=system.eq13.lhs, eq13_rhs_m=system.eq13.rhs,
                   eq13_satisfied=bool(system.eq13.satisfied), eq13_v_y_mps=system.eq13.v_y)
    return out


def record_judge(log: Log, state: JudgeState, system_state: str, ref: References,
                 attitude: np.ndarray) -> None:
    """Log one tick of the Judge of Suspension (Fig 5) and the reference."""
    log.com_ref.append(ref.com.copy())
    log.zmp_ref.append(ref.zmp.copy())
    log.attitude.append(np.asarray(attitude, dtype=float).copy())
    log.phase.append(ref.phase.value)
    for source, st in state.sources.items():
        log.value[source.value].append(st.value)
        log.eflag[source.value].append(st.eflag)
        log.count[source.value].append(st.count)
        log.jflag[source.value].append(st.jflag)
    log.aflag.append(state.aflag)
    log.sflag.append(state.sflag)
    log.state.append(system_state)
    log.judge_ticks += 1


class ClosedLoop:
    """Build every block for a :class:`RunSpec` and run it."""

    def __init__(self, spec: RunSpec, settings: Settings | None = None,
                 bag: BagTarget | Path | None = None,
                 log_window: float = LOG_WINDOW_S) -> None:
        """``bag``: also record the run as the node graph would publish it (MCAP);
        ``log_window``: the seconds of ticks the log keeps for the pictures."""
        self.spec = spec
        self.robot = RobotModel(spec.robot)
        self.settings = settings or robot_settings(self.robot.description)
        s = self.settings
        self.substeps = check_periods(s.periods())
        self.setup = setup = RunSetup.from_spec(spec, s, self.robot)
        if setup.fault_of(KILL_FAULTS) is not None:
            raise ScenarioError(f"fault {setup.fault.kind} kills a node process: run it with "
                                "--graph")
        self.gait = setup.gait
        self.pattern = PatternGenerator(self.robot, self.gait, setup.settings.pattern)
        self.plant = Plant(setup, self.robot, log_window=log_window)
        self.hw = self.plant.hw
        self.scenario = self.plant.scenario
        self.servo = JointServo(s.servo, setup.initial_joints)
        self.plant.settle(self.servo)
        self.stabilizer_unit = StabilizerUnit(
            self.robot, s.stabilizer, s.kalman, s.judge.stale_ticks
        )
        self.suspension_unit = MotionSuspensionUnit(
            self.robot, s.judge, s.judge_kalman, s.suspension, setup.z_c, s.pattern.dt
        )
        # short names for the blocks inside the units (benchmarks, tests, plots)
        self.stabilizer = self.stabilizer_unit.stabilizer
        self.kalman = self.stabilizer_unit.kalman
        self.judge_kalman = self.suspension_unit.kalman
        self.monitor = self.suspension_unit.monitor
        self.slip_observer = self.suspension_unit.slip
        self.suspension = self.suspension_unit.system
        self.reference: References | None = None
        self._operator_request = False
        self.stop_and_go = setup.stop_and_go()  # the operator's releases (--release-after)
        self.refused_releases: list[str] = []
        # each released stop's steps from its judgement to its release, counted at the release
        # (the log's window may have lost them by the end of a long run)
        self.release_steps: list[int | None] = []
        self.zero_torque_steps = 0
        # references lost between the pattern generator and the suspension system
        self._reference_fault = setup.fault_of(REFERENCE_FAULTS)
        self.bag = None
        if bag is not None:
            from .bags.run_bag import RunBag

            self.bag = RunBag(bag, spec, self.hw.model, self.robot.geometry, setup.z_c)
            self.bag.servo_law(self.servo.kp, self.servo.kd, self.servo.limit)

    def _on_event(self, event: Event) -> None:
        if event.kind == "operator_stop":
            self._operator_request = True
            if self.bag is not None:  # stamped as the graph does: the last tick run
                last = self.reference.t if self.reference is not None else 0.0
                self.bag.event(last, "suspend (scenario operator request)")
        elif event.kind == "servo_weak":
            self.servo.set_torque_limit(
                event.joint, event.fraction * self.servo.config.torque_limit[event.joint]
            )

    def control_tick(self, sensors: SensorReading) -> None:
        """One 5 ms period: Pattern Generator -> Motion Suspension System -> Stabilizer."""
        if self.stop_and_go is not None and self.reference is not None:
            self._operate(self.stop_and_go.action(self.reference.t,
                                                  self.suspension.state.value))
        ref = self.pattern.tick()
        if self._operator_request:
            self.suspension_unit.request_stop()
            self._operator_request = False
        lost = self._reference_fault is not None and self._reference_fault.active(sensors.t)
        out, state = self.suspension_unit.tick(
            None if lost else ref,
            sensors,
            float(np.max(np.abs(self.servo.error))),
            bool(np.any(self.servo.saturated)),
            t=ref.t,
        )
        self.reference = out
        q_cmd = self.stabilizer_unit.tick(out, sensors)
        self.servo.set_command(q_cmd)
        record_judge(self.log, state, self.suspension.state.value, out, self.judge_kalman.angle)
        self._tick_outputs = (ref, out, state, q_cmd)

    def _operate(self, action: str | None) -> None:
        """The operator's release or next stop, before this tick's pattern reference: a
        granted release walks the pattern on from where the robot stands."""
        if action == "stop":
            self._on_event(Event(self.reference.t, "operator_stop"))
        elif action == "release":
            try:
                stance = self.suspension_unit.release()
            except ReleaseRefused as exc:
                self.refused_releases.append(f"{self.reference.t:.3f} s: {exc}")
                return
            self.pattern.restart(stance.soles, stance.body_pos)
            stop = self.suspension.released[-1]
            self.release_steps.append(self.plant.recorder.steps_between(stop.t_judge,
                                                                        stop.t_release))
            if self.bag is not None:
                self.bag.event(self.reference.t, "release (scenario operator request)")

    @property
    def log(self) -> Log:
        """The run's log (a window of its last ticks while it runs; lists once it ended)."""
        return self.plant.log

    @property
    def fell(self) -> str | None:
        return self.plant.fell

    def run(self) -> dict:
        spec = self.spec
        n_steps = int(round(spec.duration / self.settings.physics_dt))
        wall0 = time.perf_counter()
        sensors = self.plant.read_sensors()
        dt = self.settings.physics_dt
        plant = self.plant
        tau = None
        for i in range(n_steps):
            if plant.has_events:
                plant.apply_events(sensors, self._on_event)
            bag = self.bag
            if bag is not None:
                bag.step(self.hw.time, sensors, tau if i else None,
                         plant.sensor_faults.dropped)
            if i % self.substeps == 0:
                self.control_tick(sensors)
                truth = plant.record(sensors)
                if bag is not None:
                    ref, out, state, q_cmd = self._tick_outputs
                    bag.tick(self.hw.time, ref, out, state, self.suspension.state.value,
                             self.suspension.eq13, q_cmd, truth, self.stabilizer.act_zmp)
                if plant.fell:
                    break
            tau = self.servo.step(sensors.joint_pos, sensors.joint_vel)
            # any() of plain floats: np.any costs several us per 1 ms step
            if not any(tau.tolist()) and plant.fell is None:
                self.zero_torque_steps += 1  # the robot would go limp: must stay 0
            if bag is not None:
                bag.servo(self.hw.time, tau, self.servo.error, self.servo.saturated,
                          (i + 1) % self.substeps == 0)
            self.hw.step(tau)
            sensors = self.plant.read_sensors()
            self.stabilizer_unit.on_imu(sensors.gyro, sensors.accel, dt)
            self.suspension_unit.on_imu(sensors.gyro, sensors.accel, dt)
        wall = time.perf_counter() - wall0
        if self.bag is not None:
            self.bag.close()
        return self.result(wall)

    def result(self, wall: float) -> dict:
        judge = judge_summary(self.suspension)
        for stop, steps in zip(judge["released_stops"], self.release_steps, strict=True):
            stop["steps_after_judge"] = steps
        result = self.plant.result(judge, wall, "in-process")
        result["zero_torque_steps"] = self.zero_torque_steps
        if self.stop_and_go is not None:
            result["refused_releases"] = self.refused_releases
        return result
