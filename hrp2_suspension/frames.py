"""Photo strips of a run, like the paper's sequence photographs (Figs 7-11).

The robot is rendered offscreen with :class:`mujoco.Renderer` from the side (the camera stands
on the -y side looking along +y, so walking in +x goes left to right), the camera tracking the
waist x position of each frame; the time is written under every frame and the frames are put
side by side in one PNG.

Offscreen rendering needs an OpenGL context without a display: ``MUJOCO_GL=egl`` (GPU / Mesa
EGL) or ``MUJOCO_GL=osmesa`` (software). MuJoCo reads the variable once, when it is first
imported, so this module sets ``egl`` as the default before importing mujoco; a process that
imported mujoco earlier must set it itself (the test session's conftest does).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image, ImageDraw, ImageFont  # noqa: E402

MAX_FRAMES = 12
CAPTION_HEIGHT = 30  # px of caption band under each frame


@dataclass(frozen=True)
class SideCamera:
    """A free camera beside the walk line, following the waist along x."""

    distance: float = 2.6  # m from the look-at point
    azimuth: float = 90.0  # deg: looks along +y from the -y side, +x is to the right
    elevation: float = -8.0  # deg, slightly from above
    lookat_y: float = 0.0  # m
    lookat_z: float = 0.62  # m, about the waist height of the robot

    def camera(self) -> mujoco.MjvCamera:
        """A free MuJoCo camera set up so (its look-at point is each frame's)."""
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.distance, cam.azimuth, cam.elevation = self.distance, self.azimuth, self.elevation
        return cam


def frame_times(result: dict, frame_dt: float, t_end: float) -> list[float]:
    """Times of a photo strip: every ``frame_dt`` s from max(0, t_judge - 2 frame_dt) (from
    t_disturbance if that is earlier) to t_stopped + frame_dt (the fall + frame_dt, else
    ``t_end``), at most :data:`MAX_FRAMES`. Without a judgement the strip covers the run from 0
    (or from 2 frames before the disturbance). When the span holds more frames than allowed,
    a suspended run keeps the last ones (the stop), any other the first ones."""
    if not (math.isfinite(frame_dt) and frame_dt > 0):
        raise ValueError(f"frame_dt must be a positive number of seconds, got {frame_dt}")
    t_judge = result.get("t_judge")
    t_dist = result.get("t_disturbance")
    if t_judge is not None:
        start = max(0.0, t_judge - 2 * frame_dt)
        if t_dist is not None and t_dist < start:
            start = max(0.0, t_dist)
    elif t_dist is not None:
        start = max(0.0, t_dist - 2 * frame_dt)
    else:
        start = 0.0
    if result.get("t_stopped") is not None:
        end = result["t_stopped"] + frame_dt
    elif result.get("t_fall") is not None:
        end = result["t_fall"] + frame_dt
    else:
        end = t_end
    end = min(end, t_end)
    start = min(start, t_end)
    n = int(math.floor((end - start) / frame_dt + 1e-9)) + 1
    if n > MAX_FRAMES:
        if result.get("suspended"):
            start = end - (MAX_FRAMES - 1) * frame_dt
        n = MAX_FRAMES
    return [round(start + k * frame_dt, 6) for k in range(n)]


def _font(size: int) -> ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one bitmap size
        return ImageFont.load_default()


def _renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    # the offscreen framebuffer must hold the image (the model's <global offwidth/offheight>)
    vis = model.vis.global_
    vis.offwidth = max(int(vis.offwidth), width)
    vis.offheight = max(int(vis.offheight), height)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # mujoco raises several types (FatalError, ImportError, ...)
        gl = os.environ.get("MUJOCO_GL", "")
        raise RuntimeError(
            f"cannot create an OpenGL context for offscreen rendering (MUJOCO_GL={gl!r}): "
            f"{exc}. Set MUJOCO_GL=egl (GPU or Mesa EGL) or MUJOCO_GL=osmesa (software) in the "
            "environment before Python first imports mujoco."
        ) from exc


def _write_strip(path: Path, model: mujoco.MjModel, n: int, width: int, height: int,
                 caption: int, font_size: int,
                 frame: Callable[[int, mujoco.Renderer], tuple[np.ndarray, list[str]]]) -> None:
    """``n`` frames side by side, each ``frame(k, renderer)`` -> (its image, its caption
    lines), the lines centred under it in a band of ``caption`` px, written as one PNG."""
    font = _font(font_size)
    strip = Image.new("RGB", (width * n, height + caption), "white")
    draw = ImageDraw.Draw(strip)
    renderer = _renderer(model, width, height)
    try:
        for k in range(n):
            image, lines = frame(k, renderer)
            x0 = k * width
            strip.paste(Image.fromarray(image), (x0, 0))
            if k:
                draw.line([(x0, 0), (x0, height + caption)], fill=(90, 90, 90), width=1)
            for line, text in enumerate(lines):
                box = draw.textbbox((0, 0), text, font=font)
                draw.text((x0 + max(2, (width - (box[2] - box[0])) / 2), height + 4 + 22 * line),
                          text, fill="black", font=font)
    finally:
        renderer.close()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    strip.save(path)


def render_strip(
    model: mujoco.MjModel,
    qpos_log: list[np.ndarray],
    t_log: list[float],
    times: list[float],
    path: Path,
    width: int = 320,
    height: int = 400,
    camera: SideCamera | None = None,
    labels: list[str] | None = None,
) -> None:
    """Render the robot at each of ``times`` (the logged qpos of the nearest tick) and write the
    frames side by side, the time (and ``labels[i]`` if given) under each, as one PNG of
    ``len(times) * width`` by ``height + CAPTION_HEIGHT`` pixels.

    Raises RuntimeError when no OpenGL context can be created (set MUJOCO_GL=egl or osmesa).
    """
    if not times:
        raise ValueError("no frame times given")
    n_log = min(len(qpos_log), len(t_log))
    if n_log == 0:
        raise ValueError("empty qpos log")
    if labels is not None and len(labels) != len(times):
        raise ValueError("labels must be one per frame time")
    cam_cfg = camera or SideCamera()
    t_arr = np.asarray(t_log[:n_log], dtype=float)
    try:
        waist = model.body("waist").id
    except KeyError:
        waist = 1  # the floating base: first body after the world
    data = mujoco.MjData(model)
    cam = cam_cfg.camera()

    def frame(k: int, renderer: mujoco.Renderer) -> tuple[np.ndarray, list[str]]:
        time = times[k]
        i = int(np.clip(np.searchsorted(t_arr, time - 1e-9), 0, n_log - 1))
        if i > 0 and abs(t_arr[i - 1] - time) < abs(t_arr[i] - time):
            i -= 1
        data.qpos[:] = qpos_log[i]
        mujoco.mj_forward(model, data)
        cam.lookat[:] = [float(data.xpos[waist][0]), cam_cfg.lookat_y, cam_cfg.lookat_z]
        renderer.update_scene(data, camera=cam)
        text = f"t = {round(float(t_arr[i]), 3):g} s"
        if labels and labels[k]:
            text += f"  {labels[k]}"
        return renderer.render(), [text]

    _write_strip(path, model, len(times), width, height, CAPTION_HEIGHT, 18, frame)


# ---------------------------------------------------------------------------------- markers
# an empty world to draw marker arrays in (the floor, a light; the markers bring the rest)
_MARKER_WORLD = """
<mujoco>
  <visual><global offwidth="1280" offheight="720"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.6 0.65" rgb2="0.45 0.5 0.55"
             width="512" height="512" mark="edge" markrgb="0.3 0.3 0.3"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.05"/>
  </asset>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom type="plane" size="0 0 0.05" material="floor"/>
  </worldbody>
</mujoco>
"""
# visualization_msgs/Marker type constants (the message's own values)
_CUBE, _SPHERE, _CYLINDER, _LINE_STRIP, _TEXT, _MESH_RESOURCE = 1, 2, 3, 4, 9, 10
_ADD = 0


def _marker_world(uris: list[str]) -> tuple[mujoco.MjModel, dict[str, int]]:
    """The empty world with the mesh files of ``uris`` (``file://``) loaded as its meshes, in
    that order (what a MESH_RESOURCE marker is drawn with), and each URI's mesh id."""
    spec = mujoco.MjSpec.from_string(_MARKER_WORLD)
    for i, uri in enumerate(uris):
        if not uri.startswith("file://"):
            raise ValueError(f"mesh marker {uri!r}: only file:// meshes are drawn here")
        spec.add_mesh(name=f"mesh{i}", file=uri[len("file://"):])
    return spec.compile(), {uri: i for i, uri in enumerate(uris)}


def _add_geom(scene: mujoco.MjvScene, kind: int, size: np.ndarray, pos: np.ndarray,
              mat: np.ndarray, rgba: np.ndarray) -> None:
    if scene.ngeom >= scene.maxgeom:
        raise RuntimeError(f"the picture holds at most {scene.maxgeom} shapes")
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, size, pos, mat, rgba)
    scene.ngeom += 1


