"""The robot and the suspension's quantities as ``visualization_msgs/MarkerArray`` (world frame),
for RViz, Foxglove and pictures of a bag (docs/contracts.md, "Topics and QoS").

- ``viz/robot`` (from ``mujoco_bridge``, every :data:`MARKER_PERIOD_S` of sim time): one marker
  per :class:`~hrp2_suspension.sim.scene.Shape`, namespace = the MuJoCo geom's name, id = the
  shape's part (a capsule is a cylinder, id 0, and its two end spheres, ids 1 and 2).
- ``viz/suspension`` (from ``motion_suspension``, at the same rate): the ZMP reference, the
  measured ZMP (the stabilizer's, from the foot F/T sensors, stamped with its own tick), the
  reference CoM, the capture point, the support polygon, both footprints, and the judge's
  state as text; everything in the judge's state colour once the suspension has begun.

Each message has one builder here; :class:`RobotMarkersEncoder` gives the bytes of
:func:`robot_markers_msg` without building it (the bridge's loop: 23 markers are 0.6 ms to
serialize, patching a template's poses is tens of microseconds; a test compares them).
"""

from __future__ import annotations

import struct

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..core.errors import MessageError
from ..core.overlay import SuspensionOverlay
from ..core.robot import SIDES
from ..sim.scene import Shape
from .convert import NS_PER_S, header, to_ns
from .schema import MessageEncoder

MARKER_PERIOD_S = 0.02  # s of sim time between marker arrays (50 Hz)
_KIND = {"box": Marker.CUBE, "sphere": Marker.SPHERE, "cylinder": Marker.CYLINDER,
         "mesh": Marker.MESH_RESOURCE}
_FOREVER = Duration(sec=0, nanosec=0)  # lifetime 0: until replaced by the next array


def _marker(t: float, ns: str, marker_id: int, kind: int, scale: tuple[float, float, float],
            rgba: tuple[float, float, float, float], position: tuple[float, float, float],
            quat_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)) -> Marker:
    return Marker(
        header=header(t, "world"), ns=ns, id=marker_id, type=kind, action=Marker.ADD,
        pose=Pose(position=Point(x=position[0], y=position[1], z=position[2]),
                  orientation=Quaternion(x=quat_xyzw[0], y=quat_xyzw[1], z=quat_xyzw[2],
                                         w=quat_xyzw[3])),
        scale=Vector3(x=scale[0], y=scale[1], z=scale[2]),
        color=ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
        lifetime=_FOREVER, frame_locked=False)


# ---------------------------------------------------------------------------------- robot
def robot_markers_msg(t: float, shapes: tuple[Shape, ...], pos: np.ndarray,
                      quat_wxyz: np.ndarray) -> MarkerArray:
    """``viz/robot`` at sim time ``t``: ``pos`` (n, 3) and ``quat_wxyz`` (n, 4) of the shapes
    (:class:`~hrp2_suspension.sim.scene.ShapePoser`)."""
    if pos.shape != (len(shapes), 3) or quat_wxyz.shape != (len(shapes), 4):
        raise MessageError(f"viz/robot: {len(shapes)} shapes, poses {pos.shape} and "
                           f"{quat_wxyz.shape}")
    markers = []
    for s, p, q in zip(shapes, pos.tolist(), quat_wxyz.tolist(), strict=True):
        marker = _marker(t, s.name, s.part, _KIND[s.kind], s.scale, s.rgba,
                         (p[0], p[1], p[2]), (q[1], q[2], q[3], q[0]))
        if s.kind == "mesh":
            marker.mesh_resource = s.mesh_uri  # drawn in the marker's colour
        markers.append(marker)
    return MarkerArray(markers=markers)


def robot_marker_poses(msg: MarkerArray) -> dict[tuple[str, int], tuple[np.ndarray, np.ndarray]]:
    """(namespace, id) -> (position (3,), quaternion (w, x, y, z)) of a ``viz/robot`` array."""
    out = {}
    for m in msg.markers:
        p, o = m.pose.position, m.pose.orientation
        out[(m.ns, m.id)] = (np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z]))
    return out


