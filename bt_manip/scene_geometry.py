"""Geometry of collision objects in the robot's frame: the top of a support
(:func:`support_height`) and the surfaces of objects as points (:func:`surface_points`,
:func:`surroundings_points`: what stands around a grasp target, for the cluster planner's ranking in
tight spaces).

Pure geometry over the messages (numpy only), so behaviours may use it. Frames: points and poses in
the robot's ``robot_frame`` (z up) unless said otherwise; lengths in metres.
"""

from __future__ import annotations

import math

import numpy as np

from bt_manip.geometry import FloatArray, Pose, quat_to_matrix
from bt_manip.msgs import CollisionObject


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
