"""The clearance of the hand from a grasp target's surroundings, for the cluster planner's ranking
in tight spaces.

The hand's body (:attr:`~bt_manip.services.hand_geometry.HandGeometry.body`, swept along the
approach: :func:`swept_body`) and its clearance (:func:`body_clearance`) from the points on the
objects around a target (:func:`bt_manip.scene_geometry.surroundings_points`).

Frames: points and poses in the robot's ``robot_frame`` (z up) unless said otherwise; lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bt_manip.geometry import FloatArray
from bt_manip.services.hand_geometry import HandGeometry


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

