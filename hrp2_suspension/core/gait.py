"""Footstep plan of a straight walk and the reference trajectories it implies.

Timeline: a standing phase (at least the preview horizon, so the first step is never inside the
preview window at t = 0), then steps of period ``step_period`` each made of a double-support phase
(``ds_ratio`` of the period, ZMP ramping to the new support foot) and a single-support phase (the
other foot swings). The right foot swings first. The plan is open-ended: it keeps walking until
``walk_until`` (s), then brings the feet together and stands.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field
from enum import StrEnum

import numpy as np

from .bounds import bounded, check_fields
from .robot import SIDES, other_side

MAX_SPEED_KMH = 4.0  # the fastest walk a run may ask for, km/h: the fastest of FAST_GAITS


class Phase(StrEnum):
    """Support phase of the reference gait."""

    STANDING = "standing"
    DOUBLE = "double"
    RIGHT = "right_support"  # right foot on the floor, left swinging
    LEFT = "left_support"


@dataclass(frozen=True)
class GaitParameters:
    """Walk parameters; speed in m/s (the CLI converts km/h), times in s, lengths in m."""

    speed: float = bounded(MISSING, 0.0, MAX_SPEED_KMH / 3.6 + 1e-9)
    step_period: float = bounded(MISSING, 0.2, 3.0)
    ds_ratio: float = bounded(MISSING, 0.05, 0.6)  # double-support share of the step period
    foot_spacing: float = bounded(0.12, 0.05, 0.4)  # lateral distance between the sole centres
    step_height: float = bounded(0.04, 0.0, 0.2)
    swing_margin: float = bounded(0.1, 0.0, 0.45)  # share of the swing at each end, no x motion
    zmp_offset_x: float = bounded(-0.015, -0.1, 0.1)  # ZMP ahead of the sole centre, m
    stand_time: float = bounded(3.0, 0.0, 60.0)  # >= both preview horizons of PatternConfig
    walk_until: float = math.inf
    start_steps: int = bounded(0, 0, 20)  # the first steps grow to the full length over these

    def __post_init__(self) -> None:
        check_fields(self, "gait")

    @property
    def step_length(self) -> float:
        """Distance between successive footsteps along x, m."""
        return self.speed * self.step_period

    @property
    def t_ds(self) -> float:
        return self.step_period * self.ds_ratio

    @property
    def t_ss(self) -> float:
        return self.step_period - self.t_ds


FAST_KMH = 2.8  # above this speed the walk starts gently and the waist is lower


def fast_gait(speed_kmh: float) -> tuple[int, float]:
    """(start steps, waist lowering m) for a speed: none up to FAST_KMH; above it the stride
    grows over the first 3 steps (from standing straight to full length, the first step of a
    3 km/h walk was judged by posture) and the waist is 5 cm per km/h lower (the longer steps
    need the reach: at 3.3 km/h a leg target was 0.6016 m of 0.6000 m), at most 6 cm."""
    if speed_kmh <= FAST_KMH:
        return 0, 0.0
    return 3, min(0.06, 0.05 * (speed_kmh - FAST_KMH))


# gaits measured to walk this model above FAST_KMH (bench/sweep_walk.py, 3 seeds): (km/h,
# step period s, double-support share). Faster steps with a shorter double support (0.026 s at
# 3.6 km/h): with the 2.8 km/h gait's 0.45 s and 0.10 s the measured ZMP was inside the soles
# 92.6 % of the ticks at 3.6 km/h, the support sole rocking onto its toe late in single support
# and slapping back with up to 800 N, the impact source's threshold
FAST_GAITS = ((FAST_KMH, 0.45, 0.10 / 0.45), (3.6, 0.43, 0.06), (4.0, 0.41, 0.07))


def default_gait(speed_kmh: float) -> tuple[float, float]:
    """Step period (s) and double-support ratio for a speed, interpolated between the gaits
    measured to walk this model: 1.35 km/h (0.30 m, 0.65 + 0.15 s) and 2.8 km/h (0.35 m,
    0.35 + 0.10 s), where the step length is interpolated and the period follows from it;
    above 2.8 km/h between the :data:`FAST_GAITS` (period and share interpolated)."""
    if speed_kmh > FAST_KMH:
        for (v0, p0, r0), (v1, p1, r1) in zip(FAST_GAITS, FAST_GAITS[1:], strict=False):
            if speed_kmh <= v1:
                w = (speed_kmh - v0) / (v1 - v0)
                return p0 + w * (p1 - p0), r0 + w * (r1 - r0)
        return FAST_GAITS[-1][1], FAST_GAITS[-1][2]  # (no run asks for more: MAX_SPEED_KMH)
    v = speed_kmh / 3.6
    w = min(max((speed_kmh - 1.35) / (2.8 - 1.35), 0.0), 1.0)
    length = 0.30 + w * 0.05
    ratio = 0.1875 + w * (0.10 / 0.45 - 0.1875)
    period = length / v if v > 0 else 0.8
    return min(max(period, 0.45), 1.2), ratio


@dataclass
class Footstep:
    """A planned step: ``side`` lands at ``position`` (sole centre on the floor) at ``t_land``."""

    side: str
    position: np.ndarray
    t_lift: float
    t_land: float
    start: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class GaitState:
    """The reference at one instant."""

    phase: Phase
    zmp: np.ndarray  # (2,)
    soles: dict[str, np.ndarray]  # sole positions (3,)
    sole_velocity: dict[str, np.ndarray]
    step_index: int  # steps begun so far
    support: str | None  # side on the floor in single support


class GaitPlan:
    """Straight-walk footsteps and the ZMP / swing-foot references of the plan."""

    def __init__(self, params: GaitParameters, origin: np.ndarray | None = None,
                 initial: dict[str, np.ndarray] | None = None, t0: float = 0.0,
                 first_step: int = 0, initial_zmp: np.ndarray | None = None) -> None:
        """A walk standing from ``t0`` (s) for ``params.stand_time``, then stepping until
        ``params.walk_until`` (s, the same clock). The feet start ``foot_spacing`` apart about
        ``origin``, or where ``initial`` puts them (sole positions, m: a walk on from where a
        stop left the robot, the rear foot stepping first); ``first_step``: the steps taken
        before (the plan's step indices go on from there); ``initial_zmp`` (x, y, m): the
        standing ZMP reference, from which the first step's double support shifts it to the
        support foot (a robot at rest elsewhere than over the middle of its feet: its CoM,
        which then need not go to the middle first), else the middle."""
        self.params = params
        self.origin = np.zeros(3) if origin is None else np.asarray(origin, dtype=float)
        self.t0 = float(t0)
        self.first_step = int(first_step)
        if initial is None:
            half = params.foot_spacing / 2.0
            self.initial = {
                "right": self.origin + np.array([0.0, -half, 0.0]),
                "left": self.origin + np.array([0.0, half, 0.0]),
            }
        else:
            self.initial = {s: np.asarray(initial[s], dtype=float).copy() for s in SIDES}
        self.initial_zmp = None if initial_zmp is None else np.asarray(initial_zmp, float)[:2]
        self.steps: list[Footstep] = []
        self._zmp_offset = np.array([params.zmp_offset_x, 0.0])
        self._plan()

    @property
    def t_first_step(self) -> float:
        """When the standing ends and the first step's double support begins, s."""
        return self.t0 + self.params.stand_time

    def _plan(self) -> None:
        p = self.params
        feet = {s: v.copy() for s, v in self.initial.items()}
        t = self.t_first_step
        # the rear foot first (side by side: the right, as the paper's walks start)
        side = "left" if feet["left"][0] < feet["right"][0] - 1e-9 else "right"
        if p.speed <= 0.0:
            self.t_end_walk = t
            return
        n = 0
        while True:
            last = t + p.step_period > p.walk_until
            other = other_side(side)
            target = feet[side].copy()
            if last:
                target[0] = feet[other][0]  # bring the feet together
            else:  # a start that grows the stride (fast walks) ends at the full length
                grow = min(1.0, (n + 1) / (p.start_steps + 1))
                target[0] = feet[other][0] + p.step_length * grow
            step = Footstep(side, target, t + p.t_ds, t + p.step_period, feet[side].copy())
            self.steps.append(step)
            feet[side] = target
            t += p.step_period
            n += 1
            side = other
            if last or n > 100000:
                break
        self.t_end_walk = t

    # ------------------------------------------------------------------ queries
    def _step_at(self, t: float) -> int:
        """Index of the step whose period contains t (-1 before the first, len after the last)."""
        p = self.params
        if t < self.t_first_step:
            return -1
        i = int((t - self.t_first_step) // p.step_period)
        return min(i, len(self.steps))

    def _feet_before(self, i: int) -> dict[str, np.ndarray]:
        feet = {s: v.copy() for s, v in self.initial.items()}
        # step i-1 moved one side, step i-2 the other: the two latest landings are enough
        for step in self.steps[max(0, i - 2) : i]:
            feet[step.side] = step.position.copy()
        return feet

    def zmp_at(self, t: float) -> np.ndarray:
        """ZMP reference: midpoint while standing, support sole centre in single support,
        a linear ramp between the two in double support."""
        i = self._step_at(t)
        if i < 0 or i >= len(self.steps):
            feet = self._feet_before(max(i, 0))
            if i < 0:
                return self._standing_zmp(feet)
            return 0.5 * (feet["right"][:2] + feet["left"][:2])
        step = self.steps[i]
        feet = self._feet_before(i)
        support = other_side(step.side)
        p_support = feet[support][:2] + self._zmp_offset
        # from where the robot stood, or the previous support foot: the one about to swing
        p_prev = (self._standing_zmp(feet) if i == 0
                  else feet[step.side][:2] + self._zmp_offset)
        if t < step.t_lift:
            s = (t - (step.t_lift - self.params.t_ds)) / self.params.t_ds
            return p_prev + s * (p_support - p_prev)
        if i == len(self.steps) - 1 and t >= step.t_lift:
            # final step: ramp towards the midpoint of the closed feet during its swing (the
            # standing reference after the walk, without the single-support offset)
            s = (t - step.t_lift) / (step.t_land - step.t_lift)
            mid = 0.5 * (feet[support][:2] + step.position[:2])
            return p_support + min(max(s - 0.5, 0.0) * 2.0, 1.0) * (mid - p_support)
        return p_support.copy()

    def _standing_zmp(self, feet: dict[str, np.ndarray]) -> np.ndarray:
        """The ZMP reference before the first step: ``initial_zmp`` (where the robot stood),
        else the middle of the feet."""
        if self.initial_zmp is not None:
            return self.initial_zmp.copy()
        return 0.5 * (feet["right"][:2] + feet["left"][:2])

    def state_at(self, t: float) -> GaitState:
        """Phase, ZMP reference and sole positions/velocities at time t."""
        i = self._step_at(t)
        zmp = self.zmp_at(t)
        if i < 0:
            feet = self._feet_before(0)
            return GaitState(Phase.STANDING, zmp, feet, _zero_vel(), self.first_step, None)
        if i >= len(self.steps):
            feet = self._feet_before(len(self.steps))
            return GaitState(Phase.STANDING, zmp, feet, _zero_vel(),
                             self.first_step + len(self.steps), None)
        step = self.steps[i]
        feet = self._feet_before(i)
        vel = _zero_vel()
        if t < step.t_lift:
            return GaitState(Phase.DOUBLE, zmp, feet, vel, self.first_step + i + 1, None)
        s = (t - step.t_lift) / (step.t_land - step.t_lift)
        pos, dpos = swing_trajectory(
            step.start, step.position, self.params.step_height, s, step.t_land - step.t_lift,
            self.params.swing_margin,
        )
        feet[step.side] = pos
        vel[step.side] = dpos
        support = other_side(step.side)
        phase = Phase.LEFT if support == "left" else Phase.RIGHT
        return GaitState(phase, zmp, feet, vel, self.first_step + i + 1, support)

    def soles_at(self, t: float) -> dict[str, np.ndarray]:
        """The sole positions of :meth:`state_at` alone (the pattern generator's IK needs
        nothing else, twice per tick)."""
        i = self._step_at(t)
        if i < 0:
            return self._feet_before(0)
        if i >= len(self.steps):
            return self._feet_before(len(self.steps))
        step = self.steps[i]
        feet = self._feet_before(i)
        if t < step.t_lift:
            return feet
        s = (t - step.t_lift) / (step.t_land - step.t_lift)
        feet[step.side] = swing_position(
            step.start, step.position, self.params.step_height, s, self.params.swing_margin
        )
        return feet

    def touchdown_times(self) -> list[float]:
        return [s.t_land for s in self.steps]


def _zero_vel() -> dict[str, np.ndarray]:
    return {"right": np.zeros(3), "left": np.zeros(3)}


def swing_position(
    start: np.ndarray, end: np.ndarray, height: float, s: float, margin: float = 0.1
) -> np.ndarray:
    """The position of :func:`swing_trajectory` alone, on plain floats (the same operations,
    element by element, without the velocity nor an array per step)."""
    s = min(max(s, 0.0), 1.0)
    a, b = margin, 1.0 - margin
    h = min(max((s - a) / (b - a), 0.0), 1.0)
    blend = 10 * h**3 - 15 * h**4 + 6 * h**5
    x0, y0, z0 = start.tolist()
    x1, y1, z1 = end.tolist()
    bump = 64.0 * s**3 * (1 - s) ** 3
    return np.array([x0 + blend * (x1 - x0), y0 + blend * (y1 - y0),
                     z0 + blend * (z1 - z0) + height * bump])


def swing_trajectory(
    start: np.ndarray,
    end: np.ndarray,
    height: float,
    s: float,
    duration: float,
    margin: float = 0.1,
) -> tuple[np.ndarray, np.ndarray]:
    """Swing-foot position and velocity at phase s in [0, 1].

    Horizontal: a quintic with zero velocity and acceleration at both ends, run between
    s = margin and 1 - margin so the foot lifts before it moves and is set down vertically.
    Vertical: a ``height * 64 s^3 (1-s)^3`` bump with zero velocity and acceleration at lift-off and
    touchdown.
    """
    s = min(max(s, 0.0), 1.0)
    a, b = margin, 1.0 - margin
    h = min(max((s - a) / (b - a), 0.0), 1.0)
    blend = 10 * h**3 - 15 * h**4 + 6 * h**5
    dblend = (30 * h**2 - 60 * h**3 + 30 * h**4) / (b - a) if a < s < b else 0.0
    pos = start + blend * (end - start)
    vel = dblend * (end - start) / duration
    bump = 64.0 * s**3 * (1 - s) ** 3
    dbump = 64.0 * (3 * s**2 * (1 - s) ** 3 - 3 * s**3 * (1 - s) ** 2)
    pos = pos.copy()
    pos[2] = start[2] + blend * (end[2] - start[2]) + height * bump
    vel = vel.copy()
    vel[2] = vel[2] + height * dbump / duration
    return pos, vel