def _add_line(scene: mujoco.MjvScene, a: np.ndarray, b: np.ndarray, width: float,
              rgba: np.ndarray) -> None:
    if scene.ngeom >= scene.maxgeom:
        raise RuntimeError(f"the picture holds at most {scene.maxgeom} shapes")
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                        np.eye(3).ravel(), rgba)
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, width / 2, a, b)
    scene.ngeom += 1


def add_markers(scene: mujoco.MjvScene, markers: list, alpha: float = 1.0,
                model: mujoco.MjModel | None = None,
                meshes: dict[str, int] | None = None) -> list[str]:
    """Draw ``visualization_msgs/Marker``-like objects (rclpy or rosbags messages) into a
    MuJoCo scene: cubes, spheres (ellipsoids when unequal), cylinders, line strips and the
    meshes ``model`` holds (``meshes``: each URI's mesh id, :func:`_marker_world`), their
    opacity times ``alpha``; the texts are returned (for the caption), other types raise
    ValueError (not silently left out)."""
    meshes = meshes or {}
    g = mujoco.mjtGeom
    texts = []
    for m in markers:
        if m.action != _ADD:
            continue
        p, o, s, c = m.pose.position, m.pose.orientation, m.scale, m.color
        pos = np.array([p.x, p.y, p.z])
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, np.array([o.w, o.x, o.y, o.z]))
        rgba = np.array([c.r, c.g, c.b, c.a * alpha], dtype=np.float32)
        half = np.array([s.x, s.y, s.z]) / 2
        if m.type == _CUBE:
            _add_geom(scene, g.mjGEOM_BOX, half, pos, mat, rgba)
        elif m.type == _SPHERE:
            kind = g.mjGEOM_SPHERE if np.ptp(half) < 1e-12 else g.mjGEOM_ELLIPSOID
            _add_geom(scene, kind, half, pos, mat, rgba)
        elif m.type == _CYLINDER:
            _add_geom(scene, g.mjGEOM_CYLINDER, half, pos, mat, rgba)
        elif m.type == _LINE_STRIP:
            pts = [np.array([q.x, q.y, q.z]) for q in m.points]
            for a, b in zip(pts, pts[1:], strict=False):
                _add_line(scene, a, b, float(s.x), rgba)
        elif m.type == _MESH_RESOURCE and m.mesh_resource in meshes:
            # MuJoCo keeps the mesh moved to its centre (mesh_pos, mesh_quat): the marker's
            # pose is the file's frame
            mesh = meshes[m.mesh_resource]
            world_quat = np.zeros(4)
            mujoco.mju_mulQuat(world_quat, np.array([o.w, o.x, o.y, o.z]),
                               model.mesh_quat[mesh])
            shift = np.zeros(3)
            mujoco.mju_rotVecQuat(shift, model.mesh_pos[mesh], np.array([o.w, o.x, o.y, o.z]))
            mujoco.mju_quat2Mat(mat, world_quat)
            _add_geom(scene, g.mjGEOM_MESH, np.ones(3), pos + shift, mat, rgba)
            scene.geoms[scene.ngeom - 1].dataid = 2 * mesh  # MuJoCo's id of a mesh's faces
        elif m.type == _TEXT:
            texts.append(m.text)
        else:
            raise ValueError(f"marker {m.ns}/{m.id}: type {m.type} is not drawn here")
    return texts


