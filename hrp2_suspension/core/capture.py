"""A capture-point stop, beside the paper's linear deceleration (its §6 leaves faster walking as
future work): from any phase, at most one step.

Linear inverted pendulum of height z_c, omega = sqrt(g / z_c); the capture point (Pratt et al.
2006) is xi = c + c_dot / omega. With the ZMP held at p the capture point moves as
xi_dot = omega (xi - p): held at xi itself, the capture point stays and the CoM comes to rest on
it, whatever the speed, as long as xi lies in the support polygon. That needs only
c_dot / omega <= D (about 3.6 km/h with D = 0.29 m here), where eq 13's linear deceleration needs
its T_e and stops at most about 2.6 km/h.

- Double support at t_s: the ZMP is put at the capture point, clipped into the support polygon
  inset by ``margin``, and the CoM follows c(tau) = p + (A + B tau) e^(-omega tau) with
  A = c_0 - p, B = c_dot_0 + omega A (c and c_dot continuous at t_s; B = 0 when xi was inside:
  the ZMP then stays at p; otherwise the ZMP it needs starts beyond p and the stop may fail:
  the result says so).
- Single support at t_s: the step is finished (the CoM swings about the support foot's ZMP while
  the swing foot lands, as :class:`~hrp2_suspension.core.suspension.StepCompletion` says); the
  landing is chosen so that the capture point at the landing lies in the middle of the new
  double support along the walk (the soles centred on it) and inside it across, within
  ``max_step`` of the support sole and ``reach`` of the body there, never overlapping the
  support sole (Koolen et al. 2012's
  one-step capturability, as auto_stabilizer and Morisawa et al. 2005 choose landings); the
  double-support stop above follows. A walking foot already touching down, with the capture
  point then too near its edge to be held, is set down at once and the other foot steps.

The stop is planned from the references at t_s, as the paper's is. Planning it from the judge's
measured capture point instead (the reference keeping its CoM position and taking the velocity
that gives it the measured capture point) held fewer runs: 5 of 11 against 8 of 11 (pushes of
20 and 40 N s three ways at 1.35 km/h, operator and obstacle at 1.35 and 2.8 km/h, impact at
2.8 km/h; measured here), so it is not done; only the lateral velocity is taken from it, where
the capture-point source measures it (a sideways push). The body height and posture are held
and the legs follow by the same inverse kinematics as eq 12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .geometry import clip_to_polygon, signed_distance, sole_corners, support_polygon
from .robot import GRAVITY, SIDES, RobotModel, other_side
from .suspension import (
    Eq13,
    Memorised,
    StepCompletion,
    best_t_e,
    eq13,
    landing_soles,
    pendulum_state,
    stop_references,
)
from .types import References

CP_MARGIN = 0.02  # m, the capture point is held this far inside the support polygon
# m, longest landing ahead of (or behind) the support sole: about the longest walking step
# (0.43 m at 3.6 km/h); 0.40 m left the capture point at the toe of a landing after a 1 cm
# object at 3.6 km/h, the body pitched forward by it (3 of 8 fell, measured)
MAX_STEP = 0.45
# m, farthest landing ahead of (or behind) the body: the leg reaches about 0.38 m forward of the
# hip at the walking waist height; 0.2 m (the finishing step of a lost pattern) left the capture
# point uncovered after 4 of 8 operator requests at 3.4 km/h, 0.28-0.35 m after none (measured)
CP_REACH = 0.30
# m: a swing foot this close to the floor at t_s lands where it is when the capture point is
# covered from there (it may touch down before its reference does; moved on, it would make a
# second step: measured at 1.35 km/h, 5 mm up at t_s, touching down at once; limiting the
# retargeting by the time left instead, at 1 m/s, made the fast stops fall)
NEAR_FLOOR = 0.01
# s, a capture step from double support (about a walking single support: 0.40 s at 3.6 km/h,
# where 0.45 s let the capture point run beyond the step at 2 of 8 operator requests)
STEP_TIME = 0.38
STEP_K_OMEGAS = 0.25  # double support: a step when the capture point can come back slower
SETTLE_OMEGAS = 5.0  # the stop is over after 5 / omega s (the CoM speed down to e^-5)


def capture_point(com: np.ndarray, com_vel: np.ndarray, z_c: float) -> np.ndarray:
    """xi = c + c_dot / omega (x, y; m), omega = sqrt(g / z_c)."""
    if not z_c > 0.0:
        raise ValueError(f"z_c {z_c} m: the pendulum height must be positive")
    omega = math.sqrt(GRAVITY / z_c)
    return np.asarray(com[:2], dtype=float) + np.asarray(com_vel[:2], dtype=float) / omega


def choose_landing(support_sole: np.ndarray, planned: np.ndarray, xi: np.ndarray,
                   body_x: float, half_length: float, half_width: float,
                   margin: float = CP_MARGIN, max_step: float = MAX_STEP,
                   reach: float = CP_REACH, max_shift: float = math.inf,
                   swing_x: float | None = None) -> np.ndarray:
    """Where the swing sole lands (x, y, z; m) so that the capture point ``xi`` at the landing
    lies, ``margin`` inside, in the new double support: along x the soles centred on it, within
    ``max_step`` of the support sole, ``reach`` of the body (``body_x``) and ``max_shift`` of
    the swing foot's x now (``swing_x``; the planned x when None); across, the planned y,
    moved under a capture point beyond the support sole on the swing foot's side (the sole
    centred on it: at its edge, 20 N s sideways pushes fell over it; a
    capture point beyond the support sole on its other side cannot be covered by one step:
    the crossing step is not taken), then moved out to a sole's width (2 ``half_width``) from
    the support sole where the soles would overlap; at the support sole's height."""
    # along x: the two soles centred on the capture point (the double support then holds it
    # with the most margin both ways; the planned walking step would put it near one end)
    x = 2.0 * float(xi[0]) - float(support_sole[0])
    here = float(planned[0]) if swing_x is None else swing_x
    x = float(np.clip(x, here - max_shift, here + max_shift))
    x = float(np.clip(x, support_sole[0] - max_step, support_sole[0] + max_step))
    x = float(np.clip(x, body_x - reach, body_x + reach))
    y = float(planned[1])
    side = 1.0 if y >= support_sole[1] else -1.0  # the swing foot's side of the support sole
    across = half_width - margin
    if side * (xi[1] - support_sole[1]) > across:  # pushed towards the swing side: cover it
        y = max(y, float(xi[1])) if side > 0 else min(y, float(xi[1]))
    y = float(np.clip(y, support_sole[1] - max_step, support_sole[1] + max_step))
    # the soles must not overlap: beside each other (closer than a sole's length along x),
    # at least a sole's width apart across
    if abs(x - support_sole[0]) < 2.0 * half_length and abs(y - support_sole[1]) < 2.0 * half_width:
        y = float(support_sole[1]) + side * 2.0 * half_width
    return np.array([x, y, float(support_sole[2])])


