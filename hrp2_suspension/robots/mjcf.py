"""The simulation model of a robot file: its MJCF as is, or one built from its URDF.

A URDF becomes a MuJoCo model in four steps, cached by the content of what went in
(``$XDG_CACHE_HOME/hrp2_suspension/robots``, or ``~/.cache``; nothing is downloaded):

1. its collision meshes to STL (COLLADA through trimesh and pycollada; STL and OBJ as they
   are), each named by its content's hash; its visuals left out;
2. MuJoCo's URDF compiler (``discardvisual``, ``fusestatic="false"``: every link stays a body)
   and ``mj_saveLastXML``;
3. the locked joints removed, their angle turned into their body's pose;
4. what the package's simulator reads added under the names the shipped MJCF uses: a free
   joint on the base, the floor, a box sole per foot at the sole frame (the sole boxes are
   what walks on the floor; every other geom collides with the floor only, for fall
   detection, and the feet's own meshes with nothing), the F/T and IMU sites and sensors,
   a torque motor per leg joint limited to its ``torque_limit``.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .description import SIDE_NAMES, DescriptionError, RobotDescription

SOLE_THICKNESS = 0.02  # m, of the sole boxes added under a URDF's feet
MESH_SUFFIXES_MUJOCO_READS = (".stl", ".obj")
# as the shipped MJCF: 1 kHz, implicit-fast, Newton, pyramidal cones
OPTION = {"timestep": "0.001", "integrator": "implicitfast", "solver": "Newton",
          "iterations": "50", "tolerance": "1e-10", "cone": "pyramidal",
          "gravity": "0 0 -9.81"}
JOINT_DEFAULTS = {"damping": "0.2", "armature": "0.15"}  # as the shipped MJCF's legs


def cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hrp2_suspension" / "robots"


def simulation_model(desc: RobotDescription) -> Path:
    """The MJCF file MuJoCo simulates for ``desc``: the file itself for an MJCF, else the one
    built from the URDF (cached)."""
    path = desc.model.resolve()
    if not desc.model.is_urdf:
        return path
    urdf = path.read_bytes()
    # this module's own text is part of the key: a change to the builder builds them again
    key = hashlib.sha1(urdf + repr(desc).encode() + Path(__file__).read_bytes()
                       ).hexdigest()[:16]
    folder = cache_root() / f"{desc.name}-{key}"
    model = folder / "model.xml"
    if model.is_file():
        return model
    folder.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{desc.name}-", dir=folder.parent))
    try:
        text = _build(desc, path, work)
        (work / "model.xml").write_text(text)
        _check_loads(desc, work / "model.xml")  # nothing broken goes into the cache
        try:
            work.rename(folder)  # whole or not at all: another process may have built it
        except OSError:
            if not model.is_file():
                raise
        for stale in folder.parent.glob(f"{desc.name}-*"):  # earlier builds of this robot
            if stale != folder and (stale / "model.xml").is_file():
                shutil.rmtree(stale, ignore_errors=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return model


def _check_loads(desc: RobotDescription, path: Path) -> None:
    import mujoco

    try:
        mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise DescriptionError(desc.source, f"model.{desc.model.kind}",
                               f"the MJCF built from the URDF does not load: {exc}") from exc


def _mesh_file(filename: str, urdf: Path, package_module: str | None) -> Path:
    """A URDF mesh reference (``package://NAME/...``, ``file://...`` or a relative path) on
    this machine."""
    if filename.startswith("file://"):
        return Path(filename[len("file://"):])
    if not filename.startswith("package://"):
        return urdf.parent / filename
    name, _, rel = filename[len("package://"):].partition("/")
    candidates = [parent / name / rel for parent in urdf.parents]
    candidates += [parent / rel for parent in urdf.parents]
    try:
        import importlib

        module = importlib.import_module(name if package_module is None else package_module)
        roots = [Path(str(getattr(module, "meshes_path", ""))).parent,
                 Path(module.__file__).parent]
        candidates += [root / rel for root in roots]
    except ImportError:
        pass
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise DescriptionError("robot", "model", f"mesh {filename} not found near {urdf}")


def _stl(source: Path, meshes: Path) -> Path:
    """``source`` as a mesh MuJoCo reads, in ``meshes``, named by its content's hash."""
    data = source.read_bytes()
    suffix = source.suffix.lower()
    out_suffix = suffix if suffix in MESH_SUFFIXES_MUJOCO_READS else ".stl"
    out = meshes / f"{hashlib.sha1(data).hexdigest()[:16]}{out_suffix}"
    if out.is_file():
        return out
    part = out.with_name(f".{out.name}.{os.getpid()}")  # whole or not at all
    if suffix in MESH_SUFFIXES_MUJOCO_READS:
        shutil.copyfile(source, part)
        part.replace(out)
        return out
    try:
        import trimesh
    except ImportError as exc:
        raise DescriptionError("robot", "model", f"{source.name}: converting {suffix} meshes "
                               "needs trimesh and pycollada (pip install trimesh pycollada)"
                               ) from exc
    mesh = trimesh.load(str(source), force="mesh")
    if mesh.is_empty:
        raise DescriptionError("robot", "model", f"{source}: an empty mesh")
    mesh.export(str(part), file_type="stl")
    part.replace(out)
    return out


def _urdf_for_mujoco(desc: RobotDescription, urdf: Path) -> str:
    tree = ET.parse(urdf)
    robot = tree.getroot()
    meshes = cache_root() / "meshes"  # by content: shared by every build
    meshes.mkdir(parents=True, exist_ok=True)
    package = desc.model.value if desc.model.kind == "urdf_package" else None
    for link in robot.iter("link"):
        for visual in list(link.findall("visual")):
            link.remove(visual)
        for mesh in link.iter("mesh"):
            mesh.set("filename", str(_stl(_mesh_file(mesh.get("filename", ""), urdf, package),
                                          meshes)))
    for old in robot.findall("mujoco"):
        robot.remove(old)
    extension = ET.SubElement(robot, "mujoco")
    ET.SubElement(extension, "compiler", discardvisual="true", fusestatic="false",
                  strippath="false", balanceinertia="true")
    return ET.tostring(robot, encoding="unicode")


def _floats(text: str | None, default: list[float]) -> np.ndarray:
    return np.array([float(v) for v in text.split()] if text else default)


def _text(values: np.ndarray) -> str:
    return " ".join(f"{v:.12g}" for v in values)


def _lock(body: ET.Element, joint: ET.Element, angle: float) -> None:
    """Turn ``joint`` (a hinge of ``body``) by ``angle`` into the body's pose, and remove it."""
    import mujoco

    if joint.get("type", "hinge") != "hinge":
        raise DescriptionError("robot", f"locked.{joint.get('name')}", "not a hinge joint")
    pos = _floats(body.get("pos"), [0.0, 0.0, 0.0])
    quat = _floats(body.get("quat"), [1.0, 0.0, 0.0, 0.0])
    anchor = _floats(joint.get("pos"), [0.0, 0.0, 0.0])
    axis = _floats(joint.get("axis"), [0.0, 0.0, 1.0])
    turn = np.zeros(4)
    mujoco.mju_axisAngle2Quat(turn, axis / np.linalg.norm(axis), angle)
    turned_anchor = np.zeros(3)
    mujoco.mju_rotVecQuat(turned_anchor, anchor, turn)
    shift = np.zeros(3)
    mujoco.mju_rotVecQuat(shift, anchor - turned_anchor, quat)
    new_quat = np.zeros(4)
    mujoco.mju_mulQuat(new_quat, quat, turn)
    body.set("pos", _text(pos + shift))
    body.set("quat", _text(new_quat))
    body.remove(joint)


def _relative_pose(model: object, data: object, parent: str, child: str
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Pose of body ``child`` in body ``parent``'s frame at the model's reference posture."""
    import mujoco

    p, c = (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in (parent, child))
    rot_p = data.xmat[p].reshape(3, 3)
    pos = rot_p.T @ (data.xpos[c] - data.xpos[p])
    q_inv = np.zeros(4)
    mujoco.mju_negQuat(q_inv, data.xquat[p])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, q_inv, data.xquat[c])
    return pos, quat


def _body_of(name: str, bodies: dict[str, ET.Element], urdf_root: ET.Element) -> str:
    """The MuJoCo body of a URDF frame name: a link, or the child link of a fixed joint."""
    if name in bodies:
        return name
    for joint in urdf_root.iter("joint"):
        if joint.get("name") == name:
            child = joint.find("child")
            if child is not None and child.get("link") in bodies:
                return child.get("link")
    raise DescriptionError("robot", "frame", f"{name!r}: no link or joint of that name")


def _build(desc: RobotDescription, urdf: Path, work: Path) -> str:
    import mujoco

    text = _urdf_for_mujoco(desc, urdf)
    try:
        compiled = mujoco.MjModel.from_xml_string(text)
    except ValueError as exc:
        raise DescriptionError(desc.source, "model", f"MuJoCo cannot load {urdf}: {exc}"
                               ) from exc
    saved = work / "saved.xml"
    mujoco.mj_saveLastXML(str(saved), compiled)
    data = mujoco.MjData(compiled)
    mujoco.mj_kinematics(compiled, data)
    root = ET.parse(saved).getroot()
    saved.unlink()
    root.set("model", desc.name)
    world = root.find("worldbody")
    bodies = {b.get("name"): b for b in world.iter("body")}
    parent_of = {c: p for p in world.iter("body") for c in p.findall("body")}
    if desc.base not in bodies:
        raise DescriptionError(desc.source, "base", f"no link {desc.base!r}")
    urdf_root = ET.parse(urdf).getroot()
    leg_last = {side: desc.legs[side][-1] for side in SIDE_NAMES}
    foot_body = {}
    for body in world.iter("body"):
        for joint in list(body.findall("joint")):
            name = joint.get("name")
            if name in desc.locked:
                _lock(body, joint, desc.locked[name])
            elif name in leg_last.values():
                foot_body[next(s for s in SIDE_NAMES if leg_last[s] == name)] = body
            elif name not in desc.joint_names:
                raise DescriptionError(desc.source, "locked", f"joint {name} is neither in a "
                                       "leg nor locked")
            for key, value in JOINT_DEFAULTS.items():
                if joint.get(key) is None and name in desc.joint_names:
                    joint.set(key, value)

    # a mimic joint (MuJoCo's joint equality) of a locked joint goes with it
    for equality in root.findall("equality"):
        for constraint in list(equality):
            if {constraint.get("joint1"), constraint.get("joint2")} & set(desc.locked):
                equality.remove(constraint)
        if len(equality) == 0:
            root.remove(equality)

    def in_subtree(body: ET.Element, top: ET.Element) -> bool:
        while body is not None:
            if body is top:
                return True
            body = parent_of.get(body)
        return False

    for body in world.iter("body"):
        foot = any(in_subtree(body, foot_body[s]) for s in SIDE_NAMES)
        for k, geom in enumerate(body.findall("geom")):
            if not geom.get("name"):  # named after its link (the viewers' marker namespaces)
                geom.set("name", body.get("name") + ("" if k == 0 else f"_{k}"))
            geom.set("contype", "0" if foot else "2")  # the floor: conaffinity 3
            geom.set("conaffinity", "0")
    hx, hy = desc.sole_size[0] / 2, desc.sole_size[1] / 2
    for side in SIDE_NAMES:
        foot = foot_body[side]
        sole_body = _body_of(desc.soles[side].frame, bodies, urdf_root)
        pos, quat = _relative_pose(compiled, data, foot.get("name"), sole_body)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat)
        rot = rot.reshape(3, 3)
        sole = pos + rot @ np.array(desc.soles[side].offset)
        prefix = side[0]
        # the box's bottom face is the sole (as hrp2c.xml's): its centre half a thickness up
        ET.SubElement(foot, "geom", name=f"{prefix}_sole", type="box",
                      size=_text([hx, hy, SOLE_THICKNESS / 2]),
                      pos=_text(sole + rot @ [0.0, 0.0, SOLE_THICKNESS / 2]), quat=_text(quat),
                      contype="1", conaffinity="0", condim="3", friction="1.0 0.005 0.0001",
                      solref="0.02 1", solimp="0.9 0.95 0.001", rgba="0.2 0.2 0.25 1")
        ET.SubElement(foot, "site", name=f"{prefix}_sole_site", pos=_text(sole),
                      quat=_text(quat))
        ft_pos, ft_quat = _relative_pose(
            compiled, data, foot.get("name"),
            _body_of(desc.force_torque[side], bodies, urdf_root))
        ET.SubElement(foot, "site", name=f"{prefix}_ft", pos=_text(ft_pos),
                      quat=_text(ft_quat))
    base = bodies[desc.base]
    if parent_of.get(base) is not None:
        raise DescriptionError(desc.source, "base", f"{desc.base} is not the URDF's root link")
    base.insert(0, ET.Element("freejoint", name="root"))
    imu_pos, imu_quat = _relative_pose(compiled, data, desc.base,
                                       _body_of(desc.imu, bodies, urdf_root))
    ET.SubElement(base, "site", name="imu", pos=_text(imu_pos), quat=_text(imu_quat))
    ET.SubElement(world, "light", name="sun", pos="0 0 4", dir="0 0 -1", directional="true")
    floor = ET.Element("geom", name="floor", type="plane", size="0 0 0.05", contype="1",
                       conaffinity="3", priority="1", rgba="0.5 0.55 0.6 1")
    world.insert(0, floor)
    option = root.find("option")
    if option is None:
        option = ET.Element("option")
        root.insert(1, option)
    for key, value in OPTION.items():
        option.set(key, value)
    for old in root.findall("actuator") + root.findall("sensor"):
        root.remove(old)
    actuator = ET.SubElement(root, "actuator")
    limits = desc.torque_limit + desc.torque_limit
    for name, limit in zip(desc.joint_names, limits, strict=True):
        ET.SubElement(actuator, "motor", name=name, joint=name, ctrllimited="true",
                      ctrlrange=f"{-limit:.6g} {limit:.6g}")
    sensor = ET.SubElement(root, "sensor")
    ET.SubElement(sensor, "gyro", name="imu_gyro", site="imu")
    ET.SubElement(sensor, "accelerometer", name="imu_accel", site="imu")
    ET.SubElement(sensor, "framequat", name="imu_quat_truth", objtype="site", objname="imu")
    for side in SIDE_NAMES:
        prefix = side[0]
        ET.SubElement(sensor, "force", name=f"{prefix}_ft_force", site=f"{prefix}_ft")
        ET.SubElement(sensor, "torque", name=f"{prefix}_ft_torque", site=f"{prefix}_ft")
    return ET.tostring(root, encoding="unicode")
