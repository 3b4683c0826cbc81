"""Pattern Generator: online two-stage ZMP preview control -> joint, ZMP, body and foot references.

One sample per ``tick`` (T = 5 ms). Stage 1 is the cart-table preview controller of Kajita 2003
driven by the footstep plan's ZMP reference. The cart-table ignores the legs' dynamics (3 cm RMS
multibody-ZMP error at 1.35 km/h, ~10 cm at 2.8 km/h on this model), so stage 2, also from
Kajita 2003, runs a second preview controller on the error between the reference ZMP and the
multibody ZMP of the stage-1 motion computed with the full model, and adds its CoM correction.
Stage 1 therefore runs ``N2 + 1`` samples ahead of the output; the standing phase covers that.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .bounds import bounded, check_fields
from .errors import ParameterError
from .gait import GaitParameters, GaitPlan
from .preview import PreviewController, SlidingWindow, preview_gains
from .robot import SIDES, RobotModel
from .types import References

ZMP_TABLE_BLOCK = 100  # samples of the plan's ZMP added to the table at a time (0.5 s)


@dataclass(frozen=True)
class PatternConfig:
    """Pattern generator settings."""

    dt: float = bounded(0.005, 0.0, 0.1, exclusive_minimum=True)  # T, s
    # stage-1 preview horizon, s (HRP-2: 1.6 s)
    preview_time: float = bounded(1.6, 0.0, 5.0, exclusive_minimum=True)
    second_stage_time: float = bounded(0.8, 0.0, 5.0)  # stage-2 horizon, s; 0 disables it
    body_height: float = bounded(0.70, 0.3, 1.5)  # waist height, m (within reach: the IK)
    q_e: float = bounded(1.0, 0.0, exclusive_minimum=True)
    r: float = bounded(1e-6, 0.0, exclusive_minimum=True)
    second_stage_gain: float = bounded(1.0, 0.0, 2.0)  # share of the stage-2 correction
    com_iterations: int = bounded(1, 0, 20)  # fixed-point steps placing the body under the CoM

    def __post_init__(self) -> None:
        check_fields(self, "pattern")
        if self.preview_time < self.dt:
            raise ParameterError(f"pattern.preview_time: {self.preview_time} s is shorter than "
                                 f"pattern.dt {self.dt} s")


PatternSample = References
"""The Pattern Generator's output for one tick is a :class:`References` sample."""


