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

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

LEG_JOINTS: tuple[str, ...] = ("HIP_Y", "HIP_R", "HIP_P", "KNEE", "ANKLE_P", "ANKLE_R")
"""Leg joint order of HRP-2: hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll."""

JOINT_NAMES: tuple[str, ...] = tuple(f"RLEG_{j}" for j in LEG_JOINTS) + tuple(
    f"LLEG_{j}" for j in LEG_JOINTS
)
"""All actuated joints, right leg first (the order of every joint vector in the package)."""

N_JOINTS = len(JOINT_NAMES)
SIDES: tuple[str, str] = ("right", "left")

HALF_SITTING_LEG = np.deg2rad([0.0, 0.0, -26.0, 50.0, -24.0, 0.0])
"""HRP-2 half-sitting leg angles (jrl-walkgen), rad."""

GRAVITY = 9.81


class KinematicsError(ValueError):
    """A pose that the leg cannot reach or a configuration that is not finite."""


def model_path() -> Path:
    """Path of the shipped MJCF model."""
    return Path(str(resources.files("hrp2_suspension") / "models" / "hrp2c.xml"))


@dataclass(frozen=True)
class LegGeometry:
    """Leg dimensions, metres, read from the model (right leg; the left mirrors y)."""

    hip_offset: np.ndarray  # hip joint centre in the body frame (right leg)
    thigh: float  # hip pitch axis to knee axis
    shank: float  # knee axis to ankle axes
    ankle_height: float  # ankle axes above the sole
    sole_half_length: float
    sole_half_width: float
    sole_offset_x: float  # sole box centre ahead of the ankle

    def hip(self, side: str) -> np.ndarray:
        h = self.hip_offset.copy()
        if side == "left":
            h[1] = -h[1]
        return h


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return rot_z(rpy[2]) @ rot_y(rpy[1]) @ rot_x(rpy[0])


