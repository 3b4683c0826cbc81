"""Robot model: MJCF loading, Pinocchio kinematics, analytic leg IK and CoM.

ROS-free. The MJCF in ``hrp2_suspension/models`` is the single source of the kinematics: MuJoCo
simulates it and Pinocchio loads the very same file, so the controller's model and the plant agree
by construction (checked by ``test/test_robot.py``).

Frames used throughout:
- world: x forward (walking direction), y left, z up; the floor is z = 0.
- body (``b`` in the paper): the waist link origin, where the IMU sits.
- sole: a frame on each foot 0.105 m below the ankle axes, on the sole's bottom face.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import eigenpy
import numpy as np
import pinocchio as pin

from .errors import ModelError

if TYPE_CHECKING:
    from ..robots.description import RobotDescription
    from ..robots.model import LegFigures

N_JOINTS = 12  # two legs of six revolute joints: the one assumption on a robot
SIDES: tuple[str, str] = ("right", "left")


def other_side(side: str) -> str:
    """The other foot: "left" for "right", "right" for "left"."""
    return "left" if side == "right" else "right"


GRAVITY = 9.81

_EYE_BYTES = np.eye(3).tobytes()
_EYE6 = np.eye(6)
# the last rotation turned into a quaternion and its coefficients: the pattern generator asks
# for the same (identity) body rotation several times per tick
_quat_cache: list[bytes | np.ndarray | None] = [None, None]


def _floats(v: np.ndarray) -> list[float]:
    """A small vector as plain floats."""
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


def as_slice(index: Sequence[int] | np.ndarray) -> slice | np.ndarray:
    """``index`` as the equal slice when it is consecutive, else as an index array: a slice
    selects at a fraction of a fancy index's cost."""
    index = np.asarray(index, dtype=int)
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + int(index.size))
    return index


def _is_identity(rot: np.ndarray) -> bool:
    """``rot`` is exactly the 3x3 identity (float64): products with it are exact copies."""
    return rot.dtype == np.float64 and rot.shape == (3, 3) and rot.tobytes() == _EYE_BYTES


class KinematicsError(ModelError):
    """A pose that the leg cannot reach or a configuration that is not finite."""


def model_path() -> Path:
    """Path of the shipped MJCF model."""
    return Path(str(resources.files("hrp2_suspension") / "models" / "hrp2c.xml"))


@dataclass(frozen=True)
class LegGeometry:
    """Leg dimensions, metres, read from the model at its zero posture (legs straight)."""

    hip_offset: np.ndarray  # the right hip (its first joint's centre) in the body frame
    thigh: float  # the hip's last joint to the knee (joint 4), right leg
    shank: float  # the knee to the ankle's first joint (joint 5)
    ankle_height: float  # the ankle's last joint above the sole's face
    sole_half_length: float
    sole_half_width: float
    left_hip_offset: np.ndarray | None = None  # None: the right one mirrored in y

    def hip(self, side: str) -> np.ndarray:
        if side == "left" and self.left_hip_offset is not None:
            return self.left_hip_offset.copy()
        h = self.hip_offset.copy()
        if side == "left":
            h[1] = -h[1]
        return h


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    roll, pitch, yaw = (rpy.tolist() if isinstance(rpy, np.ndarray) else list(rpy))[:3]
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    # one flat list reshaped: cheaper than numpy parsing nested lists (several times per tick)
    return np.array(
        [
            cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr,
        ]
    ).reshape(3, 3)