def multibody_zmp(robot: RobotModel, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """ZMP on z = 0 of the full model moving with (q, v, a), from the centroidal momentum rate.

    p_x = c_x - (c_z f_x + dL_y) / f_z,  p_y = c_y + (dL_x - c_z f_y) / f_z,
    f = m (c_ddot + g e_z), dL the rate of angular momentum about the CoM.
    """
    model, data = robot.model, robot.data
    pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
    com = data.com[0]
    dh = data.dhg
    f = dh.linear + np.array([0.0, 0.0, robot.mass * 9.81])
    dl = dh.angular
    return np.array(
        [com[0] - (com[2] * f[0] + dl[1]) / f[2], com[1] + (dl[0] - com[2] * f[1]) / f[2]]
    )


def _standing_offset(robot: RobotModel, plan: GaitPlan, config: PatternConfig) -> np.ndarray:
    """Body minus CoM (horizontal) standing at the plan's initial feet, converged once so that
    every later guess of the body starts close, m."""
    mid = 0.5 * (plan.initial["right"] + plan.initial["left"])
    rot = np.eye(3)
    soles = {s: (plan.state_at(0.0).soles[s], rot) for s in SIDES}
    body0, _ = robot.body_for_com(np.array([mid[0], mid[1], 0.0]),
                                  np.array([mid[0], mid[1], config.body_height]), rot, soles, 10)
    return body0[:2] - mid[:2]


def initial_configuration(robot: RobotModel, plan: GaitPlan, config: PatternConfig) -> np.ndarray:
    """The Pattern Generator's first configuration (Pinocchio q): CoM over the middle of the
    feet, standing. The same numbers as :attr:`PatternGenerator.initial`, without the preview
    gains, so the plant and the servo can start from it without building a generator."""
    offset0 = _standing_offset(robot, plan, config)
    mid = 0.5 * (plan.initial["right"] + plan.initial["left"])
    com = mid[:2].copy()
    offset = 2.0 * offset0 - offset0  # as the generator extrapolates its first guess
    rot = np.eye(3)
    soles = {s: (plan.state_at(0.0).soles[s], rot) for s in SIDES}
    body, joints = robot.body_for_com(
        np.array([com[0], com[1], 0.0]),
        np.array([com[0] + offset[0], com[1] + offset[1], config.body_height]), rot, soles,
        config.com_iterations)
    return robot.configuration(body, rot, joints)


class PatternGenerator:
    """Online pattern generator; call :meth:`tick` once per sample."""

    def __init__(self, robot: RobotModel, gait: GaitParameters, config: PatternConfig) -> None:
        self.robot = robot
        self.config = config
        self.gait = gait
        stance = robot.stance(config.body_height)
        self.z_c = float(stance["com"][2])
        self.body_height = config.body_height
        dt = config.dt
        self.n1 = int(round(config.preview_time / dt))
        self.n2 = int(round(config.second_stage_time / dt))
        if gait.stand_time + 1e-9 < (self.n1 + self.n2) * dt:
            raise ValueError(
                f"stand_time {gait.stand_time} s shorter than the preview horizons "
                f"{(self.n1 + self.n2) * dt:.3f} s: the first step would fall inside the window"
            )
        self.gains1 = preview_gains(dt, self.z_c, q_e=config.q_e, r=config.r, horizon=self.n1)
        self.gains2 = (preview_gains(dt, self.z_c, q_e=config.q_e, r=config.r, horizon=self.n2)
                       if self.n2 > 0 else None)
        self._rot = np.eye(3)
        self.k = 0  # output sample index
        plan = GaitPlan(gait)
        mid = 0.5 * (plan.initial["right"] + plan.initial["left"])
        self._start(plan, mid[:2], _standing_offset(robot, plan, config))
        self.initial = self._output_configuration()

    def _start(self, plan: GaitPlan, com_xy: np.ndarray, offset0: np.ndarray,
               origin: np.ndarray | None = None) -> None:
        """Preview from sample :attr:`k` on: the CoM at rest at ``com_xy`` (m) over the
        plan's feet, ``offset0`` the body's horizontal offset from it there (m). The stage-1
        preview works relative to ``origin`` (m; the world's by default): its truncated gains
        balance a constant reference only up to a small residual, which multiplies the
        distance from its origin (a preview started at rest 97 m down the floor flung the CoM
        24 cm in 0.2 s; walking there from the start, its integral had absorbed it)."""
        self.plan = plan
        self._origin = np.zeros(2) if origin is None else np.asarray(origin, dtype=float)[:2]
        self.stage1 = PreviewController(self.gains1, com_xy - self._origin)
        self.stage2 = PreviewController(self.gains2) if self.gains2 is not None else None
        self._zmp_base = self.k  # sample index of the ZMP table's first row
        self._zmp_table = np.zeros((0, 2))
        self.j1 = self.k  # stage-1 sample index
        lead = self.k + (self.n2 + 1 if self.stage2 is not None else 0)
        # stage-1 history for indices k .. j1: (cart state, q)
        self._s1: deque[tuple[np.ndarray, np.ndarray]] = deque()
        self._zmp_err = SlidingWindow(self.n2 + 2)  # e(j) = p_ref(j) - p_mb(j), j = k ..
        # body - CoM (horizontal) of the last two solves, per user, to extrapolate each guess
        self._body_offset = {u: (offset0.copy(), offset0.copy()) for u in ("stage1", "output")}
        state = self._world(self.stage1.state)
        q0 = self._solve(state[0], self.k * self.config.dt, "stage1")
        self._s1.append((state, q0))
        if self.stage2 is not None:
            self._zmp_err.append(np.zeros(2))  # e(0): standing still, the models agree
        while self.j1 < lead:
            self._advance_stage1()
        self._last_body: np.ndarray | None = None

    def restart(self, soles: dict[str, np.ndarray], body_pos: np.ndarray) -> None:
        """Walk on from a stance at rest: the feet at ``soles`` (sole positions, m, flat), the
        body at ``body_pos`` (m, upright), at the time of the last :meth:`tick` (where a stop
        left the robot, on an operator's release). The plan stands for ``stand_time`` and then
        steps, the rear foot first; the preview starts from the stance's CoM at rest, so the
        next references go on from the stance without a jump."""
        t0 = self.k * self.config.dt
        rot = self._rot
        body = np.asarray(body_pos, dtype=float)
        sole_frames = {s: (np.asarray(soles[s], dtype=float), rot) for s in SIDES}
        q = self.robot.configuration(body, rot, self.robot.legs_ik(body, rot, sole_frames))
        com = self.robot.com(q)[:2]
        # the ZMP reference from the CoM at rest (where the robot's ZMP is) to the feet's middle
        plan = GaitPlan(self.gait, initial=soles, t0=t0,
                        first_step=self.plan.state_at(t0).step_index, initial_zmp=com)
        self._start(plan, com, body[:2] - com, origin=com)

    # ------------------------------------------------------------------ internals
    def _soles(self, t: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        soles = self.plan.soles_at(t)
        return {s: (soles[s], self._rot) for s in SIDES}

    def _solve(self, com_xy: np.ndarray, t: float, user: str) -> np.ndarray:
        """Configuration q whose CoM is at com_xy with the plan's feet at time t."""
        last, before = self._body_offset[user]
        offset = 2.0 * last - before  # the offset moves smoothly: extrapolate it
        guess = np.array([com_xy[0] + offset[0], com_xy[1] + offset[1], self.body_height])
        target = np.array([com_xy[0], com_xy[1], 0.0])
        body, joints = self.robot.body_for_com(
            target, guess, self._rot, self._soles(t), self.config.com_iterations
        )
        self._body_offset[user] = (body[:2] - com_xy, last)
        return self.robot.configuration(body, self._rot, joints)

    def _window(self, j: int, n: int) -> np.ndarray:
        """p^ref_j .. p^ref_{j+n}, from a table of the plan's ZMP filled in blocks."""
        base = self._zmp_base
        end = j + n + 1
        if end - base > self._zmp_table.shape[0]:
            dt = self.config.dt
            start = base + self._zmp_table.shape[0]
            # a short block at a time: each costs its tick ~3.5 us per sample (2000 at once
            # stalled a realtime tick for 7 ms every 10 s)
            extra = np.array([self.plan.zmp_at(i * dt)
                              for i in range(start, end + ZMP_TABLE_BLOCK)]) - self._origin
            # the rows before the stage-1 sample's predecessor are never asked for again: gone,
            # or the table grows with the run (and each block copies it whole)
            drop = max(0, min(j, self.j1) - 1 - base)
            self._zmp_table = np.vstack([self._zmp_table[drop:], extra])
            self._zmp_base = base = base + drop
        return self._zmp_table[j - base:end - base]

    def _world(self, state: np.ndarray) -> np.ndarray:
        """A copy of a stage-1 cart state (position, velocity, acceleration) in the world."""
        out = state.copy()
        out[0] += self._origin
        return out

    def _advance_stage1(self) -> None:
        dt = self.config.dt
        state = self._world(self.stage1.step(self._window(self.j1, self.n1)))
        self.j1 += 1
        q = self._solve(state[0], self.j1 * dt, "stage1")
        self._s1.append((state, q))
        if self.stage2 is not None and len(self._s1) >= 3:
            q0, q1, q2 = self._s1[-3][1], self._s1[-2][1], self._s1[-1][1]
            model = self.robot.model
            v = pin.difference(model, q0, q2) / (2 * dt)
            a = (pin.difference(model, q1, q2) - pin.difference(model, q0, q1)) / dt**2
            j = self.j1 - 1
            p_mb = multibody_zmp(self.robot, q1, v, a)
            self._zmp_err.append(self._window(j, 0)[0] + self._origin - p_mb)

    def _output_configuration(self) -> np.ndarray:
        """q at output index k (stage 1 plus the stage-2 correction)."""
        state1 = self._s1[0][0]
        com = state1[0].copy()
        if self.stage2 is not None:
            com += self.config.second_stage_gain * self.stage2.state[0]
        return self._solve(com, self.k * self.config.dt, "output")

    # ------------------------------------------------------------------ public
    @property
    def dt(self) -> float:
        return self.config.dt

    def tick(self) -> PatternSample:
        """Advance one sample and return the references at the new time."""
        dt = self.config.dt
        if self.stage2 is not None:
            # invariant: _zmp_err holds e(k .. k + N2), the window stage 2 needs now
            self.stage2.step(self._zmp_err.view())
            self._zmp_err.popleft()
        self._advance_stage1()
        self._s1.popleft()
        self.k += 1
        # whole microseconds, as a message stamp carries it: both wirings see the same t
        t = round(self.k * dt * 1e6) * 1000 / 1e9
        q = self._output_configuration()
        body = q[:3].copy()
        joints = self.robot.joints_of(q)
        state1 = self._s1[0][0]
        com_state = state1.copy()
        if self.stage2 is not None:
            com_state = com_state + self.config.second_stage_gain * self.stage2.state
        body_vel = np.zeros(3)
        if self._last_body is not None:
            body_vel = (body - self._last_body) / dt
        self._last_body = body
        gait = self.plan.state_at(t)
        body_acc = np.array([com_state[2, 0], com_state[2, 1], 0.0])
        return PatternSample(
            t=t,
            joints=joints,
            body_pos=body,
            body_vel=body_vel,
            body_acc=body_acc,
            body_rpy=np.zeros(3),
            soles={s: gait.soles[s].copy() for s in SIDES},
            sole_rpy={s: np.zeros(3) for s in SIDES},
            zmp=gait.zmp.copy(),
            com=np.array([com_state[0, 0], com_state[0, 1], self.z_c]),
            com_vel=np.array([com_state[1, 0], com_state[1, 1], 0.0]),
            phase=gait.phase,
            support=gait.support,
            step_index=gait.step_index,
        )