def matrix_to_rpy(rot: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rpy_to_matrix` (roll, pitch, yaw), rad."""
    pitch = np.arcsin(np.clip(-rot[2, 0], -1.0, 1.0))
    roll = np.arctan2(rot[2, 1], rot[2, 2])
    yaw = np.arctan2(rot[1, 0], rot[0, 0])
    return np.array([roll, pitch, yaw])


class RobotModel:
    """Pinocchio model of the shipped MJCF plus the analytic leg IK of HRP-2-type legs."""

    def __init__(self, path: Path | None = None) -> None:
        self.path = path or model_path()
        self.model: pin.Model = pin.buildModelFromMJCF(str(self.path))
        self.data: pin.Data = self.model.createData()
        self.mass = float(sum(inertia.mass for inertia in self.model.inertias))
        names = [self.model.names[i] for i in range(2, self.model.njoints)]
        if tuple(names) != JOINT_NAMES:
            raise KinematicsError(f"model joints {names} are not in HRP-2 order {JOINT_NAMES}")
        self.sole_frame = {s: self.model.getFrameId(f"{s[0]}_sole_site") for s in SIDES}
        self.ft_frame = {s: self.model.getFrameId(f"{s[0]}_ft") for s in SIDES}
        self.geometry = self._read_geometry()

    def _read_geometry(self) -> LegGeometry:
        m = self.model
        hip_y = m.jointPlacements[m.getJointId("RLEG_HIP_Y")].translation
        knee = m.jointPlacements[m.getJointId("RLEG_KNEE")].translation
        ankle = m.jointPlacements[m.getJointId("RLEG_ANKLE_P")].translation
        sole = m.frames[self.sole_frame["right"]].placement.translation
        return LegGeometry(
            hip_offset=np.array(hip_y, dtype=float),
            thigh=float(-knee[2]),
            shank=float(-ankle[2]),
            ankle_height=float(-sole[2]),
            sole_half_length=0.12,
            sole_half_width=0.07,
            sole_offset_x=0.0,
        )

    # ------------------------------------------------------------------ configuration helpers
    @staticmethod
    def configuration(body_pos: np.ndarray, body_rot: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """Pinocchio q (x y z qx qy qz qw, joints) from a body pose and joint angles."""
        quat = pin.Quaternion(body_rot)
        quat.normalize()
        return np.concatenate([body_pos, quat.coeffs(), joints])

    def forward(self, q: np.ndarray) -> None:
        if not np.all(np.isfinite(q)):
            raise KinematicsError("non-finite configuration")
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def sole_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) of a sole frame after :meth:`forward`."""
        placement = self.data.oMf[self.sole_frame[side]]
        return placement.translation.copy(), placement.rotation.copy()

    def com(self, q: np.ndarray) -> np.ndarray:
        return pin.centerOfMass(self.model, self.data, q).copy()

    # ------------------------------------------------------------------ leg IK (eq 12's IK[...])
    def leg_ik(
        self,
        side: str,
        body_pos: np.ndarray,
        body_rot: np.ndarray,
        sole_pos: np.ndarray,
        sole_rot: np.ndarray,
    ) -> np.ndarray:
        """Six leg angles placing ``side``'s sole frame at (sole_pos, sole_rot).

        Closed form for a yaw-roll-pitch hip, a pitch knee and a pitch-roll ankle (Kajita's
        formulation). Raises :class:`KinematicsError` when the target is out of reach by more than
        a millimetre; within that the knee is clamped straight.
        """
        g = self.geometry
        hip = body_pos + body_rot @ g.hip(side)
        ankle = sole_pos + sole_rot @ np.array([0.0, 0.0, g.ankle_height])
        r = sole_rot.T @ (hip - ankle)  # hip seen from the ankle, in the foot frame
        c = float(np.linalg.norm(r))
        a, b = g.thigh, g.shank
        if not np.isfinite(c):
            raise KinematicsError("non-finite leg target")
        if c > a + b + 1e-3:
            raise KinematicsError(f"{side} leg target {c:.4f} m beyond reach {a + b:.4f} m")
        cos_knee = np.clip((a * a + b * b - c * c) / (2.0 * a * b), -1.0, 1.0)
        knee = np.pi - np.arccos(cos_knee)
        alpha = np.arcsin(np.clip(a * np.sin(np.pi - knee) / max(c, 1e-9), -1.0, 1.0))
        ankle_r = np.arctan2(r[1], r[2])
        ankle_p = -np.arctan2(r[0], np.sign(r[2]) * np.hypot(r[1], r[2])) - alpha
        rot_hip = body_rot.T @ sole_rot @ rot_x(-ankle_r) @ rot_y(-(knee + ankle_p))
        hip_y = np.arctan2(-rot_hip[0, 1], rot_hip[1, 1])
        cz, sz = np.cos(hip_y), np.sin(hip_y)
        hip_r = np.arctan2(rot_hip[2, 1], -rot_hip[0, 1] * sz + rot_hip[1, 1] * cz)
        hip_p = np.arctan2(-rot_hip[2, 0], rot_hip[2, 2])
        return np.array([hip_y, hip_r, hip_p, knee, ankle_p, ankle_r])

    def legs_ik(
        self,
        body_pos: np.ndarray,
        body_rot: np.ndarray,
        soles: dict[str, tuple[np.ndarray, np.ndarray]],
    ) -> np.ndarray:
        """Both legs, right first: the 12-joint vector."""
        return np.concatenate(
            [self.leg_ik(s, body_pos, body_rot, soles[s][0], soles[s][1]) for s in SIDES]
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

    def half_sitting_height(self) -> float:
        """Body height above the soles with HRP-2's half-sitting leg angles, m."""
        joints = np.concatenate([HALF_SITTING_LEG, HALF_SITTING_LEG])
        self.forward(self.configuration(np.zeros(3), np.eye(3), joints))
        return float(-self.sole_pose("right")[0][2])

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
