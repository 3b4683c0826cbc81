"""A robot description against its model: Pinocchio loads the MJCF or URDF (floating base,
locked joints removed at their posture) and every name the file gives is checked there.

ROS-free. :func:`load_kinematics` raises :class:`DescriptionError` naming the field whose
joint or frame is missing, not revolute, or not where a leg needs it; :func:`leg_figures`
gives what ``hrp2-suspension robot check`` prints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .description import LEG_DOF, SIDE_NAMES, DescriptionError, RobotDescription

ROOT_JOINT = 1  # Pinocchio's joint 0 is the universe; 1 the floating base


@dataclass
class Kinematics:
    """The model a description drives: ``model`` has the floating base and the leg joints
    only (the locked ones fixed at their angle)."""

    description: RobotDescription
    model: pin.Model
    full_joints: int  # movable joints in the file, before locking
    leg_joint_ids: dict[str, tuple[int, ...]]  # side -> Pinocchio joint ids, hip to ankle
    sole_frames: dict[str, int]
    ft_frames: dict[str, int]
    imu_frame: int

    @property
    def mass(self) -> float:
        return float(sum(inertia.mass for inertia in self.model.inertias))


def _is_revolute(joint: pin.JointModel) -> bool:
    """One rotation angle (RX, RY, RZ or an unaligned axis): not continuous, prismatic,
    spherical or free."""
    return joint.nq == 1 and joint.nv == 1 and joint.shortname().startswith("JointModelR")


def _build(desc: RobotDescription) -> pin.Model:
    path = desc.model.resolve(desc.source)
    try:
        if desc.model.is_urdf:
            return pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        model = pin.buildModelFromMJCF(str(path))
    except (RuntimeError, ValueError) as exc:
        raise DescriptionError(desc.source, f"model.{desc.model.kind}",
                               f"Pinocchio cannot load {path}: {exc}") from exc
    if model.njoints < 2 or model.joints[ROOT_JOINT].shortname() != "JointModelFreeFlyer":
        raise DescriptionError(desc.source, f"model.{desc.model.kind}",
                               f"{path}: the MJCF's base needs a free joint")
    return model


def load_kinematics(desc: RobotDescription) -> Kinematics:
    """The description's model, its names checked (DescriptionError naming the field)."""
    full = _build(desc)
    src = desc.source
    movable = [full.names[i] for i in range(ROOT_JOINT + 1, full.njoints)]
    for side in SIDE_NAMES:
        for k, name in enumerate(desc.legs[side]):
            where = f"legs.{side}[{k}]"
            if not full.existJointName(name):
                raise DescriptionError(src, where, f"no joint {name!r} in the model")
            joint = full.joints[full.getJointId(name)]
            if not _is_revolute(joint):
                raise DescriptionError(
                    src, where, f"{name} is a {joint.shortname()[10:]} joint: a leg is "
                    f"{LEG_DOF} revolute joints")
    for name in desc.locked:
        if not full.existJointName(name):
            raise DescriptionError(src, f"locked.{name}", "no such joint in the model")
    legs = set(desc.joint_names)
    loose = [n for n in movable if n not in legs and n not in desc.locked]
    if loose:
        raise DescriptionError(src, "locked", f"{len(loose)} movable joints neither in a leg "
                               f"nor locked: {loose[:8]}{' ...' if len(loose) > 8 else ''}")
    q_lock = pin.neutral(full)
    lock_ids = []
    for name, angle in desc.locked.items():
        jid = full.getJointId(name)
        joint = full.joints[jid]
        if not _is_revolute(joint):
            raise DescriptionError(src, f"locked.{name}", f"a {joint.shortname()[10:]} joint: "
                                   "only revolute joints can be locked at an angle")
        q_lock[joint.idx_q] = angle
        lock_ids.append(jid)
    model = pin.buildReducedModel(full, lock_ids, q_lock) if lock_ids else full
    ids = {side: tuple(model.getJointId(n) for n in desc.legs[side]) for side in SIDE_NAMES}
    for side in SIDE_NAMES:
        chain = ids[side]
        if model.parents[chain[0]] != ROOT_JOINT:
            raise DescriptionError(src, f"legs.{side}[0]", f"{desc.legs[side][0]} does not "
                                   "hang from the base (a leg starts at the hip)")
        for k in range(1, LEG_DOF):
            if model.parents[chain[k]] != chain[k - 1]:
                raise DescriptionError(
                    src, f"legs.{side}[{k}]", f"{desc.legs[side][k]} does not follow "
                    f"{desc.legs[side][k - 1]} (the joints go hip to ankle, one chain)")
    if not model.existFrame(desc.base):
        raise DescriptionError(src, "base", f"no frame {desc.base!r} in the model")
    if model.frames[model.getFrameId(desc.base)].parentJoint != ROOT_JOINT:
        raise DescriptionError(src, "base", f"{desc.base} is not the floating base's link")

    def frame_on(name: str, field_name: str, joint: int, what: str) -> int:
        if not model.existFrame(name):
            raise DescriptionError(src, field_name, f"no frame {name!r} in the model")
        fid = model.getFrameId(name)
        if model.frames[fid].parentJoint != joint:
            raise DescriptionError(src, field_name, f"{name} is not on {what}")
        return fid

    soles = {side: _sole_frame(model, desc, side,
                               frame_on(desc.soles[side].frame, f"soles.{side}.frame",
                                        ids[side][-1],
                                        f"the {side} foot (after {desc.legs[side][-1]})"))
             for side in SIDE_NAMES}
    fts = {side: frame_on(desc.force_torque[side], f"force_torque.{side}", ids[side][-1],
                          f"the {side} foot (after {desc.legs[side][-1]})")
           for side in SIDE_NAMES}
    imu = frame_on(desc.imu, "imu", ROOT_JOINT, f"the base ({desc.base})")
    return Kinematics(desc, model, len(movable), ids, soles, fts, imu)


