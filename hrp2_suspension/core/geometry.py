"""Planar geometry of support polygons (soles seen from above)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np


def sole_corners(
    center: np.ndarray, yaw: float, half_length: float, half_width: float, inset: float = 0.0
) -> np.ndarray:
    """The four corners (4, 2) of a sole rectangle, counter-clockwise, optionally inset."""
    return np.array(_corner_list(center, yaw, half_length - inset, half_width - inset))


def support_polygon(soles: Mapping[str, np.ndarray], yaw: Mapping[str, float],
                    sides: Sequence[str], half_length: float, half_width: float,
                    inset: float = 0.0) -> np.ndarray:
    """The convex hull (k, 2), counter-clockwise, of the sole rectangles of ``sides`` (centres
    ``soles``, yaw rad), each inset by ``inset`` m: the support polygon of those feet."""
    corners = []
    for s in sides:
        corners += _corner_list(soles[s], yaw[s], half_length - inset, half_width - inset)
    return np.array(corners if len(sides) == 1 else _hull(corners))


def _corner_list(center: np.ndarray, yaw: float, hl: float, hw: float
                 ) -> list[tuple[float, float]]:
    """The corners of :func:`sole_corners` as a list of (x, y), on plain floats (a matrix
    product of numpy arrays costs more than the arithmetic)."""
    cx, cy = float(center[0]), float(center[1])
    c, s = float(np.cos(yaw)), float(np.sin(yaw))
    return [(cx + (lx * c + ly * -s), cy + (lx * s + ly * c))
            for lx, ly in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of 2-D points (Andrew's monotone chain)."""
    return np.array(_hull(np.asarray(points, dtype=float).tolist()))


def _hull(points: Iterable[Sequence[float]]) -> list[tuple[float, float]]:
    """:func:`convex_hull` of a list of (x, y) as a list."""
    pts = sorted({(x, y) for x, y in points})
    if len(pts) <= 2:
        return pts

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def signed_distance(point: np.ndarray, polygon: np.ndarray) -> float:
    """Distance of ``point`` from the boundary of a convex CCW polygon: > 0 inside, < 0 outside.

    Plain floats: polygons here have 4-8 vertices, where numpy's per-call overhead dominates.
    """
    px, py = float(point[0]), float(point[1])
    verts = polygon.tolist()
    n = len(verts)
    inside = True
    best = math.inf
    for i in range(n):
        ax, ay = verts[i]
        bx, by = verts[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        rx, ry = px - ax, py - ay
        if ex * ry - ey * rx < 0.0:  # right of a CCW edge: outside
            inside = False
        t = min(max((rx * ex + ry * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        best = min(best, math.hypot(rx - t * ex, ry - t * ey))
    return best if inside else -best


def inside_rectangle(
    point: np.ndarray, center: np.ndarray, yaw: float, half_length: float, half_width: float
) -> bool:
    """Whether ``point`` lies in a yawed rectangle (a sole seen from above)."""
    dx, dy = float(point[0]) - float(center[0]), float(point[1]) - float(center[1])
    c, s = math.cos(yaw), math.sin(yaw)
    return abs(c * dx + s * dy) <= half_length and abs(-s * dx + c * dy) <= half_width


def clip_to_polygon(point: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """``point`` if inside the convex CCW polygon, else the closest point on its boundary."""
    p = np.asarray(point, dtype=float)[:2]
    if signed_distance(p, polygon) >= 0.0:
        return p.copy()
    best, best_d = p, np.inf
    n = len(polygon)
    for i in range(n):
        a, b = polygon[i], polygon[(i + 1) % n]
        edge = b - a
        t = min(max(float(np.dot(p - a, edge)) / float(np.dot(edge, edge)), 0.0), 1.0)
        q = a + t * edge
        d = float(np.hypot(*(p - q)))
        if d < best_d:
            best, best_d = q, d
    return np.asarray(best, dtype=float)
