"""Scenarios of the paper's experiments (§5, Figs 7-11) and of the other emergencies of Fig 1.

A scenario turns command-line options and the footstep plan into terrain (obstacles, platforms,
low-friction patches) and timed events (operator request, sensor and servo faults). All of them
are seeded through the run's sensor-noise seed; none changes the controllers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..core.errors import ScenarioError
from ..core.gait import GaitPlan
from .hardware import TerrainBox

SCENARIOS: dict[str, str] = {
    "walk": "straight walk, no disturbance (Fig 7 / Fig 9)",
    "obstacle": "an unexpected 1 cm object under a landing foot (Fig 8)",
    "impact": "an excessive landing impact (Figs 10-11): an unexpected step up (default) or down",
    "operator": "operator stop request at --stop-at s (with --release-after: released that "
                "long after rest, and stopped again --stop-every s after each release)",
    "slip": "a low-friction floor patch from --slip-x m",
    "imu_fault": "the IMU freezes at --fault-at s",
    "servo_fault": "one leg joint's torque limit drops to a fraction at --fault-at s",
    "push": "a shove on the waist at --push-at s: --push-impulse N s over 0.1 s, "
            "--push-direction deg (0 forward, 90 to the left)",
}
PUSH_DURATION = 0.1  # s, how long a push's force acts
MAX_PUSH_IMPULSE = 100.0  # N s: more is a collision, not a push

DEFAULT_SPEED_KMH: dict[str, float] = {"impact": 2.8}


@dataclass(frozen=True)
class ScenarioOptions:
    """Every scenario's knobs; None means the scenario's default."""

    obstacle_x: float | None = None  # m, centre of the object
    obstacle_height: float = 0.01  # m
    drop_height: float | None = None  # m, step down at drop_x (instead of the default step up)
    rise_height: float | None = None  # m, step up at drop_x (default 0.02)
    drop_x: float | None = None  # m, where the floor level changes
    stop_at: float | None = None  # s, operator request
    release_after: float | None = None  # s after rest, operator: the release (None: none)
    stop_every: float | None = None  # s after each release, operator: the next stop request
    slip_x: float | None = None  # m, start of the low-friction patch
    friction: float = 0.05  # friction coefficient of the patch
    fault_at: float | None = None  # s
    fault_joint: str = ""  # a leg joint's name; empty: the right knee (the leg's 4th joint)
    fault_fraction: float = 0.25  # remaining share of the joint torque limit
    fault: str | None = None  # an injected fault (sim/faults.py), with any scenario
    fault_duration: float | None = None  # s (None: the fault kind's default)
    fault_delay: float | None = None  # s, ref_delay: how late the references arrive
    push_at: float | None = None  # s, when a push begins
    push_impulse: float = 20.0  # N s, force x PUSH_DURATION
    push_direction: float = 0.0  # deg in the floor plane: 0 forward (+x), 90 left (+y)


@dataclass(frozen=True)
class Event:
    """Something that happens at time t: ``operator_stop``, ``imu_freeze``, ``servo_weak``,
    ``push`` (``force`` N on the waist from t; a zero force ends it)."""

    t: float
    kind: str
    joint: int = -1
    fraction: float = 1.0
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)


class StopAndGo:
    """The operator of ``operator`` with ``--release-after``: stop (the scenario's first
    request), release ``release_after`` s after the robot is at rest, stop again ``stop_every``
    s after each release (None: walk on), and so on; or stop at each of the instants
    ``stops_at`` (s) that finds the robot walking (a long run's operator, bench_soak). Asked
    once per tick with the Motion Suspension System's state; says what the operator does
    now."""

    def __init__(self, release_after: float, stop_every: float | None,
                 stops_at: list[float] | None = None) -> None:
        self.release_after = release_after
        self.stop_every = stop_every
        self.stops_at = sorted(stops_at or [])
        self._rest_since: float | None = None
        self._released_at: float | None = None

    def action(self, t: float, state: str) -> str | None:
        """``"release"``, ``"stop"`` or None at sim time ``t`` (s) in suspension ``state``."""
        if state == "stopped":
            if self._rest_since is None:
                self._rest_since = t
            if t - self._rest_since >= self.release_after - 1e-9:
                self._rest_since = None
                self._released_at = t
                return "release"
            return None
        self._rest_since = None
        if state == "walking" and self.stops_at and t >= self.stops_at[0] - 1e-9:
            self.stops_at.pop(0)
            return "stop"
        if (state == "walking" and self._released_at is not None
                and self.stop_every is not None
                and t - self._released_at >= self.stop_every - 1e-9):
            self._released_at = None
            return "stop"
        return None


def stop_and_go(options: ScenarioOptions, name: str) -> StopAndGo | None:
    """The scenario's operator releases, or None; ScenarioError for options that cannot run."""
    if options.release_after is None:
        if options.stop_every is not None:
            raise ScenarioError("--stop-every needs --release-after (a stop is never released)")
        return None
    if name != "operator":
        raise ScenarioError(f"--release-after is for the operator scenario, not '{name}'")
    _check_positive("release-after", options.release_after)
    if options.stop_every is not None:
        _check_positive("stop-every", options.stop_every)
    return StopAndGo(options.release_after, options.stop_every)


@dataclass
class ScenarioSetup:
    """What a scenario adds to the world and the timeline."""

    name: str
    terrain: tuple[TerrainBox, ...] = ()
    floor_height: float = 0.0  # height of the floor plane, m
    ground_height: float = 0.0  # the lowest walking surface, m (for the fall check)
    events: list[Event] = field(default_factory=list)
    # geoms whose first contact with a sole marks the disturbance onset
    disturbance_geoms: tuple[str, ...] = ()
    description: str = ""


def _check_positive(name: str, value: float) -> None:
    if not math.isfinite(value) or value <= 0:
        raise ScenarioError(f"--{name} must be a positive number, got {value}")


def _check_time(name: str, value: float, duration: float, earliest: float) -> None:
    if not math.isfinite(value) or value < 0:
        raise ScenarioError(f"--{name} must be a time >= 0 s, got {value}")
    if value >= duration:
        raise ScenarioError(f"--{name} {value} s is not before the end of the run ({duration} s)")
    if value < earliest:
        raise ScenarioError(
            f"--{name} {value} s is before walking starts ({earliest:.2f} s): nothing to stop"
        )


def fault_spec(options: ScenarioOptions, plan: GaitPlan, duration: float):
    """The run's injected fault (``options.fault``) or None; ScenarioError (FaultError is one)
    for bad options."""
    from .faults import FaultSpec

    if options.fault is None:
        return None
    t = options.fault_at if options.fault_at is not None else plan.params.stand_time + 2.3
    _check_time("fault-at", t, duration, 0.0)
    return FaultSpec.make(options.fault, t, options.fault_duration, options.fault_delay)


def build_scenario(
    name: str, options: ScenarioOptions, plan: GaitPlan, duration: float,
    joint_names: tuple[str, ...] = (),
) -> ScenarioSetup:
    """Terrain and events of scenario ``name`` for this footstep plan; ``joint_names``: the
    robot's (right leg then left leg, hip to ankle), what ``fault_joint`` names one of."""
    if name not in SCENARIOS:
        raise ScenarioError(f"unknown scenario '{name}'; choose one of: {', '.join(SCENARIOS)}")
    o = options
    walk_start = plan.params.stand_time
    setup = ScenarioSetup(name=name, description=SCENARIOS[name])
    steps = plan.steps
    if name == "walk":
        return setup
    if name in ("obstacle", "impact", "slip") and len(steps) < 4:
        raise ScenarioError("the run is too short to reach the disturbance: raise --duration")
    if name == "obstacle":
        _check_positive("obstacle-height", o.obstacle_height)
        if o.obstacle_height > 0.05:
            raise ScenarioError(f"--obstacle-height {o.obstacle_height} m is not a small object")
        step = steps[2]
        x = step.position[0] + 0.07 if o.obstacle_x is None else o.obstacle_x
        if not math.isfinite(x):
            raise ScenarioError("--obstacle-x must be finite")
        # the landing foot nearest to x carries the object
        near = min(steps, key=lambda s: abs(s.position[0] - x))
        h = o.obstacle_height
        setup.terrain = (
            TerrainBox("obstacle", (x, float(near.position[1]), h / 2), (0.05, 0.08, h / 2)),
        )
        setup.disturbance_geoms = ("obstacle",)
    elif name == "impact":
        # Measured here at 2.8 km/h: a 1.5 cm step down tilts the body first (phi_err 0.078 rad)
        # and the force peaks (885 N) only a step later; an unexpected 2 cm step up is met by a
        # foot still moving down: 1580 N 20 ms after contact, the landing impact of Figs 10-11.
        if o.drop_height is not None and o.rise_height is not None:
            raise ScenarioError("give --drop-height or --rise-height, not both")
        if o.drop_height is not None:
            _check_positive("drop-height", o.drop_height)
            if o.drop_height > 0.1:
                raise ScenarioError(f"--drop-height {o.drop_height} m is a fall, not a step")
        rise = 0.02 if o.rise_height is None else o.rise_height
        if o.drop_height is None:
            _check_positive("rise-height", rise)
            if rise > 0.05:
                raise ScenarioError(f"--rise-height {rise} m is a stair, not an unexpected step")
        x = steps[4].position[0] - 0.13 if o.drop_x is None else o.drop_x
        if not math.isfinite(x) or x < 0.15:
            raise ScenarioError(f"--drop-x must be ahead of the start feet (>= 0.15 m), got {x}")
        if o.drop_height is not None:
            # a platform whose top is z = 0 up to x; the floor beyond is drop_height lower
            length = x + 2.0
            setup.terrain = (
                TerrainBox("platform", (x - length / 2, 0.0, -0.05), (length / 2, 1.0, 0.05),
                           rgba=(0.55, 0.6, 0.65, 1.0)),
            )
            setup.floor_height = -o.drop_height
            setup.ground_height = -o.drop_height
            setup.disturbance_geoms = ("floor",)
        else:
            setup.terrain = (
                TerrainBox("step_up", (x + 5.0, 0.0, rise / 2), (5.0, 1.0, rise / 2),
                           rgba=(0.55, 0.6, 0.65, 1.0)),
            )
            setup.disturbance_geoms = ("step_up",)
    elif name == "slip":
        _check_positive("friction", o.friction)
        if o.friction > 2.0:
            raise ScenarioError(f"--friction {o.friction} is not a low-friction floor")
        x = steps[2].position[0] - 0.13 if o.slip_x is None else o.slip_x
        if not math.isfinite(x) or x < 0.15:
            raise ScenarioError(f"--slip-x must be ahead of the start feet (>= 0.15 m), got {x}")
        # two floor slabs flush at z = 0 (the plane lies below them, so no contact ever
        # mixes the two frictions): normal floor up to x, the slippery patch beyond
        setup.terrain = (
            TerrainBox("floor_before", ((x - 3.0) / 2, 0.0, -0.025), ((x + 3.0) / 2, 1.0, 0.025),
                       rgba=(0.55, 0.6, 0.65, 1.0)),
            TerrainBox("slip_patch", (x + 10.0, 0.0, -0.025), (10.0, 1.0, 0.025),
                       friction=o.friction, rgba=(0.6, 0.8, 1.0, 1.0)),
        )
        setup.floor_height = -0.05
        setup.disturbance_geoms = ("slip_patch",)
    elif name == "operator":
        t = o.stop_at if o.stop_at is not None else walk_start + 2.3
        _check_time("stop-at", t, duration, 0.0)
        setup.events = [Event(t, "operator_stop")]
    elif name == "imu_fault":
        t = o.fault_at if o.fault_at is not None else walk_start + 2.3
        _check_time("fault-at", t, duration, 0.0)
        setup.events = [Event(t, "imu_freeze")]
    elif name == "push":
        t = o.push_at if o.push_at is not None else walk_start + 2.3
        _check_time("push-at", t, duration, 0.0)
        if t + PUSH_DURATION > duration:
            raise ScenarioError(f"--push-at {t} s: the push ({PUSH_DURATION} s) must end before "
                                f"the run ({duration} s)")
        _check_positive("push-impulse", o.push_impulse)
        if o.push_impulse > MAX_PUSH_IMPULSE:
            raise ScenarioError(f"--push-impulse {o.push_impulse} N s is a collision, not a push "
                                f"(at most {MAX_PUSH_IMPULSE} N s)")
        if not math.isfinite(o.push_direction):
            raise ScenarioError(f"--push-direction must be finite, got {o.push_direction}")
        f = o.push_impulse / PUSH_DURATION
        a = math.radians(o.push_direction)
        setup.events = [Event(t, "push", force=(f * math.cos(a), f * math.sin(a), 0.0)),
                        Event(t + PUSH_DURATION, "push")]
    elif name == "servo_fault":
        t = o.fault_at if o.fault_at is not None else walk_start + 2.3
        _check_time("fault-at", t, duration, 0.0)
        joint = o.fault_joint or (joint_names[3] if joint_names else "")
        if joint not in joint_names:
            raise ScenarioError(
                f"--fault-joint '{joint}' is not a leg joint ({', '.join(joint_names)})"
            )
        if not (math.isfinite(o.fault_fraction) and 0.0 <= o.fault_fraction < 1.0):
            raise ScenarioError(f"--fault-fraction must be in [0, 1), got {o.fault_fraction}")
        setup.events = [
            Event(t, "servo_weak", joint_names.index(joint), o.fault_fraction)
        ]
    return setup