@dataclass(frozen=True)
class CapturePlan:
    """The double support's stop as a capture-point (DCM) trajectory, x and y alike:
    xi_d(tau) = x_f + D e^(-k tau), D = xi_0 - x_f, with the ZMP
    p(tau) = xi_d - xi_d' / omega = x_f + D (1 + k / omega) e^(-k tau) (inside the polygon: k is
    chosen so that p(0) is), and the CoM from c' = omega (xi_d - c):
    c(tau) = x_f + D r e^(-k tau) + (c_0 - x_f - D r) e^(-omega tau), r = omega / (omega - k),
    continuous in position and velocity at tau = 0. k = 0 holds the capture point where it is.
    """

    x_f: np.ndarray  # where the CoM comes to rest (the polygon's centre when reachable), m
    d: np.ndarray  # xi_0 - x_f, m
    c0: np.ndarray  # CoM at the hold's start, m
    k: float  # 1/s, how fast the capture point is brought to x_f
    omega: float  # 1/s
    settle: float  # s until the stop counts as over (both exponentials down to e^-5, e^-4)

    def state(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM position, velocity, acceleration (x, y) tau s into the hold."""
        w, k = self.omega, self.k
        r = w / (w - k)
        fast = self.c0 - self.x_f - self.d * r
        ek, ew = math.exp(-k * tau), math.exp(-w * tau)
        com = self.x_f + self.d * r * ek + fast * ew
        vel = -k * self.d * r * ek - w * fast * ew
        acc = k * k * self.d * r * ek + w * w * fast * ew
        return com, vel, acc

    def zmp(self, tau: float) -> np.ndarray:
        return self.x_f + self.d * (1.0 + self.k / self.omega) * math.exp(-self.k * tau)


MAX_K_OMEGAS = 0.5  # the capture point moves at most at omega / 2 (k < omega keeps r finite)


def plan_capture(com: np.ndarray, vel: np.ndarray, xi: np.ndarray, inside: np.ndarray,
                 omega: float) -> CapturePlan:
    """The stop for CoM ``com``, velocity ``vel``, capture point ``xi`` over the polygon
    ``inside`` (already inset by the margin): the capture point brought to the polygon's centre
    as fast as the ZMP that needs stays inside (at most omega / 2); held where it is when it is
    at the edge or outside (then not capturable in this double support: the ZMP needed lies
    beyond the feet; :class:`CapturePointStop` steps first where it can)."""
    centre = inside.mean(axis=0)
    if signed_distance(xi, inside) < 0.0:
        # not capturable here: the pendulum's own stop would need its ZMP at xi, beyond the
        # feet (the stabilizer can only clip it): the reference stays that motion, continuous,
        # and the result shows whether the robot kept up
        return _hold_at(xi, com, omega)
    d = xi - centre
    # the largest s with centre + s d inside: p(0) = centre + d (1 + k / omega) must be there
    lo, hi = 1.0, 1.0 + MAX_K_OMEGAS
    if signed_distance(centre + hi * d, inside) >= 0.0:
        lo = hi
    else:
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if signed_distance(centre + mid * d, inside) >= 0.0 else (lo, mid)
    k = (lo - 1.0) * omega
    if k <= 1e-9:
        return _hold_at(xi, com, omega)
    return CapturePlan(x_f=centre, d=d, c0=com.copy(), k=k, omega=omega,
                       settle=max(SETTLE_OMEGAS / omega, 4.0 / k))


def _hold_at(xi: np.ndarray, com: np.ndarray, omega: float) -> CapturePlan:
    """The capture point held where it is (k = 0): the CoM comes to rest on it."""
    return CapturePlan(x_f=xi.copy(), d=np.zeros(2), c0=com.copy(), k=0.0, omega=omega,
                       settle=SETTLE_OMEGAS / omega)


class CapturePointStop:
    """The capture-point stop (``suspension.strategy: capture_point``)."""

    name = "capture_point"

    def __init__(self, robot: RobotModel, z_c: float, alpha: float,
                 margin: float = CP_MARGIN) -> None:
        if not z_c > 0.0:
            raise ValueError(f"z_c {z_c} m: the pendulum height must be positive")
        self.robot = robot
        self.z_c = z_c
        self.alpha = alpha  # eq 13's, for the report
        self.margin = margin
        self.omega = math.sqrt(GRAVITY / z_c)
        self.t_e = SETTLE_OMEGAS / self.omega  # s from the double support's start to rest
        self.memorised: Memorised | None = None
        self.plan: CapturePlan | None = None  # the double support's capture-point motion
        self.xi_start: np.ndarray | None = None  # the capture point when the hold began
        self._hold: float | None = None  # s, when the double-support stop (plan) begins

    def _polygon(self, soles: dict[str, np.ndarray], m: Memorised, inset: float) -> np.ndarray:
        g = self.robot.geometry
        yaw = {s: float(m.sole_rpy[s][2]) for s in SIDES}
        return support_polygon(soles, yaw, list(SIDES), g.sole_half_length, g.sole_half_width,
                               inset)

    def _capture_step(self, m: Memorised, xi: np.ndarray) -> StepCompletion:
        """A step from double support: the foot farther from the capture point ``xi`` steps
        (the one beside it when it lies out beside a sole) over STEP_TIME s while the ZMP
        stays as near the capture point as the other sole allows (the capture point runs away
        from it the least); it is aimed at where the capture point will be then
        (:func:`choose_landing` settles the landing)."""
        g = self.robot.geometry
        foot = max(SIDES, key=lambda s: float(np.hypot(*(m.soles[s][:2] - xi))))
        # a capture point out beside a sole (a sideways push): that foot steps out under it,
        # the other one could only cross in front of it
        across = g.sole_half_width - self.margin
        # (across in world y: the walks here go along x)
        outer = max(SIDES, key=lambda s: float(m.soles[s][1]))  # the left one
        inner = min(SIDES, key=lambda s: float(m.soles[s][1]))
        if xi[1] > m.soles[outer][1] + across:
            foot = outer
        elif xi[1] < m.soles[inner][1] - across:
            foot = inner
        support = other_side(foot)
        sole = sole_corners(m.soles[support], float(m.sole_rpy[support][2]),
                            g.sole_half_length, g.sole_half_width, self.margin)
        p = xi.copy() if signed_distance(xi, sole) >= 0.0 else clip_to_polygon(xi, sole)
        xi_end = p + (xi - p) * math.exp(self.omega * STEP_TIME)
        target = np.array([xi_end[0], m.soles[foot][1], m.soles[support][2]])
        return StepCompletion(duration=STEP_TIME, target=target, zmp=p, foot=foot)

    def _at_t_s(self, m: Memorised) -> tuple[np.ndarray, np.ndarray]:
        """The memorised CoM (x, y; m) and its capture point at t_s."""
        com = (m.body_pos + m.com_offset)[:2]
        return com, capture_point(com, m.body_vel, self.z_c)

    def _step_if_needed(self, m: Memorised) -> Memorised:
        """Double support: ``m`` with a capture step to take when, held where it is, the
        capture point would leave too little margin (or is outside already)."""
        com, xi = self._at_t_s(m)
        plan = plan_capture(com, np.asarray(m.body_vel[:2], dtype=float), xi,
                            self._polygon(m.soles, m, self.margin), self.omega)
        if plan.k < STEP_K_OMEGAS * self.omega:
            return replace(m, completion=self._capture_step(m, xi))
        return m

    def start(self, memorised: Memorised) -> Eq13:
        m = memorised
        beside = m.measured_lateral_xi
        absorbed = self.robot.geometry.sole_half_width - self.margin
        if math.isfinite(beside) and abs(beside) > absorbed:
            # pushed sideways, the capture point off by more than a sole absorbs: the references
            # know nothing of it, the measured capture point does; across the walk the stop
            # plans for the velocity that puts the capture point there, the CoM held (measured
            # along it too, the stop held fewer runs: see the module's docstring)
            vel = m.body_vel.copy()
            vel[1] += self.omega * beside
            m = memorised = replace(m, body_vel=vel, measured_lateral_xi=0.0)
        if m.completion is None and m.support is None:
            m = self._step_if_needed(m)
        c = m.completion
        t_hold, pos, vel = m.t_s, m.body_pos, m.body_vel
        landing = False  # a walking foot touching down where it is
        touching = False  # a walking foot about to touch down (where it is or not)
        if c is not None:  # single support: land where the capture point will be
            pos, vel, _ = pendulum_state(m, self.z_c, c.duration)
            support = m.support
            assert support is not None, "a step to finish needs a lifted foot"
            xi = capture_point(pos + m.com_offset, vel, self.z_c)
            g = self.robot.geometry
            swing = c.foot or other_side(support)
            here = np.array([m.soles[swing][0], m.soles[swing][1], m.soles[support][2]])
            covered = signed_distance(xi, self._polygon({support: m.soles[support],
                                                         swing: here}, m, self.margin)) >= 0
            # (a capture step's foot is on the floor because it has not lifted yet)
            touching = (c.foot is None
                        and m.soles[swing][2] - m.soles[support][2] < NEAR_FLOOR)
            landing = touching and covered
            # a walking step to finish may land as far as the walk planned it (0.43 m at
            # 3.6 km/h): pulled back to MAX_STEP, the capture point was left at the new toe
            walked = (abs(float(c.target[0]) - float(m.soles[support][0])) if c.foot is None
                      else 0.0)
            target = choose_landing(
                m.soles[support], c.target, xi, float(pos[0]), g.sole_half_length,
                g.sole_half_width, self.margin, max_step=max(MAX_STEP, walked),
                max_shift=0.0 if landing else math.inf, swing_x=float(m.soles[swing][0]))
            m = replace(m, completion=replace(c, target=target))
            t_hold = m.t_s + c.duration
        self.memorised = m
        soles, _ = landing_soles(m, math.inf, STEP_TIME)  # both down once the hold begins
        com = (pos + m.com_offset)[:2]
        xi = capture_point(com, vel, self.z_c)
        inside = self._polygon(soles, m, self.margin)
        self.xi_start = xi
        self.plan = plan_capture(com, np.asarray(vel[:2], dtype=float), xi, inside, self.omega)
        if touching and self.plan.k < STEP_K_OMEGAS * self.omega:
            # the walking foot touches down (where it is, or where it was going when that did
            # not cover the capture point either) with the capture point too near its edge to
            # be held there (3.6 km/h: at the front toe, and the robot tipped over it; 4.0
            # km/h: beyond the longest step): set down now, the other foot takes the one step
            down = {s: memorised.soles[s].copy() for s in SIDES}
            down[swing][2] = memorised.soles[support][2]
            m = replace(memorised, soles=down, completion=None)
            return self.start(replace(m, completion=self._capture_step(m, self._at_t_s(m)[1])))
        self.t_e = self.plan.settle
        self._hold = t_hold
        return eq13(replace(m, soles=soles, body_vel=vel), best_t_e(self.z_c), self.z_c,
                    self.alpha)

    @property
    def capture_margin(self) -> float | None:
        """Signed distance (m) of the capture point inside the double-support polygon when the
        hold began (negative: outside, not stoppable by the ZMP alone)."""
        if self.xi_start is None or self.memorised is None or self._hold is None:
            return None
        soles, _ = landing_soles(self.memorised, math.inf, STEP_TIME)
        return float(signed_distance(self.xi_start, self._polygon(soles, self.memorised, 0.0)))

    def body(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body (position, velocity, acceleration) at t >= t_s."""
        m = self.memorised
        assert m is not None and self._hold is not None and self.plan is not None, \
            "start() first"
        t_h = self._hold
        if t < t_h:
            return pendulum_state(m, self.z_c, t - m.t_s)
        com, vel, acc = self.plan.state(min(t - t_h, self.t_e))
        if t - t_h >= self.t_e:
            vel, acc = np.zeros(2), np.zeros(2)
        z = float(m.body_pos[2])
        pos = np.array([com[0] - m.com_offset[0], com[1] - m.com_offset[1], z])
        return pos, np.array([vel[0], vel[1], 0.0]), np.array([acc[0], acc[1], 0.0])

    def references(self, t: float, template: References) -> References:
        m = self.memorised
        assert m is not None, "start() first"
        pos, vel, acc = self.body(t)
        # a lifted foot with no step to finish lands where it is in STEP_TIME
        soles, support = landing_soles(m, t, STEP_TIME)
        return stop_references(self.robot, m, self.z_c, t, template, pos, vel, acc, soles,
                               support)

    def finished(self, t: float) -> bool:
        return self._hold is not None and t >= self._hold + self.t_e