def render_marker_strip(frames: list[tuple[float, list, list]], path: Path, width: int = 320,
                        height: int = 400, camera: SideCamera | None = None,
                        follow: str | None = None, robot_alpha: float = 0.5) -> None:
    """A photo strip drawn from marker arrays alone (a bag's ``viz/robot`` and
    ``viz/suspension``): ``frames`` is [(t s, robot markers, overlay markers)]; the robot is
    drawn ``robot_alpha`` opaque so that the overlay on the floor shows through its feet; the
    camera follows the robot marker of namespace ``follow`` along x (None: the middle of the
    robot's markers); each caption has the time and the judge's text."""
    if not frames:
        raise ValueError("no frames given")
    uris = sorted({m.mesh_resource for _, robot, _ in frames for m in robot
                   if m.type == _MESH_RESOURCE})
    model, meshes = _marker_world(uris)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam_cfg = camera or SideCamera(distance=2.6, elevation=-28.0, lookat_z=0.5)  # floor in sight
    cam = cam_cfg.camera()

    def frame(k: int, renderer: mujoco.Renderer) -> tuple[np.ndarray, list[str]]:
        t, robot, overlay = frames[k]
        lead = [m for m in robot if follow is None or m.ns == follow]
        x = float(np.mean([m.pose.position.x for m in lead])) if lead else 0.0
        cam.lookat[:] = [x, cam_cfg.lookat_y, cam_cfg.lookat_z]
        renderer.update_scene(data, camera=cam)
        texts = add_markers(renderer.scene, robot, robot_alpha, model, meshes)
        texts += add_markers(renderer.scene, overlay)
        return renderer.render(), [f"t = {round(t, 3):g} s", "  ".join(texts)]

    # the time, then the judge's text
    _write_strip(path, model, len(frames), width, height, 2 * CAPTION_HEIGHT - 8, 15, frame)
