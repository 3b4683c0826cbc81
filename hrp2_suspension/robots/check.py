"""``hrp2-suspension robot check FILE``: what a robot file gives, and whether it stands.

Reads the file (:mod:`.description`), checks it against its model (:mod:`.model`), builds the
simulation model (:mod:`.mjcf`) and stands the robot in MuJoCo for a while: the legs straight
at their zero angles held by the file's PD gains (within its torque limits), the base dropped
from the height where the soles touch the floor. Prints mass, CoM height, leg lengths and
reach, sole size, the joint map and the stand's outcome.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..core.servo import ServoConfig
from .description import SIDE_NAMES, DescriptionError, RobotDescription
from .mjcf import simulation_model
from .model import Kinematics, LegFigures, leg_figures, load_kinematics

FALL_DROP_M = 0.10  # the base this much below where it started: fallen
FALL_TILT_RAD = math.radians(20.0)


@dataclass(frozen=True)
class Stand:
    """The outcome of standing the robot: ``fell`` with why, else how still it stood."""

    seconds: float
    fell: str | None
    base_drop_m: float  # start minus end height of the base
    tilt_deg: float  # the base's largest tilt
    soles_down: tuple[str, ...]  # the sides whose sole box touches the floor at the end
    other_contacts: int  # floor contacts of any other geom at the end
    step_us: float  # median wall time of one mj_step, us


def stand(desc: RobotDescription, figures: LegFigures, seconds: float = 2.0) -> Stand:
    import mujoco

    path = simulation_model(desc)
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    needed = [(mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("floor", "r_sole", "l_sole")]
    needed += [(mujoco.mjtObj.mjOBJ_JOINT, "root")]
    needed += [(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in desc.joint_names]
    missing = [name for kind, name in needed if mujoco.mj_name2id(model, kind, name) < 0]
    if missing:
        raise DescriptionError(desc.source, f"model.{desc.model.kind}",
                               f"{path.name} has no {', '.join(missing)} (an MJCF names its "
                               "floor, sole boxes, free joint and leg motors as hrp2c.xml)")
    names = desc.joint_names
    qadr = [model.jnt_qposadr[model.joint(n).id] for n in names]
    dadr = [model.jnt_dofadr[model.joint(n).id] for n in names]
    act = [model.actuator(n).id for n in names]
    servo = ServoConfig.of_robot(desc)  # the file's gains, both legs
    kp, kd, limit = (np.array(v) for v in (servo.kp, servo.kd, servo.torque_limit))
    root = model.joint("root").id
    a = model.jnt_qposadr[root]
    data.qpos[:] = model.qpos0
    data.qpos[a:a + 3] = [0.0, 0.0, figures.base_height + 0.002]
    data.qpos[a + 3:a + 7] = [1.0, 0.0, 0.0, 0.0]
    data.qpos[qadr] = 0.0
    mujoco.mj_forward(model, data)
    base_body = model.jnt_bodyid[root]
    z0 = float(data.xpos[base_body][2])
    steps = max(1, round(seconds / model.opt.timestep))
    durations = np.empty(steps)
    tilt = 0.0
    fell = None
    for i in range(steps):
        tau = kp * (0.0 - data.qpos[qadr]) - kd * data.qvel[dadr]
        data.ctrl[act] = np.clip(tau, -limit, limit)
        start = time.perf_counter()
        mujoco.mj_step(model, data)
        durations[i] = time.perf_counter() - start
        if not np.all(np.isfinite(data.qpos)):
            fell = "the simulation diverged (non-finite state)"
            break
        z_axis = data.xmat[base_body].reshape(3, 3)[:, 2]
        tilt = max(tilt, math.acos(max(-1.0, min(1.0, float(z_axis[2])))))
        if fell is None and tilt > FALL_TILT_RAD:
            fell = f"tilted {math.degrees(tilt):.0f} deg"
        if fell is None and z0 - float(data.xpos[base_body][2]) > FALL_DROP_M:
            fell = f"the base dropped more than {FALL_DROP_M} m"
    floor = model.geom("floor").id
    soles = {model.geom(f"{s[0]}_sole").id: s for s in SIDE_NAMES}
    down, others = set(), 0
    for c in data.contact[:data.ncon]:
        pair = {int(c.geom1), int(c.geom2)}
        if floor not in pair:
            continue
        other = (pair - {floor}).pop() if len(pair) == 2 else floor
        if other in soles:
            down.add(soles[other])
        else:
            others += 1
    return Stand(seconds, fell, z0 - float(data.xpos[base_body][2]), math.degrees(tilt),
                 tuple(s for s in SIDE_NAMES if s in down), others,
                 float(np.median(durations[:max(1, i + 1)])) * 1e6)


def report(desc: RobotDescription, kin: Kinematics, figures: LegFigures,
           result: Stand | None) -> str:
    lines = [f"robot {desc.name} ({desc.source})",
             f"  model      {desc.model.kind}: {desc.model.resolve(desc.source)}",
             f"  joints     {kin.full_joints} movable: {len(desc.joint_names)} in the legs, "
             f"{len(desc.locked)} locked",
             f"  mass       {figures.mass:.2f} kg",
             f"  CoM        {figures.com_height:.3f} m above the soles (legs straight); base "
             f"{figures.base_height:.3f} m",
             f"  sole       {desc.sole_size[0]:.3f} x {desc.sole_size[1]:.3f} m; hips "
             f"{figures.hip_width:.3f} m apart"]
    for side in SIDE_NAMES:
        lines.append(f"  {side:5s} leg  thigh {figures.thigh[side]:.3f} m, shank "
                     f"{figures.shank[side]:.3f} m, ankle {figures.ankle_height[side]:.3f} m "
                     f"above the sole, reach {figures.reach[side]:.3f} m")
    lines.append("  joint map  (side, hip to ankle: name, axis at zero)")
    for side in SIDE_NAMES:
        joints = ", ".join(f"{n} {ax}" for n, ax in zip(desc.legs[side], figures.axes[side],
                                                        strict=True))
        lines.append(f"    {side:5s} {joints}")
    if result is not None:
        verdict = f"FELL: {result.fell}" if result.fell else "stood"
        others = (f", {result.other_contacts} other floor contacts" if result.other_contacts
                  else "")
        lines.append(f"  stand      {verdict} for {result.seconds:.1f} s: base "
                     f"{result.base_drop_m * 1e3:+.1f} mm lower, tilt up to "
                     f"{result.tilt_deg:.2f} deg, soles down: "
                     f"{', '.join(result.soles_down) or 'none'}{others}")
        lines.append(f"  mj_step    {result.step_us:.0f} us (median)")
    return "\n".join(lines)


def check(name_or_path: str, seconds: float = 2.0) -> tuple[str, bool]:
    """The report of a robot file and whether it stood (DescriptionError for a bad file)."""
    from .description import load_description

    desc = load_description(name_or_path)
    kin = load_kinematics(desc)
    figures = leg_figures(kin)
    result = stand(desc, figures, seconds) if seconds > 0 else None
    ok = result is None or (result.fell is None and len(result.soles_down) == 2)
    return report(desc, kin, figures, result), ok
