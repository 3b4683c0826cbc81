"""Stabilizer: ZMP feedback on the references -> joint commands (every 5 ms).

A Kajita-style law in the frame of the supporting foot (as hrpsys-base's Stabilizer):

    p_d = p_ref + k1 (c_ref - c_act) + k2 (dc_ref - dc_act) + k3 (p_ref - p_act)

with the actual CoM from the encoders and the estimated body attitude, the actual ZMP from the two
foot F/T sensors. p_d is realised at the feet, not by moving the body: it is split into foot loads
and local foot ZMPs, tracked by ankle damping control (foot-orientation offsets in the leg IK) and
by foot-force-difference control (foot height offsets). The body keeps its reference attitude.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from .estimation import CoMEstimator, zmp_from_feet
from .geometry import clip_to_polygon, inside_rectangle, support_polygon
from .robot import SIDES, RobotModel, _is_identity, matrix_to_rpy, rot_x, rot_y, rpy_to_matrix
from .types import FootWrench, References


@dataclass(frozen=True)
class StabilizerConfig:
    """Gains of the feedback law; see the module docstring for the equations."""

    dt: float = 0.005
    k_cog: float = -1.41429 * 0.9  # k1
    k_cog_vel: float = -0.404082 * 0.9  # k2
    k_zmp: float = -0.18 * 0.9  # k3
    com_vel_cutoff: float = 10.0  # Hz, low-pass on the actual CoM velocity
    sole_inset: float = 0.01  # m, p_d kept this far inside the sole in single support
    damping_gain: float = 50.0  # D, Nm s/rad
    damping_time: float = 1.5  # T, s (return-to-zero time constant)
    ankle_limit: float = 0.2  # rad
    contact_force: float = 50.0  # N, a foot below this is not under damping control
    force_diff_gain: float = 8000.0  # N s/m
    force_diff_time: float = 1.0  # s
    force_diff_limit: float = 0.03  # m


def _rot_y_x(pitch: float, roll: float) -> np.ndarray:
    """rot_y(pitch) @ rot_x(roll) written out: each entry is a single product (the others
    are structural zeros), so this equals the matrix product exactly, without two BLAS calls."""
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    return np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])


class Stabilizer:
    """ZMP feedback; :meth:`step` once per 5 ms with the latest sensor data."""

    def __init__(self, robot: RobotModel, config: StabilizerConfig) -> None:
        self.robot = robot
        self.config = config
        self.ankle = {s: np.zeros(2) for s in SIDES}  # (pitch, roll) offsets, rad
        self.height = 0.0  # foot-force-difference offset z, m
        self.com_estimator = CoMEstimator(robot)
        self.act_com = np.zeros(3)
        self.act_zmp: np.ndarray | None = None
        self.zmp_cmd = np.zeros(2)
        self.attitude_used = np.zeros(2)

    def kinematic_attitude(
        self, ref: References, joints: np.ndarray, wrenches: dict[str, FootWrench]
    ) -> np.ndarray:
        """Body (roll, pitch) from the encoders alone: R_body = R_sole (R_sole in body)^T for the
        more loaded sole, taken flat on the floor with its reference yaw."""
        side = max(SIDES, key=lambda s: float(wrenches[s].force[2]))
        robot = self.robot
        robot.forward(robot.configuration(np.zeros(3), np.eye(3), joints))
        _, sole_in_body = robot.sole_pose(side)
        body = rpy_to_matrix(np.array([0.0, 0.0, ref.sole_rpy[side][2]])) @ sole_in_body.T
        return matrix_to_rpy(body)[:2]

    def _clip_to_support(self, p: np.ndarray, ref: References, inset: float) -> np.ndarray:
        """p clipped into the reference support polygon (inset): the support sole in single
        support, the convex hull of both soles otherwise."""
        g = self.robot.geometry
        sides = [ref.support] if ref.support is not None else list(SIDES)
        hl, hw = g.sole_half_length - inset, g.sole_half_width - inset
        # inside one sole is inside the polygon: no hull in the common case
        if any(inside_rectangle(p, ref.soles[s], ref.sole_rpy[s][2], hl, hw) for s in sides):
            return p
        yaw = {s: float(ref.sole_rpy[s][2]) for s in sides}
        polygon = support_polygon(ref.soles, yaw, sides, g.sole_half_length, g.sole_half_width,
                                  inset)
        return clip_to_polygon(p, polygon)

    def step(
        self,
        ref: References,
        attitude: np.ndarray | None,
        joints: np.ndarray,
        wrenches: dict[str, FootWrench],
        stand_in: Collection[str] = (),
    ) -> np.ndarray:
        """Joint command (12, rad) from references, body (roll, pitch), encoders and F/T.

        ``attitude`` None means the IMU is not to be trusted (stale or invalid): the body
        attitude is then taken from the encoders, assuming the more loaded sole is flat.
        ``stand_in``: the feet whose wrench is a stand-in for a faulty sensor's (a load, no
        centre of pressure): their ankle damping fades out and no measured ZMP is fed back.
        """
        c = self.config
        robot = self.robot
        dt = c.dt
        if attitude is None:
            attitude = self.kinematic_attitude(ref, joints, wrenches)
        self.attitude_used = np.asarray(attitude, dtype=float)[:2].copy()
        # --- actual CoM and feet in the frame of the reference support ----------------------
        act_com, shift, soles_b = self.com_estimator.update(ref, attitude, joints, dt,
                                                            c.com_vel_cutoff)
        act_l = act_com.tolist()
        vel_x, vel_y = self.com_estimator.velocity.tolist()
        self.act_com = act_com
        # --- actual ZMP from the foot F/T sensors ------------------------------------------
        cops: dict[str, np.ndarray | None] = {}
        fz: dict[str, float] = {}
        local_cop: dict[str, np.ndarray | None] = {}
        for s in SIDES:
            pos, rot = soles_b[s]
            w = wrenches[s]
            cop = None if s in stand_in else robot.foot_cop(s, w.force, w.torque)
            local_cop[s] = cop
            f_world = rot @ w.force
            fz[s] = float(f_world[2])
            cops[s] = None if cop is None else (pos + shift + rot @ np.array([cop[0], cop[1], 0]))
        act_zmp = self.act_zmp = None if stand_in else zmp_from_feet(cops, fz)
        # --- the ZMP law (plain floats, the same operations as on the 2-vectors) ------------
        zmp_x, zmp_y = ref.zmp[:2].tolist()
        ref_x, ref_y = ref.com[:2].tolist()
        ref_vx, ref_vy = ref.com_vel[:2].tolist()
        p_x = zmp_x + c.k_cog * (ref_x - act_l[0]) + c.k_cog_vel * (ref_vx - vel_x)
        p_y = zmp_y + c.k_cog * (ref_y - act_l[1]) + c.k_cog_vel * (ref_vy - vel_y)
        if act_zmp is not None:
            act_x, act_y = act_zmp.tolist()
            p_x = p_x + c.k_zmp * (zmp_x - act_x)
            p_y = p_y + c.k_zmp * (zmp_y - act_y)
        p_d = np.array([p_x, p_y])
        p_d = self._clip_to_support(p_d, ref, c.sole_inset)
        self.zmp_cmd = p_d
        # --- split into foot loads and local foot ZMPs ------------------------------------
        alpha_f = {"right": 0.0, "left": 0.0}
        local_d: dict[str, np.ndarray] = {}
        g = robot.geometry
        if ref.support is not None:
            alpha_f[ref.support] = 1.0
            local_d[ref.support] = p_d - ref.soles[ref.support][:2]
        else:
            pr, pl = ref.soles["right"][:2], ref.soles["left"][:2]
            seg = pl - pr
            s_ = min(max(float(np.dot(p_d - pr, seg) / np.dot(seg, seg)), 0.0), 1.0)
            alpha_f["left"], alpha_f["right"] = s_, 1.0 - s_
            foot_point = pr + s_ * seg
            for side in SIDES:
                local_d[side] = p_d - foot_point
        limit = np.array([g.sole_half_length - c.sole_inset, g.sole_half_width - c.sole_inset])
        # (min/max rather than np.clip: the same values, at a fraction of the cost)
        lim = c.ankle_limit
        # --- ankle damping control ----------------------------------------------------------
        # on plain floats (the same IEEE operations as on the 2-vectors), written back in place
        lim_x, lim_y = limit.tolist()
        for side in SIDES:
            theta = self.ankle[side]
            t_pitch, t_roll = theta.tolist()
            cop = local_cop[side]
            f = float(wrenches[side].force[2])
            if side in local_d and cop is not None and f > c.contact_force:
                l_x, l_y = local_d[side].tolist()
                l_x, l_y = min(max(l_x, -lim_x), lim_x), min(max(l_y, -lim_y), lim_y)
                cop_x, cop_y = cop.tolist()
                d_pitch = -(cop_x - l_x) * f / c.damping_gain
                d_roll = (cop_y - l_y) * f / c.damping_gain
                t_pitch += dt * (d_pitch - t_pitch / c.damping_time)
                t_roll += dt * (d_roll - t_roll / c.damping_time)
            else:
                t_pitch += dt * (-t_pitch / c.damping_time)
                t_roll += dt * (-t_roll / c.damping_time)
            theta[0] = min(max(t_pitch, -lim), lim)
            theta[1] = min(max(t_roll, -lim), lim)
        # --- foot-force-difference control ------------------------------------------------
        f_l, f_r = max(fz["left"], 0.0), max(fz["right"], 0.0)
        dz = ((f_l - f_r) - (alpha_f["left"] - alpha_f["right"]) * (f_l + f_r))
        self.height += dt * (dz / c.force_diff_gain - self.height / c.force_diff_time)
        self.height = min(max(float(self.height), -c.force_diff_limit), c.force_diff_limit)
        # --- leg IK on the modified references ----------------------------------------------
        body_cmd = rpy_to_matrix(ref.body_rpy)
        soles = {}
        for side in SIDES:
            pos = ref.soles[side].copy()
            pos[2] += 0.5 * self.height if side == "left" else -0.5 * self.height
            pitch, roll = self.ankle[side]
            base = rpy_to_matrix(ref.sole_rpy[side])
            # a flat reference sole (the pattern's): I @ (Ry Rx) is an exact copy
            rot = (_rot_y_x(pitch, roll) if _is_identity(base)
                   else base @ rot_y(pitch) @ rot_x(roll))
            soles[side] = (pos, rot)
        return robot.legs_ik(ref.body_pos, body_cmd, soles, strict=False)