def quaternion_xyzw(rot: np.ndarray, normalize: bool = False) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix, by Eigen's own algorithm (the largest of the trace
    and the diagonal first), so that the numbers are those ``pinocchio.Quaternion(rot)`` gives,
    bit for bit (``normalize``: then divided by their norm, as ``Quaternion.normalize``).

    Written out because ``pinocchio.Quaternion(matrix)`` leaks 80 bytes a call (measured with
    glibc's mallinfo2: eigenpy's constructor from a matrix), several calls a tick: 3 MB a
    minute of a walk, in every node that builds poses."""
    m = rot.tolist() if isinstance(rot, np.ndarray) else [list(r) for r in rot]
    trace = m[0][0] + (m[1][1] + m[2][2])  # as Eigen sums the diagonal
    q = [0.0, 0.0, 0.0, 0.0]  # x y z w
    if trace > 0.0:
        t = math.sqrt(trace + 1.0)
        q[3] = 0.5 * t
        t = 0.5 / t
        q[0] = (m[2][1] - m[1][2]) * t
        q[1] = (m[0][2] - m[2][0]) * t
        q[2] = (m[1][0] - m[0][1]) * t
    else:
        i = 0
        if m[1][1] > m[0][0]:
            i = 1
        if m[2][2] > m[i][i]:
            i = 2
        j = (i + 1) % 3
        k = (j + 1) % 3
        t = math.sqrt(m[i][i] - m[j][j] - m[k][k] + 1.0)
        q[i] = 0.5 * t
        t = 0.5 / t
        q[3] = (m[k][j] - m[j][k]) * t
        q[j] = (m[j][i] + m[i][j]) * t
        q[k] = (m[k][i] + m[i][k]) * t
    if normalize:
        # Eigen's squared norm of a 4-vector, in pairs (x, y) + (z, w) as its SSE2 sum goes
        norm = math.sqrt((q[0] * q[0] + q[2] * q[2]) + (q[1] * q[1] + q[3] * q[3]))
        if norm > 0.0:
            q = [v / norm for v in q]
    return q[0], q[1], q[2], q[3]


def sole_cop(force: np.ndarray, torque: np.ndarray,
             sensor_in_sole: tuple[float, float, float]) -> np.ndarray | None:
    """Centre of pressure (x, y) in the sole frame from an F/T wrench (force and torque that
    the ground applies to the foot, about the sensor point) measured at ``sensor_in_sole``
    (x, y, d: d its height above the sole's face, m; the sensor's axes the sole's).

    p_x = x + (-tau_y - f_x d) / f_z,  p_y = y + (tau_x - f_y d) / f_z.  None when unloaded.
    """
    # plain floats: the same arithmetic without numpy scalars (4 calls per tick)
    fx, fy, fz = force.tolist() if isinstance(force, np.ndarray) else force[:3]
    if fz <= 1.0:
        return None
    tx, ty = (torque.tolist() if isinstance(torque, np.ndarray) else torque)[:2]
    x, y, d = sensor_in_sole
    cop = np.array([(-ty - fx * d) / fz, (tx - fy * d) / fz])
    if x != 0.0 or y != 0.0:
        cop[0] += x
        cop[1] += y
    return cop


def matrix_to_rpy(rot: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rpy_to_matrix` (roll, pitch, yaw), rad."""
    pitch = np.arcsin(np.clip(-rot[2, 0], -1.0, 1.0))
    roll = np.arctan2(rot[2, 1], rot[2, 2])
    yaw = np.arctan2(rot[1, 0], rot[0, 0])
    return np.array([roll, pitch, yaw])


DEFAULT_ROBOT = "hrp2c"  # the robot file (config/robots) a run drives unless told
IK_TOLERANCE = 1e-18  # squared norm of the sole's pose error (m, rad) the numerical IK stops at
IK_REACHED = 1e-6  # squared error (1 mm, 1 mrad: the closed form's margin) of an unreachable target
IK_MAX_ITERATIONS = 50
IK_DAMPING = 1e-10  # Levenberg-Marquardt's lambda^2: steps across a straight knee stay finite
IK_RECENT = 6  # solutions kept per leg to start the next solve from the nearest
IK_MAX_STEP = 0.25  # rad^2: a longer Newton step is taken damped (near a singular leg)
HRP2_AXES = ("z", "x", "y", "y", "y", "x")  # hip yaw, roll, pitch, knee, ankle pitch, roll


class RobotModel:
    """Pinocchio model of a robot file (:mod:`hrp2_suspension.robots`) and its legs' IK.

    The IK is Kajita's closed form where a leg is HRP-2's (hip yaw-roll-pitch on one point,
    hip, knee and ankle on one vertical line, the sole straight below the ankle, the legs
    mirrored), else Newton's method on Pinocchio's sole Jacobian (any six revolute joints,
    offsets and axis order); :attr:`analytic_ik` says which.
    """

    def __init__(self, description: RobotDescription | str | Path | None = None) -> None:
        """``description``: a robot file's, or a shipped robot's name or a file's path
        (default: :data:`DEFAULT_ROBOT`)."""
        from ..robots.description import load_description
        from ..robots.model import load_kinematics

        if description is None or isinstance(description, (str, Path)):
            description = load_description(description or DEFAULT_ROBOT)
        self.description = description
        kin = load_kinematics(self.description)
        self.kinematics = kin
        self.model: pin.Model = kin.model
        self.data: pin.Data = self.model.createData()
        self.mass = float(sum(inertia.mass for inertia in self.model.inertias))
        self.joint_names: tuple[str, ...] = self.description.joint_names
        # where each joint of the package's order (right leg, left leg, hip to ankle) sits in
        # Pinocchio's q: the model's own order may differ (the left leg first in a URDF)
        self._q_index = np.array([self.model.idx_qs[self.model.getJointId(n)]
                                  for n in self.joint_names])
        self._q_in_order = bool(np.array_equal(self._q_index, np.arange(7, 7 + N_JOINTS)))
        self.sole_frame = dict(kin.sole_frames)
        self.ft_frame = dict(kin.ft_frames)
        from ..robots.model import leg_figures

        figures = leg_figures(kin)  # the zero posture's lengths and axes, read once
        self.analytic_ik = self._legs_are_hrp2(figures)
        self.geometry = self._read_geometry(figures)
        self.ft_in_sole = {side: self._ft_in_sole(side) for side in SIDES}
        self._hip_right = self.geometry.hip("right")
        self._hip_left = self.geometry.hip("left")
        self._ik_data = self.model.createData()
        self._ik_q = {side: self._ik_seed(side) for side in SIDES}
        # (target position in the base frame, solution) of the last solves, per leg
        self._ik_recent: dict[str, list[tuple[tuple[float, float, float], np.ndarray]]] = {
            s: [] for s in SIDES}
        legs = self.kinematics.leg_joint_ids
        self._ik_cols = {side: as_slice([self.model.idx_vs[j] for j in legs[side]])
                         for side in SIDES}
        self._ik_rows = {side: [self.model.idx_qs[j] for j in legs[side]] for side in SIDES}

    @property
    def name(self) -> str:
        return self.description.name

    @property
    def path(self) -> Path:
        """The model file the kinematics come from (the robot file's MJCF or URDF)."""
        return self.description.model.resolve(self.description.source)

    @property
    def hip_width(self) -> float:
        """Lateral distance between the two hips (their first joints), m: where the gait puts
        the feet apart."""
        return float(self.geometry.hip("left")[1] - self.geometry.hip("right")[1])

    def _hips(self) -> dict[str, np.ndarray]:
        """Each hip's first joint in the base frame (the base link is the free joint's)."""
        ids = self.kinematics.leg_joint_ids
        return {side: np.array(self.model.jointPlacements[ids[side][0]].translation,
                               dtype=float) for side in SIDES}

    def _read_geometry(self, figures: LegFigures) -> LegGeometry:
        length, width = self.description.sole_size
        hips = self._hips()
        if self.analytic_ik:  # the lengths straight from the placements, as the closed form
            m = self.model
            ids = self.kinematics.leg_joint_ids["right"]
            knee = m.jointPlacements[ids[3]].translation
            ankle = m.jointPlacements[ids[4]].translation
            sole = m.frames[self.sole_frame["right"]].placement.translation
            return LegGeometry(hip_offset=hips["right"], thigh=float(-knee[2]),
                               shank=float(-ankle[2]), ankle_height=float(-sole[2]),
                               sole_half_length=length / 2, sole_half_width=width / 2)
        mirrored = bool(np.allclose(hips["left"], hips["right"] * [1.0, -1.0, 1.0],
                                    atol=1e-12))
        return LegGeometry(
            hip_offset=hips["right"], thigh=figures.thigh["right"],
            shank=figures.shank["right"], ankle_height=figures.ankle_height["right"],
            sole_half_length=length / 2, sole_half_width=width / 2,
            left_hip_offset=None if mirrored else hips["left"])

    def _ft_in_sole(self, side: str) -> tuple[float, float, float]:
        """The F/T sensor's point in the sole frame, m (its height above the sole's face in
        z); its axes must be the sole's (the wrench is read in the sole's axes)."""
        m = self.model
        sole, ft = m.frames[self.sole_frame[side]], m.frames[self.ft_frame[side]]
        relative = sole.placement.actInv(ft.placement)
        if not np.allclose(relative.rotation, np.eye(3), atol=1e-9):
            from ..robots.description import DescriptionError

            raise DescriptionError(self.description.source, f"force_torque.{side}",
                                   f"{self.description.force_torque[side]}'s axes are turned "
                                   "from the sole's: a rotated F/T frame is not supported yet")
        x, y, z = (float(v) for v in relative.translation)
        return x, y, z

    def foot_cop(self, side: str, force: np.ndarray, torque: np.ndarray) -> np.ndarray | None:
        """Centre of pressure (x, y) in ``side``'s sole frame from its F/T wrench
        (:func:`sole_cop` at the sensor's point :attr:`ft_in_sole`), None when unloaded."""
        return sole_cop(force, torque, self.ft_in_sole[side])

    def _legs_are_hrp2(self, figures: LegFigures) -> bool:
        """The closed form's assumptions, checked on the model at zero (legs straight)."""
        m, kin = self.model, self.kinematics
        hips = self._hips()
        if not np.array_equal(hips["left"], hips["right"] * [1.0, -1.0, 1.0]):
            return False
        axes = figures.axes
        for side in SIDES:
            if axes[side] != HRP2_AXES:
                return False
            ids = kin.leg_joint_ids[side]
            steps = [m.jointPlacements[j] for j in ids[1:]]
            if any(not np.allclose(p.rotation, np.eye(3), atol=1e-12) for p in steps):
                return False
            hip_r, hip_p, knee, ankle_p, ankle_r = (p.translation for p in steps)
            if np.any(hip_r != 0.0) or np.any(hip_p != 0.0) or np.any(ankle_r != 0.0):
                return False  # the hip's three axes on one point, the ankle's two
            if np.any(knee[:2] != 0.0) or np.any(ankle_p[:2] != 0.0):
                return False  # hip, knee and ankle on one vertical line
            sole = m.frames[self.sole_frame[side]]
            if (sole.parentJoint != ids[-1] or np.any(sole.placement.translation[:2] != 0.0)
                    or not np.allclose(sole.placement.rotation, np.eye(3), atol=1e-12)):
                return False  # the sole straight below the ankle
        return True

    def _ik_seed(self, side: str) -> np.ndarray:
        """Where the numerical IK starts: the knee bent the way its limits allow."""
        q = pin.neutral(self.model)
        knee = self.kinematics.leg_joint_ids[side][3]
        k = self.model.idx_qs[knee]
        lower, upper = self.model.lowerPositionLimit[k], self.model.upperPositionLimit[k]
        q[k] = 0.5 if upper >= -lower else -0.5
        return q

    # ------------------------------------------------------------------ configuration helpers
    def configuration(self, body_pos: np.ndarray, body_rot: np.ndarray,
                      joints: np.ndarray) -> np.ndarray:
        """Pinocchio q (x y z qx qy qz qw, joints in the model's order) from a body pose and
        the joint angles in the package's order (:attr:`joint_names`)."""
        body_rot = np.asarray(body_rot)
        key = body_rot.tobytes() if body_rot.dtype == np.float64 else None
        if key is not None and key == _quat_cache[0]:
            coeffs = _quat_cache[1]
        else:
            coeffs = np.array(quaternion_xyzw(body_rot, normalize=True))
            _quat_cache[0], _quat_cache[1] = key, coeffs
        if self._q_in_order:
            return np.concatenate([body_pos, coeffs, joints])
        q = np.concatenate([body_pos, coeffs, np.zeros(N_JOINTS)])
        q[self._q_index] = joints
        return q

    def joints_of(self, q: np.ndarray) -> np.ndarray:
        """The joint angles of a Pinocchio q, in the package's order (a copy)."""
        return q[7:].copy() if self._q_in_order else q[self._q_index]

    def forward(self, q: np.ndarray) -> None:
        # a finite sum means finite terms; otherwise (or on an overflow) every term is looked at
        if not math.isfinite(float(np.sum(q))) and not np.all(np.isfinite(q)):
            raise KinematicsError("non-finite configuration")
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def sole_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) of a sole frame after :meth:`forward`."""
        placement = self.data.oMf[self.sole_frame[side]]
        return placement.translation.copy(), placement.rotation.copy()

    def com(self, q: np.ndarray) -> np.ndarray:
        return pin.centerOfMass(self.model, self.data, q).copy()

    def com_after_forward(self) -> np.ndarray:
        """:meth:`com` of the configuration of the last :meth:`forward`, from its kinematics
        (the same values, without running the forward kinematics a second time)."""
        return pin.centerOfMass(self.model, self.data, pin.KinematicLevel.POSITION, True).copy()

    # ------------------------------------------------------------------ leg IK (eq 12's IK[...])
    def leg_ik(
        self,
        side: str,
        body_pos: np.ndarray,
        body_rot: np.ndarray,
        sole_pos: np.ndarray,
        sole_rot: np.ndarray,
        strict: bool = True,
    ) -> np.ndarray:
        """Six leg angles placing ``side``'s sole frame at (sole_pos, sole_rot).

        Closed form for a yaw-roll-pitch hip, a pitch knee and a pitch-roll ankle (Kajita's
        formulation). A target out of reach by more than a millimetre raises
        :class:`KinematicsError` when ``strict``; otherwise (feedback offsets on a nearly straight
        leg) the knee is clamped straight and the foot points at the target.
        """
        return np.array(self._leg_ik(side, body_pos, body_rot, sole_pos, sole_rot, strict))

    def _leg_ik(self, side: str, body_pos: np.ndarray, body_rot: np.ndarray,
                sole_pos: np.ndarray, sole_rot: np.ndarray, strict: bool) -> list[float]:
        if self.analytic_ik:
            return self._leg_ik_hrp2(side, body_pos, body_rot, sole_pos, sole_rot, strict)
        return self._leg_ik_newton(side, body_pos, body_rot, sole_pos, sole_rot, strict)

    def _leg_ik_newton(self, side: str, body_pos: np.ndarray, body_rot: np.ndarray,
                       sole_pos: np.ndarray, sole_rot: np.ndarray, strict: bool) -> list[float]:
        """Any six revolute joints: Newton's steps on the sole's pose error (its log in the
        sole frame) with the leg's 6x6 Jacobian, from the solution of the nearest of this
        leg's last targets (one to four steps to 1e-9). A step that raised the error is halved;
        near a straight knee the step is damped (Levenberg-Marquardt). Strict: a target not
        reached to 1 mm raises; else the closest pose found is returned. The answer depends on
        where a solve starts only below 1e-9 (m, rad): models with their own histories (one
        per node) agree to that."""
        body_rot = np.asarray(body_rot, dtype=float)
        # the target in the base frame: the base stands at the origin in the IK's model
        rot = np.asarray(sole_rot, dtype=float)
        pos = np.asarray(sole_pos, dtype=float) - body_pos
        if not _is_identity(body_rot):
            rot, pos = body_rot.T @ rot, body_rot.T @ pos
        if not math.isfinite(float(rot.sum()) + float(pos.sum())):
            raise KinematicsError("non-finite leg target")
        target = pin.SE3(rot, pos)
        model, data, frame = self.model, self._ik_data, self.sole_frame[side]
        cols, rows = self._ik_cols[side], self._ik_rows[side]
        local = pin.ReferenceFrame.LOCAL
        # from the solution of the nearest of the last targets (the pattern generator, the
        # stabilizer and the judge each ask for their own instant: the very last one may be
        # 18 cm away); if that does not reach the target, once more from the seed
        recent = self._ik_recent[side]
        px, py, pz = pos.tolist()
        near = min(recent, key=lambda r: (r[0][0] - px) ** 2 + (r[0][1] - py) ** 2
                   + (r[0][2] - pz) ** 2) if recent else None
        for attempt in range(2):
            q = ((near[1] if near is not None else self._ik_q[side]).copy() if attempt == 0
                 else self._ik_seed(side))
            best_q, best = q.copy(), math.inf
            step = np.zeros(6)
            halvings = 0
            for _ in range(IK_MAX_ITERATIONS):
                pin.computeJointJacobians(model, data, q)  # the kinematics and the Jacobian
                err = pin.log6(pin.updateFramePlacement(model, data, frame).actInv(target)).vector
                error = float(err @ err)
                if error >= best:  # the last step overshot: half of it, from the best pose
                    halvings += 1
                    if halvings > 12:
                        break  # no step lowers the error: the closest pose (out of reach)
                    step *= 0.5
                    q = best_q.copy()
                    q[rows] += step
                    continue
                best_q, best, halvings = q.copy(), error, 0
                if error < IK_TOLERANCE:
                    break
                jac = pin.getFrameJacobian(model, data, frame, local)[:, cols]  # (a slice)
                # Eigen's LU through eigenpy: a quarter of numpy.linalg.solve's 7 us for 6x6
                step = eigenpy.PartialPivLU(jac).solve(err)
                length = float(step @ step)
                if not length <= IK_MAX_STEP:  # near a singularity (or singular): damped
                    step = eigenpy.LLT(jac.T @ jac + IK_DAMPING * _EYE6).solve(jac.T @ err)
                q[rows] += step
            q, error = best_q, best
            if error <= IK_REACHED:
                break
        self._ik_q[side] = q
        if math.isfinite(error) and error <= IK_REACHED:
            recent.append(((px, py, pz), q))
            if len(recent) > IK_RECENT:
                recent.pop(0)
        angles = q[rows].tolist()
        if not math.isfinite(error) or not math.isfinite(sum(angles)):
            self._ik_q[side] = self._ik_seed(side)
            raise KinematicsError(f"{side} leg IK diverged")
        if error > IK_REACHED and strict:
            gap = math.sqrt(error)
            self._ik_q[side] = self._ik_seed(side)
            raise KinematicsError(f"{side} leg target out of reach: {gap:.4f} (m, rad) from "
                                  "the closest pose")
        return angles

    def _leg_ik_hrp2(
        self,
        side: str,
        body_pos: np.ndarray,
        body_rot: np.ndarray,
        sole_pos: np.ndarray,
        sole_rot: np.ndarray,
        strict: bool,
    ) -> list[float]:
        """:meth:`leg_ik` as a list. An identity rotation (the pattern's feet and body, the
        stabilizer's body) is skipped: a product with it is an exact copy, not worth a BLAS
        call. The elementwise vector steps run on plain floats: the same IEEE operations as
        numpy's, without an array per step."""
        g = self.geometry
        body_eye = _is_identity(body_rot)
        sole_eye = _is_identity(sole_rot)
        offset = self._hip_right if side == "right" else self._hip_left
        if body_eye:
            bx, by, bz = _floats(body_pos)
            ox, oy, oz = offset.tolist()
            hx, hy, hz = bx + ox, by + oy, bz + oz
        else:
            hx, hy, hz = _floats(body_pos + body_rot @ offset)
        m_s = (sole_rot.tolist() if isinstance(sole_rot, np.ndarray)
               else np.asarray(sole_rot, dtype=float).tolist())
        h = g.ankle_height
        sx, sy, sz = _floats(sole_pos)
        # hip - ankle, the ankle being sole + (sole z axis) * ankle height
        dx, dy, dz = hx - (sx + m_s[0][2] * h), hy - (sy + m_s[1][2] * h), hz - (sz + m_s[2][2] * h)
        # hip seen from the ankle, in the foot frame
        rx, ry, rz = (dx, dy, dz) if sole_eye else (sole_rot.T @ np.array([dx, dy, dz])).tolist()
        c = math.sqrt(rx * rx + ry * ry + rz * rz)
        a, b = g.thigh, g.shank
        if not math.isfinite(c):
            raise KinematicsError("non-finite leg target")
        if c > a + b + 1e-3 and strict:
            raise KinematicsError(f"{side} leg target {c:.4f} m beyond reach {a + b:.4f} m")
        cos_knee = min(max((a * a + b * b - c * c) / (2.0 * a * b), -1.0), 1.0)
        knee = math.pi - math.acos(cos_knee)
        alpha = math.asin(min(max(a * math.sin(math.pi - knee) / max(c, 1e-9), -1.0), 1.0))
        ankle_r = math.atan2(ry, rz)
        ankle_p = -math.atan2(rx, math.copysign(math.hypot(ry, rz), rz)) - alpha
        # hip rotation Rz Rx Ry = R_body^T R_sole Rx(-ankle_r) Ry(-(knee + ankle_p)); only five
        # entries are needed, so the last two factors are multiplied out by hand
        if body_eye:
            m = m_s
        elif sole_eye:
            m = body_rot.T.tolist()
        else:
            m = (body_rot.T @ sole_rot).tolist()
        ca, sa = math.cos(-ankle_r), math.sin(-ankle_r)
        cb, sb = math.cos(-(knee + ankle_p)), math.sin(-(knee + ankle_p))
        # Rx(a) Ry(b) = [[cb, 0, sb], [sa sb, ca, -sa cb], [-ca sb, sa, ca cb]]
        r01 = m[0][1] * ca + m[0][2] * sa
        r11 = m[1][1] * ca + m[1][2] * sa
        r21 = m[2][1] * ca + m[2][2] * sa
        r20 = m[2][0] * cb + m[2][1] * sa * sb - m[2][2] * ca * sb
        r22 = m[2][0] * sb - m[2][1] * sa * cb + m[2][2] * ca * cb
        hip_y = math.atan2(-r01, r11)
        cz, sz = math.cos(hip_y), math.sin(hip_y)
        hip_r = math.atan2(r21, -r01 * sz + r11 * cz)
        hip_p = math.atan2(-r20, r22)
        return [hip_y, hip_r, hip_p, knee, ankle_p, ankle_r]

    def legs_ik(
        self,
        body_pos: np.ndarray,
        body_rot: np.ndarray,
        soles: dict[str, tuple[np.ndarray, np.ndarray]],
        strict: bool = True,
    ) -> np.ndarray:
        """Both legs, right first: the 12-joint vector."""
        right, left = soles["right"], soles["left"]
        return np.array(
            self._leg_ik("right", body_pos, body_rot, right[0], right[1], strict)
            + self._leg_ik("left", body_pos, body_rot, left[0], left[1], strict)
        )

    def body_for_com(
        self,
        com_target: np.ndarray,
        body_guess: np.ndarray,
        body_rot: np.ndarray,
        soles: dict[str, tuple[np.ndarray, np.ndarray]],
        iterations: int = 3,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Body position whose whole-body CoM (horizontal) is ``com_target[:2]``.

        The body height is kept from ``body_guess``; a few fixed-point steps suffice because the
        legs carry only ~28 % of the mass. Returns (body_pos, joints).
        """
        body = np.array(body_guess, dtype=float)
        joints = self.legs_ik(body, body_rot, soles)
        for _ in range(iterations):
            com = self.com(self.configuration(body, body_rot, joints))
            body[:2] += com_target[:2] - com[:2]
            joints = self.legs_ik(body, body_rot, soles)
        return body, joints

    def stance(self, body_height: float) -> dict[str, np.ndarray]:
        """Standing pose: soles flat on z = 0 straight under the hips, body at ``body_height``.

        Returns body position, joint vector, CoM and both sole positions.
        """
        body = np.array([0.0, 0.0, body_height])
        soles = {s: (np.array([0.0, self.geometry.hip(s)[1], 0.0]), np.eye(3)) for s in SIDES}
        joints = self.legs_ik(body, np.eye(3), soles)
        q = self.configuration(body, np.eye(3), joints)
        self.forward(q)
        return {
            "body": body,
            "joints": joints,
            "com": self.com(q),
            "right": self.sole_pose("right")[0],
            "left": self.sole_pose("left")[0],
        }
