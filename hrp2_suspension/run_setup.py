"""What every wiring of a run derives from its specification, derived once: the walk, its
footstep plan, the first configuration, the pendulum height z_c, the scenario's world and
events, and the injected fault.

The one-process loop, the five nodes, the graph runner and the bag report all take their run
from :meth:`RunSetup.from_spec`, so they agree on it by construction. It is cheap (no preview
gains are solved): a node that needs only the plan or the first pose builds no generator.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .core.errors import ParameterError
from .core.gait import MAX_SPEED_KMH, GaitParameters, GaitPlan, default_gait, fast_gait
from .core.pattern import initial_configuration
from .core.robot import RobotModel
from .sim.faults import FaultSpec
from .sim.scenarios import Event, ScenarioSetup, StopAndGo, build_scenario, fault_spec, stop_and_go
from .spec import RunSpec, Settings


def gait_parameters(spec: RunSpec, robot: RobotModel | None = None) -> GaitParameters:
    """The walk of a run: the spec's values, the step period and double-support share from
    the speed where the spec leaves them automatic, the feet as far apart as ``robot``'s hips
    (default: hrp2c's 0.12 m). Raises ParameterError for a speed above the fastest gait
    measured to walk the model."""
    if spec.speed_kmh > MAX_SPEED_KMH:
        raise ParameterError(f"speed_kmh: {spec.speed_kmh:g} km/h is above the maximum "
                             f"{MAX_SPEED_KMH:g} km/h, the fastest gait measured to walk this "
                             "model (core/gait.py FAST_GAITS)")
    period, ds_ratio = default_gait(spec.speed_kmh)
    start_steps, _ = fast_gait(spec.speed_kmh)
    return GaitParameters(
        speed=spec.speed_kmh / 3.6,
        step_period=spec.step_period or period,
        ds_ratio=spec.ds_ratio or ds_ratio,
        stand_time=spec.stand_time,
        walk_until=spec.duration + 5.0,
        step_height=spec.step_height,
        swing_margin=spec.swing_margin,
        zmp_offset_x=spec.zmp_offset_x,
        start_steps=start_steps,
        **({} if robot is None else {"foot_spacing": robot.hip_width}),
    )


def walking_settings(spec: RunSpec, settings: Settings) -> Settings:
    """``settings`` with the waist height of the run's speed: the pattern's ``body_height``,
    lowered above FAST_KMH (:func:`~hrp2_suspension.core.gait.fast_gait`)."""
    _, drop = fast_gait(spec.speed_kmh)
    if drop == 0.0:
        return settings
    return replace(settings, pattern=replace(settings.pattern,
                                             body_height=settings.pattern.body_height - drop))


@dataclass(frozen=True)
class RunSetup:
    """A run as every wiring sees it.

    Attributes:
        spec: What was asked for.
        settings: Every block's configuration (the pattern's waist height that of the speed:
            :func:`walking_settings`).
        gait: The walk (speed in m/s, step period, double-support share...).
        plan: Its footsteps and phases.
        initial: The Pattern Generator's first configuration (Pinocchio q): where the plant
            starts and what the servo first holds.
        z_c: Height of the CoM above the floor in the walking posture, m (the cart-table and
            inverted-pendulum height of eqs 10-13).
        scenario: The world's disturbances and the timed events.
        fault: The injected fault, or None.
    """

    spec: RunSpec
    settings: Settings
    robot: RobotModel
    gait: GaitParameters
    plan: GaitPlan
    initial: np.ndarray
    z_c: float
    scenario: ScenarioSetup
    fault: FaultSpec | None

    @classmethod
    def from_spec(cls, spec: RunSpec, settings: Settings | None = None,
                  robot: RobotModel | None = None) -> RunSetup:
        """Raises ParameterError (gait values) or ScenarioError (scenario, fault) naming the
        value that cannot run."""
        settings = walking_settings(spec, settings or Settings())
        robot = robot or RobotModel(spec.robot)
        gait = gait_parameters(spec, robot)
        plan = GaitPlan(gait)
        z_c = float(robot.stance(settings.pattern.body_height)["com"][2])
        stop_and_go(spec.options, spec.scenario)  # its options checked before anything runs
        return cls(
            spec=spec, settings=settings, robot=robot, gait=gait, plan=plan,
            initial=initial_configuration(robot, plan, settings.pattern), z_c=z_c,
            scenario=build_scenario(spec.scenario, spec.options, plan, spec.duration,
                                    robot.joint_names),
            fault=fault_spec(spec.options, plan, spec.duration),
        )

    @staticmethod
    def fault_of_spec(spec: RunSpec) -> FaultSpec | None:
        """The run's injected fault, as :meth:`from_spec` sets :attr:`fault`, without loading
        the robot (what a node needs to know of it at start-up)."""
        return fault_spec(spec.options, GaitPlan(gait_parameters(spec)), spec.duration)

    def stop_and_go(self) -> StopAndGo | None:
        """A new operator of the run's releases (``--release-after``), or None."""
        return stop_and_go(self.spec.options, self.spec.scenario)

    @property
    def initial_joints(self) -> np.ndarray:
        """The 12 joint angles of :attr:`initial`, rad."""
        return self.robot.joints_of(self.initial)

    def events(self, kind: str) -> list[Event]:
        """The scenario's events of one kind, in time order."""
        return sorted((e for e in self.scenario.events if e.kind == kind), key=lambda e: e.t)

    @property
    def operator_stop_at(self) -> float | None:
        """When the operator scenario asks the robot to stop (sim time, s), else None."""
        stops = self.events("operator_stop")
        return stops[0].t if stops else None

    def fault_of(self, kinds: frozenset[str] | tuple[str, ...]) -> FaultSpec | None:
        """The injected fault if it is one of ``kinds``, else None."""
        return self.fault if self.fault is not None and self.fault.kind in kinds else None