def _sole_frame(model: pin.Model, desc: RobotDescription, side: str, frame: int) -> int:
    """The sole's own frame (the file's frame moved by its offset), added to ``model`` as
    ``sole_<side>``: the one place the offset is applied."""
    offset = np.array(desc.soles[side].offset)
    if not offset.any():
        return frame
    parent = model.frames[frame]
    placement = parent.placement * pin.SE3(np.eye(3), offset)
    return model.addFrame(pin.Frame(f"sole_{side}", parent.parentJoint, frame, placement,
                                    pin.FrameType.OP_FRAME))


@dataclass(frozen=True)
class LegFigures:
    """A robot's size at its zero posture (legs straight, base upright at the origin), m."""

    mass: float  # kg
    com_height: float  # CoM above the lower sole
    base_height: float  # base above the lower sole
    thigh: dict[str, float]  # hip (the last hip joint) to knee (joint 4)
    shank: dict[str, float]  # knee to ankle (joint 5)
    ankle_height: dict[str, float]  # the last ankle joint to the sole's face
    reach: dict[str, float]  # hip to the sole's face, the leg straight
    hip_width: float  # between the hips, across
    axes: dict[str, tuple[str, ...]]  # per side, each joint's axis in the world: "x", "-y"...


def _axis_name(v: np.ndarray) -> str:
    i = int(np.argmax(np.abs(v)))
    name = "xyz"[i] if abs(v[i]) > 0.999 else f"({v[0]:.2f} {v[1]:.2f} {v[2]:.2f})"
    return ("-" if v[i] < 0 and len(name) == 1 else "") + name


def leg_figures(kin: Kinematics) -> LegFigures:
    model, data = kin.model, kin.model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    com = pin.centerOfMass(model, data, q)
    soles = {}
    for side in SIDE_NAMES:
        soles[side] = data.oMf[kin.sole_frames[side]].translation
    floor = min(float(s[2]) for s in soles.values())
    thigh, shank, ankle, reach, axes = {}, {}, {}, {}, {}
    hips = {}
    for side in SIDE_NAMES:
        ids = kin.leg_joint_ids[side]
        at = [data.oMi[j].translation.copy() for j in ids]
        hips[side] = at[2]
        thigh[side] = float(np.linalg.norm(at[3] - at[2]))
        shank[side] = float(np.linalg.norm(at[4] - at[3]))
        ankle[side] = float(np.linalg.norm(soles[side] - at[5]))
        reach[side] = float(np.linalg.norm(soles[side] - at[2]))
        names = []
        for j in ids:  # the axis from a small turn of the joint alone (any axis type)
            q_turn = q.copy()
            q_turn[model.joints[j].idx_q] += 1e-3
            turned = pin.Data(model)
            pin.forwardKinematics(model, turned, q_turn)
            local = pin.log3(data.oMi[j].rotation.T @ turned.oMi[j].rotation) / 1e-3
            names.append(_axis_name(data.oMi[j].rotation @ local))
        axes[side] = tuple(names)
    return LegFigures(
        mass=kin.mass, com_height=float(com[2]) - floor, base_height=-floor,
        thigh=thigh, shank=shank, ankle_height=ankle, reach=reach,
        hip_width=float(abs(hips["left"][1] - hips["right"][1])), axes=axes)
