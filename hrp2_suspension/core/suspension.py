"""Suspension Motion Generator (Kaneko et al., §4.3, eqs 10-13) and the Motion Suspension System.

Basic Idea II: until t_s the Pattern Generator's references pass through untouched. At t_s the
reference feet, body position, body velocity and posture are memorised and the pattern is
*modified*, not regenerated: the body decelerates linearly to rest over T_e with the feet held
(eqs 10-11) and the legs follow by inverse kinematics (eq 12). Eq 13, the condition for the ZMP
reference to stay in the support polygon, is evaluated at t_s and reported.

The stop is one :class:`StopStrategy`; another (e.g. capture-point based) can be added behind the
same interface.

Beyond the paper: when the Pattern Generator is lost (judge source ``reference``) the stop may
start in single support. With a :class:`StepCompletion` the step in progress is finished first:
the CoM follows the linear inverted pendulum about the support foot's ZMP while the swing foot
lands where the step was going, and the linear deceleration (eqs 10-11) then starts in the
double support that follows. Without one (no step seen yet) the lifted foot is lowered where it
is over T_e with a smooth (zero end-speed) profile while the body decelerates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Protocol

import numpy as np

from .bounds import bounded, bounds_of, check_fields
from .errors import ParameterError, ReleaseRefused
from .gait import Phase
from .judge import JudgeInputs, JudgeOfSuspension, JudgeState
from .robot import GRAVITY, SIDES, RobotModel, other_side, rpy_to_matrix
from .types import References

STRATEGIES = ("linear_deceleration", "capture_point")  # the paper's (eqs 10-12); core/capture.py
# when the stop may begin once a Jflag is up: eq 9 (Aflag, the middle of double support) or at
# once, in any phase (a lifted foot then lands first)
GATES = ("aflag", "immediate")
LIFTED = 1e-3  # m: a memorised sole this much above the other is in the air and must land
SWING_CLEARANCE = 0.03  # m, extra height of a foot finishing a step (0 at both ends)
STEP_REACH = 0.2  # m, how far ahead of (or behind) the body a finishing step may land


T_E_MIN = 0.05  # s, the shortest T_e (0 stands for "chosen by eq 13": best_t_e)


@dataclass(frozen=True)
class SuspensionConfig:
    """Suspension Motion Generator settings (eqs 10-13)."""

    # T_e, s: time to bring the body to rest; 0: the one of eq 13's largest margin (best_t_e)
    t_e: float = bounded(0.3, 0.0, 2.0)
    alpha: float = bounded(0.12, 0.0, 0.5)  # alpha of eq 13, m: about half the foot length
    strategy: str = "linear_deceleration"
    gate: str = "aflag"

    def __post_init__(self) -> None:
        check_fields(self, "suspension")
        if 0.0 < self.t_e < T_E_MIN:
            raise ParameterError(f"suspension.t_e: {self.t_e} s is below {T_E_MIN} s (0: chosen "
                                 "by eq 13)")
        if self.strategy not in STRATEGIES:
            raise ParameterError(f"suspension.strategy: unknown stop strategy "
                                 f"'{self.strategy}' ({', '.join(STRATEGIES)})")
        if self.gate not in GATES:
            raise ParameterError(f"suspension.gate: unknown gate '{self.gate}' "
                                 f"({', '.join(GATES)})")


def best_t_e(z_c: float) -> float:
    """The T_e (s) with the largest margin in eq 13 at any body speed: its left side,
    z_c v / (g T_e) + T_e v / 2, is smallest where its derivative -z_c v / (g T_e^2) + v / 2
    vanishes, at T_e = sqrt(2 z_c / g) (0.41 s for z_c = 0.814 m), whatever v_y' is."""
    return math.sqrt(2.0 * z_c / GRAVITY)


def resolve_t_e(t_e: float, z_c: float) -> float:
    """``t_e`` (s), or :func:`best_t_e` for 0, kept inside SuspensionConfig's range."""
    maximum = bounds_of(SuspensionConfig, "t_e").maximum
    return t_e if t_e > 0.0 else min(max(best_t_e(z_c), T_E_MIN), maximum)


