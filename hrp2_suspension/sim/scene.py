"""The robot and its world as simple shapes, for viewers (RViz, Foxglove, pictures of a bag).

Every visible geom of the compiled MuJoCo model (the robot's bodies and the scenario's terrain
boxes; not the infinite floor plane, which a viewer draws as its grid) becomes one or more
:class:`Shape`: boxes, spheres and cylinders, the primitives that ``visualization_msgs/Marker``
and MuJoCo's own scene share; a capsule is a cylinder and two spheres. :func:`shape_poses` reads
where each one is now from the simulator's state (world frame). ROS-free: the messages are built
in :mod:`hrp2_suspension.wire.markers`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, cast

import mujoco
import numpy as np

from ..core.errors import ModelError

ShapeKind = Literal["box", "sphere", "cylinder"]


@dataclass(frozen=True)
class Shape:
    """One drawable primitive of a geom.

    ``scale``: full extents along the shape's own axes, m (as ``Marker.scale``: a box's edge
    lengths, a sphere's or cylinder's diameter and a cylinder's height along z). ``offset``: m
    along the geom's z axis from the geom's centre (a capsule's end caps, +-half length).
    """

    name: str  # the geom's name (the marker namespace)
    part: int  # 0, 1, 2 within the geom (the marker id)
    kind: ShapeKind
    geom: int  # MuJoCo geom id
    scale: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    offset: float = 0.0


def _geom_name(model: mujoco.MjModel, geom: int) -> str:
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom)
    return name if name else f"geom{geom}"


def scene_shapes(model: mujoco.MjModel) -> tuple[Shape, ...]:
    """The shapes of every visible geom (alpha > 0) but planes, in geom order.

    :class:`ModelError` for a geom with no primitive to draw it (mesh, height field, SDF):
    a viewer would silently miss a body.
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
        else:
            raise ModelError(f"geom {name!r}: MuJoCo geom type {g(kind).name} has no marker "
                             "shape (box, sphere, ellipsoid, cylinder, capsule)")
        shapes += [Shape(name, i, cast(ShapeKind, kind_), geom, scale, rgba, offset)
                   for i, (kind_, scale, offset) in enumerate(parts)]
    return tuple(shapes)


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
        return pos, quat