class RobotMarkersEncoder:
    """The CDR bytes of :func:`robot_markers_msg` for the same shapes: encoded once with
    sentinel stamps and poses, whose places are then patched (every field but the stamps
    and poses is the same in every array)."""

    _STAMP = struct.Struct("<iI")
    _POSE = struct.Struct("<7d")

    def __init__(self, shapes: tuple[Shape, ...]) -> None:
        self.shapes = shapes
        n = len(shapes)
        sentinel_t = 1234567.890123  # no real stamp: its bytes occur once per marker
        pos = np.array([[1e5 + i + 0.125, 2e5 + i + 0.25, 3e5 + i + 0.375] for i in range(n)])
        quat = np.array([[4e5 + i + 0.5, 5e5 + i + 0.625, 6e5 + i + 0.75, 7e5 + i + 0.875]
                         for i in range(n)])
        # exact bytes (rclpy's serialize_message may leave trailing bytes: wire.schema)
        template = MessageEncoder().encode("visualization_msgs/msg/MarkerArray",
                                           robot_markers_msg(sentinel_t, shapes, pos, quat))
        sec, nsec = divmod(to_ns(sentinel_t), NS_PER_S)
        stamp = self._STAMP.pack(sec, nsec)
        self._stamps = _all_offsets(template, stamp)
        self._poses = []
        for i in range(n):
            block = self._POSE.pack(*pos[i], *quat[i, 1:], quat[i, 0])
            found = _all_offsets(template, block)
            if len(found) != 1:
                raise MessageError(f"viz/robot: the pose of marker {i} is not found once")
            self._poses.append(found[0])
        if len(self._stamps) != n:
            raise MessageError(f"viz/robot: {len(self._stamps)} stamps in {n} markers")
        self._template = template

    def encode(self, t: float, pos: np.ndarray, quat_wxyz: np.ndarray) -> bytes:
        buf = bytearray(self._template)
        sec, nsec = divmod(to_ns(t), NS_PER_S)
        for off in self._stamps:
            self._STAMP.pack_into(buf, off, sec, nsec)
        for off, p, q in zip(self._poses, pos.tolist(), quat_wxyz.tolist(), strict=True):
            self._POSE.pack_into(buf, off, p[0], p[1], p[2], q[1], q[2], q[3], q[0])
        return bytes(buf)


def _all_offsets(data: bytes, part: bytes) -> list[int]:
    found, i = [], data.find(part)
    while i >= 0:
        found.append(i)
        i = data.find(part, i + 1)
    return found


# ---------------------------------------------------------------------------------- suspension
ZMP_REFERENCE_RGBA = (0.1, 0.45, 0.95, 1.0)
ZMP_MEASURED_RGBA = (0.9, 0.1, 0.1, 1.0)
COM_RGBA = (0.15, 0.15, 0.15, 1.0)
CAPTURE_POINT_RGBA = (0.6, 0.1, 0.8, 1.0)
WALKING_LINE_RGBA = (0.35, 0.35, 0.4, 1.0)


def _line(t: float, ns: str, marker_id: int, points: list[tuple[float, float, float]],
          rgba: tuple[float, float, float, float], width: float = 0.008) -> Marker:
    m = _marker(t, ns, marker_id, Marker.LINE_STRIP, (width, 0.0, 0.0), rgba, (0.0, 0.0, 0.0))
    m.points = [Point(x=x, y=y, z=z) for x, y, z in points]
    return m


def _closed(polygon: np.ndarray, z: float) -> list[tuple[float, float, float]]:
    pts = [(float(x), float(y), z) for x, y in polygon.tolist()]
    return pts + pts[:1]


def suspension_markers_msg(o: SuspensionOverlay,
                           zmp_measured: tuple[float, np.ndarray] | None) -> MarkerArray:
    """``viz/suspension`` for one tick; ``zmp_measured``: (its tick's time s, (x, y) m), None
    while no foot is loaded (its marker is then deleted)."""
    t, z = o.t, o.floor_z + 0.002  # just above the floor: drawn over the grid and soles
    com = (float(o.com[0]), float(o.com[1]), float(o.com[2]))
    state_rgba = (*o.colour, 1.0)
    line_rgba = state_rgba if o.held else WALKING_LINE_RGBA
    markers = [
        _marker(t, "zmp_reference", 0, Marker.SPHERE, (0.04,) * 3, ZMP_REFERENCE_RGBA,
                (float(o.zmp_reference[0]), float(o.zmp_reference[1]), z)),
        _marker(t, "com", 0, Marker.SPHERE, (0.06,) * 3, COM_RGBA, com),
        _line(t, "com", 1, [com, (com[0], com[1], z)], COM_RGBA, 0.004),  # its floor shadow
        _marker(t, "capture_point", 0, Marker.CYLINDER, (0.05, 0.05, 0.004), CAPTURE_POINT_RGBA,
                (float(o.capture_point[0]), float(o.capture_point[1]), z)),
        _line(t, "support_polygon", 0, _closed(o.support_polygon, z), state_rgba, 0.012),
    ]
    markers += [_line(t, "footprints", i, _closed(o.footprints[s][0], o.footprints[s][1] + 0.003),
                      line_rgba) for i, s in enumerate(SIDES)]
    if zmp_measured is None:
        gone = _marker(t, "zmp_measured", 0, Marker.SPHERE, (0.04,) * 3, ZMP_MEASURED_RGBA,
                       (0.0, 0.0, 0.0))
        gone.action = Marker.DELETE
        markers.append(gone)
    else:
        t_zmp, xy = zmp_measured
        markers.append(_marker(t_zmp, "zmp_measured", 0, Marker.SPHERE, (0.04,) * 3,
                               ZMP_MEASURED_RGBA, (float(xy[0]), float(xy[1]), z)))
    text = _marker(t, "judge", 0, Marker.TEXT_VIEW_FACING, (0.0, 0.0, 0.08), state_rgba,
                   (float(o.com[0]), float(o.com[1]), float(o.com[2]) + 1.0))
    text.text = o.label
    markers.append(text)
    return MarkerArray(markers=markers)