class SuspensionState(StrEnum):
    """Lifecycle of the Motion Suspension System (published on motion_suspension/status)."""

    WALKING = "walking"  # no Jflag: references pass through
    JUDGED = "judged"  # a Jflag latched, waiting for Aflag (Basic Idea III)
    SUSPENDING = "suspending"  # t_s <= t < t_s + T_e
    STOPPED = "stopped"  # body at rest in double support; the pattern is ignored


@dataclass(frozen=True)
class Eq13:
    """Both sides of eq 13 at t_s (m) and whether it holds."""

    lhs: float
    rhs: float
    v_y: float  # body speed along y' (the line joining the soles), m/s

    @property
    def satisfied(self) -> bool:
        return self.lhs <= self.rhs


@dataclass(frozen=True)
class StepCompletion:
    """Finish the step in progress: the swing foot reaches ``target`` (sole position, m)
    ``duration`` s after t_s; until then the CoM is a linear inverted pendulum about ``zmp``
    (x, y, m), the support foot's ZMP reference. ``foot``: the foot that steps when both are
    down at t_s (a capture step from double support); None: the lifted one."""

    duration: float
    target: np.ndarray
    zmp: np.ndarray
    foot: str | None = None


@dataclass(frozen=True)
class Memorised:
    """The references memorised at t_s (§4.3): p_Rfs, p_Lfs, p_bs, dp_bs/dt, phi_s."""

    t_s: float
    soles: dict[str, np.ndarray]
    sole_rpy: dict[str, np.ndarray]
    body_pos: np.ndarray
    body_vel: np.ndarray
    body_rpy: np.ndarray
    com_offset: np.ndarray  # CoM - body at t_s (the CoM moves with the body)
    completion: StepCompletion | None = None  # single support at t_s: finish the step first
    # m: how far the measured capture point lies beside the reference's at t_s (a push the
    # references know nothing of), where the capture-point source measures it; 0 otherwise
    measured_lateral_xi: float = 0.0

    @property
    def support(self) -> str | None:
        """The foot on the floor while the other is lifted at t_s or steps (None: both down)."""
        if self.completion is not None and self.completion.foot is not None:
            return other_side(self.completion.foot)
        z = {s: float(self.soles[s][2]) for s in SIDES}
        low = min(SIDES, key=lambda s: z[s])
        high = max(SIDES, key=lambda s: z[s])
        return low if z[high] - z[low] > LIFTED else None


class StopStrategy(Protocol):
    """How to bring the body to rest from the references memorised at t_s."""

    name: str

    def start(self, memorised: Memorised) -> Eq13: ...

    def references(self, t: float, template: References) -> References: ...

    def finished(self, t: float) -> bool: ...


def eq13(memorised: Memorised, t_e: float, z_c: float, alpha: float) -> Eq13:
    """z_c |v_y'| / (g T_e) + T_e / 2 |v_y'| <= |p_Rf - p_Lf|_xy / 2 + alpha (eq 13).

    y' joins the two soles (Fig 6(b)); v_y' is the instantaneous body speed along it at t_s
    (the walking mean speed wrongly predicts safety).
    """
    d = memorised.soles["right"][:2] - memorised.soles["left"][:2]
    dist = float(np.hypot(d[0], d[1]))
    axis = d / dist if dist > 1e-9 else np.array([1.0, 0.0])
    v_y = float(abs(np.dot(memorised.body_vel[:2], axis)))
    lhs = z_c * v_y / (GRAVITY * t_e) + t_e / 2.0 * v_y
    return Eq13(lhs=lhs, rhs=dist / 2.0 + alpha, v_y=v_y)


