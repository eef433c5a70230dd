"""Geometry of collision shapes: OBJ vertices, convex hulls, bounding and slab boxes, inner spheres.

The planning scene bounds every robot link by these (:func:`collision_points` of a
:class:`~bt_manip.urdf.Link`, then :func:`slab_boxes` and :func:`inner_spheres`); the grasp
planner reads its hand model's vertices with :func:`obj_vertices`. Points are (V, 3) arrays in the
frame they are given in; an ``.obj`` mesh stands for its convex hull (pybullet's default for a mesh
collision shape).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.geometry import FloatArray
from bt_manip.urdf import Link

#: Target slab length (m) when cutting a link's hull into boxes, and the most slabs per link.
SLAB_LENGTH = 0.06
MAX_SLABS = 4
#: Inner spheres smaller than this (m) are dropped.
MIN_SPHERE = 0.005


def obj_vertices(path: Path) -> FloatArray:
    """Vertices (V, 3) of a Wavefront .obj file."""
    pts = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("v "):
                parts = line.split()
                pts.append((float(parts[1]), float(parts[2]), float(parts[3])))
    if not pts:
        raise ServiceError(f"mesh '{path}' has no vertices")
    return np.array(pts)


def obj_groups(path: Path) -> int:
    """The number of ``o``/``g`` groups of a Wavefront .obj file."""
    with open(path, encoding="utf-8", errors="replace") as fh:
        return sum(1 for line in fh if line.startswith(("o ", "g ")))


def hull_vertices(points: FloatArray | None) -> FloatArray:
    """The vertices (K, 3) of the convex hull of ``points`` (all of them when the hull is degenerate;
    none without points)."""
    if points is None or len(points) < 4:
        return np.zeros((0, 3)) if points is None else np.asarray(points, dtype=float).reshape(-1, 3)
    from scipy.spatial import ConvexHull, QhullError

    try:
        return np.asarray(points, dtype=float)[ConvexHull(points).vertices]
    except (QhullError, ValueError):
        return np.asarray(points, dtype=float)


def box_of_points(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Centre (3,) and half extents (3,) of the axis-aligned box of points (V, 3)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return (lo + hi) / 2, (hi - lo) / 2


def corners(center: FloatArray, half: FloatArray) -> FloatArray:
    """The 8 corners (8, 3) of an axis-aligned box."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return center + signs * half


@dataclass
class Box:
    """An oriented bounding box in some frame: ``x = R @ u * half + center`` for u in [-1, 1]^3."""

    center: FloatArray  # (3,)
    rot: FloatArray  # (3, 3)
    half: FloatArray  # (3,)


def slab_boxes(points: FloatArray, slab: float = SLAB_LENGTH, max_slabs: int = MAX_SLABS) -> list[Box]:
    """Tight boxes (in the points' frame) covering the convex hull of ``points`` (V, 3).

    The hull is cut into slabs across its longest extent; each slab's box is the exact bounding
    box of hull-and-slab (the hull's vertices inside the slab plus the points where the hull's
    edges cross the slab's planes). Their union contains the hull, and is much tighter than one
    box for long links.
    """
    c, h = box_of_points(points)
    axis = int(np.argmax(h))
    k = int(min(max_slabs, max(1, math.ceil(2 * h[axis] / slab))))
    if k == 1:
        return [Box(c, np.eye(3), h)]
    try:
        from scipy.spatial import ConvexHull

        hull = ConvexHull(points)
    except Exception:  # degenerate (flat) geometry: one box
        return [Box(c, np.eye(3), h)]
    verts = points[hull.vertices]
    edges = set()
    for tri in hull.simplices:
        for i in range(3):
            a, b = int(tri[i]), int(tri[(i + 1) % 3])
            edges.add((min(a, b), max(a, b)))
    ea = points[[e[0] for e in edges]]
    eb = points[[e[1] for e in edges]]
    lo = c[axis] - h[axis]
    cuts = lo + 2 * h[axis] * np.arange(k + 1) / k
    cross = []
    for x in cuts[1:-1]:
        da, db = ea[:, axis] - x, eb[:, axis] - x
        m = (da * db) < 0
        t = (da[m] / (da[m] - db[m]))[:, None]
        pts = ea[m] + t * (eb[m] - ea[m])
        pts[:, axis] = x
        cross.append(pts)
    boxes = []
    for i in range(k):
        a0, a1 = cuts[i], cuts[i + 1]
        inside = verts[(verts[:, axis] >= a0) & (verts[:, axis] <= a1)]
        sel = [inside] + [cross[j - 1] for j in (i, i + 1) if 1 <= j <= k - 1]
        pts = np.concatenate(sel)
        if len(pts) == 0:
            continue
        bc, bh = box_of_points(pts)
        boxes.append(Box(bc, np.eye(3), bh))
    return boxes


def collision_points(link: Link) -> FloatArray | None:
    """Points (V, 3) in the link frame whose box bounds the link's collision geometry; None when a
    mesh is not a readable ``.obj`` (unknown bounds)."""
    out = []
    for shape in link.collisions:
        o = shape.origin
        if shape.kind == "box":
            pts = corners(np.zeros(3), np.array(shape.size) / 2)
        elif shape.kind == "cylinder":
            r, h = shape.radius, shape.length
            pts = corners(np.zeros(3), np.array([r, r, h / 2]))
        elif shape.kind == "sphere":
            r = shape.radius
            pts = corners(np.zeros(3), np.array([r, r, r]))
        elif shape.kind == "mesh":
            f = shape.mesh
            if f is None or f.suffix.lower() != ".obj":
                return None
            pts = obj_vertices(f) * np.array(shape.scale)
        else:
            continue
        out.append(pts @ o[:3, :3].T + o[:3, 3])
    if not out:
        return np.zeros((0, 3))
    return np.concatenate(out)


def inner_spheres(link: Link, boxes: list[Box]) -> list[tuple[FloatArray, float]]:
    """Spheres (centre in the link frame, radius) lying inside the link's collision geometry.

    Only for a link with one collision element: a primitive, or a single-group ``.obj`` mesh
    (which pybullet turns into its convex hull). One sphere per slab box: centred at the box
    centre, as large as the hull's faces allow; spheres under :data:`MIN_SPHERE` are dropped.
    Used to prove a collision without asking pybullet.
    """
    if len(link.collisions) != 1:
        return []
    shape = link.collisions[0]
    o = shape.origin
    out: list[tuple[FloatArray, float]] = []
    if shape.kind == "mesh":
        f = shape.mesh
        if f is None or f.suffix.lower() != ".obj":
            return []
        if obj_groups(f) > 1:
            return []  # several groups: pybullet may build a compound, not one hull
        pts = (obj_vertices(f) * np.array(shape.scale)) @ o[:3, :3].T + o[:3, 3]
        try:
            from scipy.spatial import ConvexHull

            eq = ConvexHull(pts).equations  # n . x + d <= 0 inside, |n| = 1
        except Exception:
            return []
        for bx in boxes:
            r = float(np.min(-(eq[:, :3] @ bx.center + eq[:, 3])))
            if r > MIN_SPHERE:
                out.append((bx.center.copy(), r))
    elif shape.kind in ("box", "cylinder", "sphere"):
        if shape.kind == "box":
            r = min(shape.size) / 2
        elif shape.kind == "cylinder":
            r = min(shape.radius, shape.length / 2)
        else:
            r = shape.radius
        if r > MIN_SPHERE:
            out.append((o[:3, 3].copy(), r))
    return out
