"""The surroundings of a grasp target, for the cluster planner's ranking in tight spaces.

The support's height (:func:`support_height`), the surfaces of the objects around a target as
points (:func:`surface_points`, :func:`surroundings_points`), and the clearance of the hand's body
(:attr:`~bt_manip.services.hand_geometry.HandGeometry.body`, swept along the approach:
:func:`swept_body`) from those points (:func:`body_clearance`).

Frames: points and poses in the robot's ``robot_frame`` (z up) unless said otherwise; lengths in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bt_manip.geometry import FloatArray, Pose, quat_to_matrix
from bt_manip.msgs import CollisionObject
from bt_manip.services.hand_geometry import HandGeometry


def support_height(support: CollisionObject, base: Pose) -> float | None:
    """The top (robot_frame z, m) of a support surface's box or cylinder standing upright, else None.

    Args:
        support: The support's collision object (world frame).
        base: The robot base in the world.
    """
    if support.shape not in ("box", "cylinder"):
        return None
    T = base.inverse() @ support.pose
    R = quat_to_matrix(T.orientation)
    if abs(R[2, 2]) < 1.0 - 1e-6:
        return None
    half = support.dimensions[2] / 2 if support.shape == "box" else support.dimensions[1] / 2
    return float(T.position[2] + half)


def _grid(lo: float, hi: float, spacing: float) -> FloatArray:
    """Samples from ``lo`` to ``hi`` (both ends included), at most ``spacing`` apart."""
    return np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / spacing)) + 1))


def surface_points(obj: CollisionObject, to_robot: Pose, spacing: float = 0.006) -> FloatArray:
    """Points (K, 3) on the surface of a collision object, in robot_frame, at most ``spacing`` apart:
    a box's faces, a cylinder's side and caps, a sphere; none (0, 3) for other shapes (a mesh).

    Args:
        obj: The object (its pose in the world).
        to_robot: The world -> robot_frame transform (the inverse of the robot's base pose).
    """
    d = obj.dimensions
    if obj.shape == "box":
        h = np.asarray(d[:3], dtype=float) / 2
        faces = []
        for axis in range(3):
            u, v = [k for k in range(3) if k != axis]
            gu, gv = np.meshgrid(_grid(-h[u], h[u], spacing), _grid(-h[v], h[v], spacing), indexing="ij")
            for sign in (-1.0, 1.0):
                f = np.zeros((gu.size, 3))
                f[:, axis], f[:, u], f[:, v] = sign * h[axis], gu.ravel(), gv.ravel()
                faces.append(f)
        local = np.concatenate(faces)
    elif obj.shape == "cylinder":
        r, half = float(d[0]), float(d[1]) / 2
        t = np.linspace(0.0, 2 * math.pi, max(8, int(math.ceil(2 * math.pi * r / spacing))), endpoint=False)
        z = _grid(-half, half, spacing)
        side = np.stack([np.repeat(r * np.cos(t)[None], len(z), 0).ravel(), np.repeat(r * np.sin(t)[None], len(z), 0).ravel(),
                         np.repeat(z[:, None], len(t), 1).ravel()], axis=1)
        rings = [np.stack([rr * np.cos(t), rr * np.sin(t), np.full(len(t), zz)], axis=1)
                 for rr in _grid(0.0, r, spacing) for zz in (-half, half)]
        local = np.concatenate([side, *rings])
    elif obj.shape == "sphere":
        r = float(d[0])
        n = max(12, int(4 * math.pi * r * r / (spacing * spacing)))
        k = np.arange(n) + 0.5
        phi, theta = np.arccos(1 - 2 * k / n), math.pi * (1 + 5 ** 0.5) * k
        local = r * np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)
    else:
        return np.zeros((0, 3))
    m = (to_robot @ obj.pose).matrix()
    return np.asarray(local @ m[:3, :3].T + m[:3, 3])


def surroundings_points(objects: list[CollisionObject], base: Pose, centre: FloatArray, radius: float = 0.15,
                        spacing: float = 0.01) -> FloatArray:
    """The surfaces (robot_frame points, (M, 3)) of ``objects`` within ``radius`` (horizontally) of
    ``centre``: what the hand and the wrist must clear around a target (its neighbours, walls), for
    :meth:`ClusterGraspPlanner.plan`'s ``surroundings``.

    Args:
        objects: Collision objects (world frame): the target, the support and held objects left out
            by the caller.
        base: The robot base in the world.
        centre: (2,) or (3,) the target's centre in robot_frame.
    """
    to_robot = base.inverse()
    c = np.asarray(centre, dtype=float)[:2]
    out = [np.zeros((0, 3))]
    for obj in objects:
        pts = surface_points(obj, to_robot, spacing)
        if len(pts):
            r = np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1])
            # the faces towards the target: a part that reaches a far face crosses a near one
            out.append(pts[(r <= radius) & (r <= float(r.min()) + 0.03)])
    return np.concatenate(out)


@dataclass(frozen=True)
class BodyPart:
    """A link of the hand's :attr:`~HandGeometry.body` swept along the approach: its convex hull's
    facet planes (F, 4) (``n . x + d <= 0`` inside) and bounding box, in (other, closing, approach)
    coordinates."""

    planes: FloatArray
    lo: FloatArray
    hi: FloatArray

    @property
    def boxlike(self) -> bool:
        """Whether the part is its bounding box (no facet planes beyond the box's)."""
        return len(self.planes) == 0


def swept_body(hand: HandGeometry, approach_distance: float) -> list[BodyPart]:
    """The hand's body parts swept from ``approach_distance`` back along the approach to the grasp
    (the hull of each link's vertices at both ends of the approach)."""
    from scipy.spatial import ConvexHull

    parts = []
    for v in hand.body:
        both = np.vstack([v, v - [0.0, 0.0, approach_distance]])
        lo, hi = both.min(axis=0), both.max(axis=0)
        try:
            hull = ConvexHull(both)
        except Exception:  # noqa: BLE001 - degenerate (flat) geometry: its bounding box
            parts.append(BodyPart(np.zeros((0, 4), dtype=np.float32), lo, hi))
            continue
        if hull.volume >= 0.75 * float(np.prod(hi - lo)):  # about a box (the palm, a finger): the box is enough
            parts.append(BodyPart(np.zeros((0, 4), dtype=np.float32), lo, hi))
            continue
        # a triangulated hull repeats the plane of each flat face: one row per plane
        planes = np.unique(np.round(np.asarray(hull.equations, dtype=float), 4), axis=0)
        parts.append(BodyPart(planes.astype(np.float32), lo, hi))
    return parts


def body_clearance(parts: list[BodyPart], frames: FloatArray, origins: FloatArray, points: FloatArray,
                   near: float = 0.004) -> FloatArray:
    """Clearance (m, per candidate) of the hand's body (:func:`swept_body`) from ``points``
    (robot_frame): the smallest, over the points and the parts, of a point's largest distance
    outside the part's facet planes (a lower bound of its distance to the hull; negative inside).
    Points more than ``near`` outside a part's bounding box count with that distance.
    ``frames`` (M, 3, 3): columns (other, closing, approach); ``origins`` (M, 3). ``inf`` without
    points or parts."""
    m = len(frames)
    out = np.full(m, np.inf)
    if m == 0 or len(points) == 0 or not parts:
        return out
    pts = np.asarray(points, dtype=np.float32)
    for start in range(0, m, 64):  # (chunk, P, 3) at a time
        f = np.asarray(frames[start:start + 64], dtype=np.float32)
        o = np.asarray(origins[start:start + 64], dtype=np.float32)
        local = np.einsum("pk,mkj->mpj", pts, f) - np.einsum("mk,mkj->mj", o, f)[:, None, :]
        best = np.full(len(f), np.inf)
        for part in parts:
            excess = np.maximum(part.lo - local, local - part.hi).max(axis=2)   # (chunk, P)
            if part.boxlike:
                best = np.minimum(best, excess.min(axis=1))
                continue
            close = excess < near
            best = np.minimum(best, np.where(close, np.inf, excess).min(axis=1))
            ci, pi = np.nonzero(close)
            if len(ci):
                hull = np.full(close.shape, np.inf, dtype=np.float32)
                hull[ci, pi] = (local[ci, pi] @ part.planes[:, :3].T + part.planes[:, 3]).max(axis=1)
                best = np.minimum(best, hull.min(axis=1))
        out[start:start + 64] = best
    return out

