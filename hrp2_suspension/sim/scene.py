"""The robot and its world as simple shapes, for viewers (RViz, Foxglove, pictures of a bag).

Every visible geom of the compiled MuJoCo model (the robot's bodies and the scenario's terrain
boxes; not the infinite floor plane, which a viewer draws as its grid) becomes one or more
:class:`Shape`: boxes, spheres and cylinders, the primitives that ``visualization_msgs/Marker``
and MuJoCo's own scene share; a capsule is a cylinder and two spheres; a mesh is its mesh file
(``Marker.MESH_RESOURCE``, a ``file://`` URI that RViz and Foxglove load), posed in the file's
own frame. :class:`ShapePoser` reads where each one is now from the simulator's state (world
frame). ROS-free: the messages are built in :mod:`hrp2_suspension.wire.markers`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal, cast

import mujoco
import numpy as np

from ..core.errors import ModelError

ShapeKind = Literal["box", "sphere", "cylinder", "mesh"]


@dataclass(frozen=True)
class Shape:
    """One drawable primitive of a geom.

    ``scale``: full extents along the shape's own axes, m (as ``Marker.scale``: a box's edge
    lengths, a sphere's or cylinder's diameter and a cylinder's height along z). ``offset``: m
    along the geom's z axis from the geom's centre (a capsule's end caps, +-half length).
    A mesh: ``mesh_uri`` its file, ``frame_pos`` and ``frame_quat`` (w, x, y, z) the file's
    frame in the geom's (MuJoCo moves a mesh to its centre of mass when it compiles it).
    """

    name: str  # the geom's name (the marker namespace)
    part: int  # 0, 1, 2 within the geom (the marker id)
    kind: ShapeKind
    geom: int  # MuJoCo geom id
    scale: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    offset: float = 0.0
    mesh_uri: str = ""
    frame_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


def _geom_name(model: mujoco.MjModel, geom: int) -> str:
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom)
    return name if name else f"geom{geom}"


def scene_shapes(model: mujoco.MjModel) -> tuple[Shape, ...]:
    """The shapes of every visible geom (alpha > 0) but planes, in geom order.

    :class:`ModelError` for a geom with no primitive to draw it (height field, SDF) or a
    mesh without its file: a viewer would silently miss a body.
    """
    g = mujoco.mjtGeom
    shapes: list[Shape] = []
    for geom in range(model.ngeom):
        kind = int(model.geom_type[geom])
        rgba = tuple(float(v) for v in model.geom_rgba[geom])
        if kind == g.mjGEOM_PLANE or rgba[3] <= 0.0:
            continue
        name = _geom_name(model, geom)
        size = [float(v) for v in model.geom_size[geom]]
        if kind == g.mjGEOM_BOX:
            parts = [("box", (2 * size[0], 2 * size[1], 2 * size[2]), 0.0)]
        elif kind == g.mjGEOM_SPHERE:
            parts = [("sphere", (2 * size[0],) * 3, 0.0)]
        elif kind == g.mjGEOM_ELLIPSOID:
            parts = [("sphere", (2 * size[0], 2 * size[1], 2 * size[2]), 0.0)]
        elif kind == g.mjGEOM_CYLINDER:
            parts = [("cylinder", (2 * size[0], 2 * size[0], 2 * size[1]), 0.0)]
        elif kind == g.mjGEOM_CAPSULE:
            r, half = size[0], size[1]
            parts = [("cylinder", (2 * r, 2 * r, 2 * half), 0.0),
                     ("sphere", (2 * r,) * 3, half), ("sphere", (2 * r,) * 3, -half)]
        elif kind == g.mjGEOM_MESH:
            shapes.append(_mesh_shape(model, geom, name, rgba))
            continue
        else:
            raise ModelError(f"geom {name!r}: MuJoCo geom type {g(kind).name} has no marker "
                             "shape (box, sphere, ellipsoid, cylinder, capsule, mesh)")
        shapes += [Shape(name, i, cast(ShapeKind, kind_), geom, scale, rgba, offset)
                   for i, (kind_, scale, offset) in enumerate(parts)]
    return tuple(shapes)


def mesh_file(model: mujoco.MjModel, mesh: int) -> str:
    """The file mesh ``mesh`` of ``model`` was loaded from ("" for a mesh given inline)."""
    start = int(model.mesh_pathadr[mesh])
    return bytes(model.paths[start:]).split(b"\0", 1)[0].decode() if start >= 0 else ""


def _mesh_shape(model: mujoco.MjModel, geom: int, name: str,
                rgba: tuple[float, ...]) -> Shape:
    mesh = int(model.geom_dataid[geom])
    path = mesh_file(model, mesh)
    if not path or not Path(path).is_file():
        raise ModelError(f"geom {name!r}: its mesh has no file to draw it from ({path!r})")
    # the geom frame is the mesh's after MuJoCo moved it by (mesh_pos, mesh_quat): the file's
    # own frame is the inverse of that move
    inverse = np.zeros(4)
    mujoco.mju_negQuat(inverse, model.mesh_quat[mesh])
    pos = np.zeros(3)
    mujoco.mju_rotVecQuat(pos, -np.asarray(model.mesh_pos[mesh]), inverse)
    scale = tuple(float(v) for v in model.mesh_scale[mesh])
    return Shape(name, 0, "mesh", geom, cast(tuple[float, float, float], scale),
                 cast(tuple[float, float, float, float], rgba),
                 mesh_uri=Path(path).resolve().as_uri(),
                 frame_pos=cast(tuple[float, float, float], tuple(pos.tolist())),
                 frame_quat=cast(tuple[float, float, float, float], tuple(inverse.tolist())))


class ShapePoser:
    """Where each shape of ``model`` is for a state ``qpos``: positions (n, 3), m, world frame,
    and orientations (n, 4) as quaternions (w, x, y, z).

    From ``mj_kinematics`` of the given ``qpos`` in a scratch ``MjData``: after ``mj_step`` the
    simulator's own ``geom_xpos`` still belongs to the state before the step (1 ms, up to 1.5 mm
    of a swinging foot), while the ground truth's ``qpos`` is the state after it.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.shapes = scene_shapes(model)
        self._data = mujoco.MjData(model)
        self._geoms = np.array([s.geom for s in self.shapes], dtype=int)
        self._offsets = np.array([s.offset for s in self.shapes])
        # the meshes' file frames in their geoms' (None: no mesh, nothing more to do)
        meshes = [i for i, s in enumerate(self.shapes) if s.kind == "mesh"]
        self._meshes = (np.array(meshes, dtype=int),
                        np.array([self.shapes[i].frame_pos for i in meshes]),
                        np.array([self.shapes[i].frame_quat for i in meshes])) if meshes else None

    def poses(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = self._data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        geoms = self._geoms
        xmat = d.geom_xmat[geoms]
        pos = d.geom_xpos[geoms] + xmat.reshape(-1, 3, 3)[:, :, 2] * self._offsets[:, None]
        quat = np.empty((len(geoms), 4))
        for i, mat in enumerate(xmat):
            mujoco.mju_mat2Quat(quat[i], mat)
        if self._meshes is not None:
            index, frame_pos, frame_quat = self._meshes
            shift = np.zeros(3)
            for k, i in enumerate(index.tolist()):
                mujoco.mju_rotVecQuat(shift, frame_pos[k], quat[i])
                pos[i] += shift
                turned = np.zeros(4)
                mujoco.mju_mulQuat(turned, quat[i], frame_quat[k])
                quat[i] = turned
        return pos, quat
