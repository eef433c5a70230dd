"""Where a held object may go: resolving written place locations and generating them in a region.

A place location is the object's pose in the robot frame. Written as ``xy`` (+ ``yaw``) it means
the object resting upright on the support surface there, turned to ``yaw`` (its absolute yaw
about z), at the height above the support it had before it was picked up.

The region generator proposes a grid of spots (``spacing`` apart) inside a rectangle on the support
(or the whole support top, minus a margin), keeps those where the object's footprint (its
bounding circle, plus ``clearance``) is free of every other object's footprint (the rectangle of
an upright box, else a bounding circle) in the planning scene, and
orders them by distance from the rectangle's centre, each spot with every yaw of the region in
the order given. Reachability is left to the feasibility test, which follows.

With the place section's ``yaw_order: least_turn`` the yaws at each spot are tried in the order of
how little they turn the object from its pose at the pickup (:func:`least_turn_order`): the hand
turns least on the way, and so does a held object that the hand's turn makes slip.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.geometry import FloatArray, Pose, matrix_to_quat, rot_z
from bt_manip.goals import PlaceGoalSpec
from bt_manip.msgs import CollisionObject
from bt_manip.services.base import PlanningScene


def top_z(obj: CollisionObject) -> float:
    """Height (m) of the top of a support surface (a box, cylinder or sphere; z-up)."""
    z = obj.pose.position[2]
    if obj.shape == "box":
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 0.5 * np.asarray(
            obj.dimensions[:3])
        return float(np.max(obj.pose.apply(corners)[:, 2]))
    if obj.shape == "cylinder":
        return z + obj.dimensions[1] / 2
    if obj.shape == "sphere":
        return z + obj.dimensions[0]
    raise ServiceError(f"support surface '{obj.name}' is a {obj.shape}; a box, cylinder or sphere is needed "
                       "to know its top")


def footprint_radius(obj: CollisionObject) -> float:
    """Radius (m) of a circle about the object's origin containing its footprint on the support."""
    d = obj.dimensions
    if obj.shape == "box":
        return 0.5 * math.hypot(d[0], d[1])
    if obj.shape in ("cylinder", "sphere"):
        return float(d[0])
    return 0.05 * max(obj.scale, 1e-3) if not d else float(max(d))


def yaw_of(pose: Pose) -> float:
    """The yaw (rad) of a pose's x axis projected on the horizontal plane."""
    r = pose.rotation
    return math.atan2(r[1, 0], r[0, 0])


def resting_location(xy: Sequence[float], yaw: float, start_pose: Pose, start_support_top: float,
                     support_top: float, lift: float = 0.0) -> Pose:
    """The object pose at ``xy`` turned to absolute ``yaw``, resting like it rested at ``start_pose``.

    Args:
        xy: Where (robot frame, m).
        yaw: Its absolute yaw (rad).
        start_pose: The object's pose when it rested before pickup.
        start_support_top: Top of the support it rested on then (m).
        support_top: Top of the support where it goes (m).
        lift: Extra height (m) above resting (a small release height).
    """
    turn = rot_z(yaw - yaw_of(start_pose))
    rot = turn @ start_pose.rotation
    z = support_top + (start_pose.position[2] - start_support_top) + lift
    return Pose.of([xy[0], xy[1], z], matrix_to_quat(rot))


def obstacles_xy(objects: Sequence[CollisionObject], poses: Sequence[Pose]) -> list[tuple[float, float, float]]:
    """(x, y, radius) circles bounding the footprints of objects."""
    return [(p.position[0], p.position[1], footprint_radius(o)) for o, p in zip(objects, poses, strict=True)]


@dataclass(frozen=True)
class Footprint:
    """An object's footprint on the support: a rectangle (an upright box, turned by ``yaw``) or a
    circle (``half`` = (radius, radius), ``rectangle`` False). Robot frame, m, rad."""

    x: float
    y: float
    half: tuple[float, float]
    yaw: float = 0.0
    rectangle: bool = False

    def distance(self, pts: FloatArray) -> FloatArray:
        """Distance (m) from each (N, 2) point to the footprint (0 inside)."""
        d = np.asarray(pts, dtype=float) - (self.x, self.y)
        if not self.rectangle:
            return np.maximum(np.linalg.norm(d, axis=1) - self.half[0], 0.0)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.abs(np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1))
        return np.linalg.norm(np.maximum(local - np.asarray(self.half), 0.0), axis=1)


def footprint_of(obj: CollisionObject, pose: Pose) -> Footprint:
    """The footprint of an object at ``pose``: the rectangle of an upright box (a wall stays a thin
    rectangle, not the circle about its 60 cm length), else the circle of :func:`footprint_radius`
    (a tilted box: the circle about its corners projected on the support)."""
    x, y = float(pose.position[0]), float(pose.position[1])
    if obj.shape == "box":
        d = np.asarray(obj.dimensions[:3], dtype=float)
        r = pose.rotation
        if abs(r[2, 2]) > math.cos(math.radians(1.0)):  # upright: its z axis (nearly) vertical
            return Footprint(x, y, (float(d[0]) / 2, float(d[1]) / 2), yaw_of(pose), True)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 0.5 * d
        radius = float(np.max(np.linalg.norm((corners @ r.T)[:, :2], axis=1)))
        return Footprint(x, y, (radius, radius))
    radius = footprint_radius(obj)
    return Footprint(x, y, (radius, radius))