def pendulum_state(m: Memorised, z_c: float, tau: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body (position, velocity, acceleration) tau s after t_s while the CoM swings about the
    completion's ZMP p: c = p + (c0 - p) cosh(tau/T_c) + T_c v0 sinh(tau/T_c), with
    T_c = sqrt(z_c / g); the body height is held."""
    c = m.completion
    assert c is not None, "a pendulum phase needs a step completion"
    t_c = math.sqrt(z_c / GRAVITY)
    p = np.array([c.zmp[0], c.zmp[1], 0.0])
    com0 = m.body_pos + m.com_offset
    ch, sh = math.cosh(tau / t_c), math.sinh(tau / t_c)
    d = com0 - p
    com = p + d * ch + t_c * m.body_vel * sh
    vel = d / t_c * sh + m.body_vel * ch
    acc = (com - p) / t_c**2
    com[2], vel[2], acc[2] = com0[2], 0.0, 0.0
    return com - m.com_offset, vel, acc


def landing_soles(m: Memorised, t: float, t_e: float) -> tuple[dict[str, np.ndarray], str | None]:
    """Sole positions at t (held; a lifted one lands: at the completion's target over its
    duration, else where it is over ``t_e`` s) and the support foot while one is in the air."""
    soles = {s: m.soles[s].copy() for s in SIDES}
    support = m.support
    if support is None:
        return soles, None
    lifted = other_side(support)
    c = m.completion
    span = c.duration if c is not None else t_e
    target = c.target if c is not None else np.array(
        [m.soles[lifted][0], m.soles[lifted][1], m.soles[support][2]])
    u = min(max((t - m.t_s) / span, 0.0), 1.0)
    k = u * u * (3.0 - 2.0 * u)  # smoothstep: leaves and lands at rest
    travel = target - m.soles[lifted]
    soles[lifted] = m.soles[lifted] + k * travel
    # a foot that still has a way to go is lifted clear of the floor on the way
    reach = float(np.hypot(travel[0], travel[1]))
    soles[lifted][2] += SWING_CLEARANCE * min(1.0, reach / 0.1) * 4.0 * u * (1.0 - u)
    return soles, (support if u < 1.0 else None)


def stop_references(robot: RobotModel, m: Memorised, z_c: float, t: float,
                    template: References, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray,
                    sole_pos: dict[str, np.ndarray], support: str | None) -> References:
    """The references of a stop at t: the body (``pos``, ``vel``, ``acc``), the soles, the legs
    by eq 12 (a pose just out of reach is clamped to the stretched leg, never an exception in
    the middle of a stop) and the cart-table ZMP of the modified motion."""
    soles = {s: (sole_pos[s], rpy_to_matrix(m.sole_rpy[s])) for s in SIDES}
    joints = robot.legs_ik(pos, rpy_to_matrix(m.body_rpy), soles, strict=False)
    com = pos + m.com_offset
    zmp = com[:2] - z_c / GRAVITY * acc[:2]  # cart-table ZMP of the modified motion
    return replace(
        template,
        t=t,
        joints=joints,
        body_pos=pos,
        body_vel=vel,
        body_acc=acc,
        body_rpy=m.body_rpy.copy(),
        soles=sole_pos,
        sole_rpy={s: m.sole_rpy[s].copy() for s in SIDES},
        zmp=zmp,
        com=np.array([com[0], com[1], template.com[2]]),
        com_vel=vel.copy(),
        phase=Phase.DOUBLE if support is None else (
            Phase.RIGHT if support == "right" else Phase.LEFT),
        support=support,
    )


class LinearDecelerationStop:
    """The paper's stop: eqs 10-12 with T_e in seconds."""

    name = "linear_deceleration"

    def __init__(self, robot: RobotModel, t_e: float, z_c: float, alpha: float) -> None:
        if not (math.isfinite(t_e) and t_e > 0):
            raise ValueError(f"T_e must be > 0 s, got {t_e}")
        self.robot = robot
        self.t_e = t_e
        self.z_c = z_c
        self.alpha = alpha
        self.memorised: Memorised | None = None
        # where the deceleration of eqs 10-11 starts: (t, body position, body velocity)
        self._decel: tuple[float, np.ndarray, np.ndarray] | None = None

    def start(self, memorised: Memorised) -> Eq13:
        self.memorised = m = memorised
        c = m.completion
        if c is None:
            self._decel = (m.t_s, m.body_pos.copy(), m.body_vel.copy())
            return eq13(m, self.t_e, self.z_c, self.alpha)
        # the deceleration starts at the landing, from the pendulum's state there; eq 13 is
        # evaluated for that double support. The foot lands within reach of the body there.
        pos, vel, _ = self._pendulum(c.duration)
        target = c.target.copy()
        target[0] = float(np.clip(target[0], pos[0] - STEP_REACH, pos[0] + STEP_REACH))
        self.memorised = m = replace(m, completion=replace(c, target=target))
        self._decel = (m.t_s + c.duration, pos, vel)
        soles, _ = self.soles(m.t_s + c.duration)
        return eq13(replace(m, soles=soles, body_vel=vel), self.t_e, self.z_c, self.alpha)

    def _pendulum(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        assert self.memorised is not None, "start() first"
        return pendulum_state(self.memorised, self.z_c, tau)

    def body(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p_b^mod, dp_b^mod/dt, d2p_b^mod/dt2) at time t >= t_s (eqs 10-11; before them the
        step's completion, when there is one)."""
        m = self.memorised
        assert m is not None and self._decel is not None, "start() first"
        t_d, p_d, v_s = self._decel
        if t < t_d:
            return self._pendulum(t - m.t_s)
        tau = t - t_d
        if tau < self.t_e:
            vel = (self.t_e - tau) / self.t_e * v_s  # eq 10
            pos = (tau - tau * tau / 2.0 / self.t_e) * v_s + p_d  # eq 11
            acc = -v_s / self.t_e
        else:
            vel = np.zeros(3)
            pos = self.t_e / 2.0 * v_s + p_d
            acc = np.zeros(3)
        return pos, vel, acc

    def soles(self, t: float) -> tuple[dict[str, np.ndarray], str | None]:
        m = self.memorised
        assert m is not None, "start() first"
        return landing_soles(m, t, self.t_e)

    def references(self, t: float, template: References) -> References:
        m = self.memorised
        assert m is not None, "start() first"
        pos, vel, acc = self.body(t)
        sole_pos, support = self.soles(t)
        return stop_references(self.robot, m, self.z_c, t, template, pos, vel, acc, sole_pos,
                               support)

    def finished(self, t: float) -> bool:
        return self._decel is not None and t >= self._decel[0] + self.t_e


@dataclass(frozen=True)
class Stance:
    """Where a stop left the robot, at rest: what a walk starts again from (m, sim s)."""

    t: float  # the tick of the release
    soles: dict[str, np.ndarray]  # sole positions
    body_pos: np.ndarray


@dataclass(frozen=True)
class StopRecord:
    """One stop of a run that was released (the last stop stays in the judge's state)."""

    trigger: str | None
    t_judge: float | None
    t_s: float | None
    t_release: float


class MotionSuspensionSystem:
    """Judge of Suspension + Suspension Motion Generator, between Pattern Generator and
    Stabilizer (Fig 3-4). One :meth:`step` per pattern tick."""

    def __init__(self, judge: JudgeOfSuspension, strategy: StopStrategy,
                 gate: str = "aflag") -> None:
        """``gate``: ``aflag`` (eq 9) or ``immediate`` (the stop begins at the Jflag)."""
        if gate not in GATES:
            raise ParameterError(f"suspension.gate: unknown gate '{gate}' ({', '.join(GATES)})")
        self.judge = judge
        self.strategy = strategy
        self.gate = gate
        self.eq13: Eq13 | None = None
        self.memorised: Memorised | None = None
        self.last_output: References | None = None
        # set by the caller while the pattern is lost in single support: how to finish the step
        self.completion: StepCompletion | None = None
        # set by the caller with the capture-point source on (Memorised's field of that name)
        self.measured_lateral_xi = 0.0
        self.released: list[StopRecord] = []  # the stops released so far, oldest first

    @property
    def state(self) -> SuspensionState:
        j = self.judge.state
        if self.memorised is not None:
            if self.strategy.finished(j.t):
                return SuspensionState.STOPPED
            return SuspensionState.SUSPENDING
        return SuspensionState.JUDGED if j.jflag else SuspensionState.WALKING

    def judged_reference(self, ref: References) -> References:
        """The reference the sensors are judged against: the pattern's before t_s, the
        suspension's own output after it (the pattern is ignored once suspending)."""
        if self.memorised is not None and self.last_output is not None:
            return self.last_output
        return ref

    def request_stop(self) -> bool:
        """The operator terminal's stop request; True if it was new."""
        return self.judge.request_stop()

    def release_refusal(self) -> str | None:
        """Why a release cannot be granted now, or None: granted only at rest after a stop
        (state ``stopped``) with no error flag raised by the last tick (a stop by a fault is
        released once the fault has cleared)."""
        state = self.state
        if state is not SuspensionState.STOPPED:
            what = {SuspensionState.WALKING: "walking, not stopped",
                    SuspensionState.JUDGED: "judged, the stop has not begun",
                    SuspensionState.SUSPENDING: "still stopping"}[state]
            return f"refused: {what} (state {state.value})"
        raised = self.judge.raised()
        if raised:
            return ("refused: error flags still raised by "
                    + ", ".join(src.value for src in raised))
        return None

    def stance(self) -> Stance:
        """Where the stop's output holds the robot now (soles, body): what a walk goes on
        from after a release."""
        out = self.last_output
        if out is None:
            raise ReleaseRefused("refused: no tick has run yet")
        return Stance(t=self.judge.state.t, soles={s: out.soles[s].copy() for s in SIDES},
                      body_pos=out.body_pos.copy())

    def release(self, strategy: StopStrategy) -> Stance:
        """The operator's release (hrpsys-base's releaseMotion): the judge's counters, Jflags
        and Sflag cleared, the stop forgotten, ``strategy`` (a fresh one) for the next stop.
        Returns where the robot stands, for the Pattern Generator to walk on from. Raises
        ReleaseRefused with :meth:`release_refusal`'s reason."""
        reason = self.release_refusal()
        if reason is not None:
            raise ReleaseRefused(reason)
        stance = self.stance()
        j = self.judge.state
        self.released.append(StopRecord(j.trigger.value if j.trigger else None, j.t_judge,
                                        j.t_s, j.t))
        self.judge.release()
        self.strategy = strategy
        self.memorised = None
        self.eq13 = None
        self.completion = None
        return stance

    def step(self, ref: References, inputs: JudgeInputs) -> tuple[References, JudgeState]:
        """References for the Stabilizer: the pattern's until t_s, the suspension's after."""
        if self.memorised is None:
            state = self.judge.step(ref, inputs, immediate=self.gate == "immediate")
            if state.sflag:
                self.memorised = Memorised(
                    t_s=ref.t,
                    soles={s: ref.soles[s].copy() for s in SIDES},
                    sole_rpy={s: ref.sole_rpy[s].copy() for s in SIDES},
                    body_pos=ref.body_pos.copy(),
                    body_vel=ref.body_vel.copy(),
                    body_rpy=ref.body_rpy.copy(),
                    com_offset=np.array([ref.com[0], ref.com[1], 0.0]) - ref.body_pos * [1, 1, 0],
                    measured_lateral_xi=self.measured_lateral_xi,
                )
                if self.completion is not None and self.memorised.support is not None:
                    self.memorised = replace(self.memorised, completion=self.completion)
                self.eq13 = self.strategy.start(self.memorised)
                # the strategy may settle details (where a finishing step lands)
                self.memorised = getattr(self.strategy, "memorised", None) or self.memorised
        else:
            # after t_s the judge keeps its latched flags; the pattern is not used any more
            state = self.judge.step(self.judged_reference(ref), inputs)
        # Basic Idea II: until t_s the original pattern passes through untouched
        out = ref if self.memorised is None else self.strategy.references(ref.t, ref)
        self.last_output = out
        return out, state