def region_locations(support: CollisionObject, held: CollisionObject, start_pose: Pose, start_support_top: float,
                     others: Sequence[Footprint | tuple[float, float, float]], *, lo: Sequence[float] | None = None,
                     hi: Sequence[float] | None = None, yaws: Sequence[float] = (0.0, math.pi / 2),
                     spacing: float = 0.04, clearance: float = 0.01, margin: float = 0.05,
                     max_locations: int = 40, lift: float = 0.0) -> list[Pose]:
    """Free spots for ``held`` in a rectangle of ``support`` (see the module docstring).

    Args:
        support: The support surface (a z-up box).
        held: The held object's collision object (its footprint).
        start_pose, start_support_top: How it rested before pickup (see :func:`resting_location`).
        others: The other objects' footprints (:class:`Footprint`, or (x, y, radius) circles).
        lo, hi: The rectangle's corners (x, y); the support's top (less ``margin``) when omitted.
        yaws: Yaws to try at each spot, in order.
        spacing: Grid step (m).
        clearance: Free space (m) kept around the footprint.
        margin: Distance (m) kept from the support's edges.
        max_locations: At most this many locations.
        lift: Release height (m) above resting.
    """
    if support.shape != "box":
        raise ServiceError(f"region on '{support.name}': only box supports have a rectangle top")
    cx, cy = support.pose.position[0], support.pose.position[1]
    hx, hy = support.dimensions[0] / 2 - margin, support.dimensions[1] / 2 - margin
    s_lo = (cx - hx, cy - hy) if lo is None else (max(lo[0], cx - hx), max(lo[1], cy - hy))
    s_hi = (cx + hx, cy + hy) if hi is None else (min(hi[0], cx + hx), min(hi[1], cy + hy))
    if not (s_lo[0] <= s_hi[0] and s_lo[1] <= s_hi[1]):
        return []
    xs = np.arange(s_lo[0], s_hi[0] + 1e-9, spacing)
    ys = np.arange(s_lo[1], s_hi[1] + 1e-9, spacing)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    r = footprint_radius(held) + clearance
    for other in others:
        fp = other if isinstance(other, Footprint) else Footprint(other[0], other[1], (other[2], other[2]))
        pts = pts[fp.distance(pts) >= r]
    centre = 0.5 * (np.asarray(s_lo) + np.asarray(s_hi))
    order = np.lexsort((pts[:, 1], pts[:, 0], np.round(np.linalg.norm(pts - centre, axis=1), 9)))
    top = top_z(support)
    out: list[Pose] = []
    for i in order:
        for yaw in yaws:
            out.append(resting_location(pts[i], float(yaw), start_pose, start_support_top, top, lift))
            if len(out) >= max_locations:
                return out
    return out


def turn_angle(a: Pose, b: Pose) -> float:
    """The angle (rad, in [0, pi]) of the rotation from ``a``'s orientation to ``b``'s."""
    cos = (float(np.trace(b.rotation @ a.rotation.T)) - 1.0) / 2.0
    return math.acos(min(1.0, max(-1.0, cos)))


def least_turn_order(locations: Sequence[Pose], start_pose: Pose, same_spot: float = 1e-3) -> list[Pose]:
    """The locations with, at each spot (locations within ``same_spot`` m of one another), the ones
    that turn the object least from ``start_pose`` (:func:`turn_angle`) first; the spots keep their
    order (the first location of each), and so do equal turns."""
    spots: list[FloatArray] = []
    keys = []
    for i, loc in enumerate(locations):
        p = np.asarray(loc.position, dtype=float)
        spot = next((k for k, q in enumerate(spots) if float(np.linalg.norm(p - q)) <= same_spot), None)
        if spot is None:
            spot = len(spots)
            spots.append(p)
        keys.append((spot, round(turn_angle(start_pose, loc), 9), i))
    return [locations[k[2]] for k in sorted(keys)]


def resolve_locations(scene: PlanningScene, spec: PlaceGoalSpec, held: str, start_support: str, support: str,
                      start_pose: Pose, lift: float = 0.0) -> list[Pose]:
    """Every place location of a place section, in order: the goal's poses, then the written
    locations (``xy`` + ``yaw`` resting on ``support``), then the region's generated spots; with
    ``spec.yaw_order`` ``least_turn``, each spot's yaws reordered by :func:`least_turn_order`.

    Args:
        scene: The planning scene (supports' shapes, the other objects' footprints).
        spec: The place section.
        held: Collision name of the held object.
        start_support: The support it rested on before pickup.
        support: The support it goes on.
        start_pose: Its pose when it rested before pickup.
        lift: Release height (m) above resting.

    Raises:
        ServiceError: an unknown support or object, a support without a top, or a location with
            neither a pose nor an xy.
    """
    start_top = top_z(scene.object(start_support))
    top = top_z(scene.object(support))
    locations = list(spec.goal.place_locations)
    for loc in spec.locations:
        if loc.pose is not None:
            locations.append(loc.pose)
        elif loc.xy is None:
            raise ServiceError("a place location gives neither a pose nor an xy")
        else:
            locations.append(resting_location(loc.xy, loc.yaw, start_pose, start_top, top, lift))
    region = spec.region
    if region is not None:
        surface = region.surface or support
        attached = set(scene.attached_objects())
        others = []
        for other in scene.object_names():
            if other in (held, surface, start_support) or other in attached:
                continue
            others.append(footprint_of(scene.object(other), scene.object_pose(other)))
        locations += region_locations(scene.object(surface), scene.object(held), start_pose, start_top, others,
                                      lo=region.min, hi=region.max, yaws=region.yaws, spacing=region.spacing,
                                      max_locations=region.max_locations, lift=lift)
    if spec.yaw_order == "least_turn":
        return least_turn_order(locations, start_pose)
    return locations
