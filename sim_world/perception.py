"""Simulated perception: segmented point clusters, recognised models, collision objects.

What perception reports (the robot's belief, built only from the camera, except as noted):

- a :class:`~bt_manip.msgs.GraspableObject` per movable object the camera sees (at least
  ``min_points`` pixels): ``reference_frame_id`` = the hand description's ``robot_frame``, the
  cluster's points in that frame, ``collision_name`` = the object's name. Each cluster goes to the
  recogniser (:class:`~bt_manip.services.recognition.ModelFitRecogniser`: the known models fitted
  to the points, with the camera's depth image for what hides them); an accepted fit makes the
  object "recognised": it carries ``potential_models`` with the model id, the fitted pose (plus
  optional noise) and the score as ``confidence``. Nothing here reads an object's true pose or
  whether the scene marks it known;
- collision objects (poses in the world frame): an unknown object's box fitted to its cluster
  (z up, yaw of the minimum-area rectangle around the horizontal spread, from the table top to the
  cluster's top, padded: like a tabletop segmenter, perception assumes that what it sees over the
  table stands on it, up to :data:`RESTING_GAP` above; higher clusters get a box from their own
  lowest point; the recogniser fits models standing on the table under the same assumption; a
  round footprint gets an upright cylinder instead, see :func:`fit_collision_object`), a
  recognised object's model shape at its fitted pose, the table (``is_support``),
  and the scene's static obstacles exactly as the scene file gives them: perception "knows" the
  static environment (a map), it does not see it.

Objects hidden from the camera are not reported (a warning is logged).
"""

from __future__ import annotations

import logging
import math
import time
import zlib

import numpy as np

from bt_manip.geometry import FloatArray, Pose, quat_from_axis_angle
from bt_manip.msgs import CollisionObject, GraspableObject, ObjectModelPose, PointCluster
from bt_manip.services.base import PerceptionResult
from bt_manip.services.object_model import ModelRecord
from bt_manip.services.recognition import CameraView, ModelFitRecogniser, Recognition, mesh_file
from sim_world.camera import Frame, SimCamera
from sim_world.scene import ObjectSpec, Scene
from sim_world.world import SimWorld

log = logging.getLogger(__name__)

SUPPORT_NAME = "table"
#: Clusters over the table whose lowest point is at most this high (m) above its top are taken to
#: stand on it (the tabletop segmentation's assumption): their boxes reach down to the top.
RESTING_GAP = 0.25


# --------------------------------------------------------------------------- known models
def model_key(spec: ObjectSpec) -> str:
    """A canonical description of an object's shape (same shape, same key)."""
    if spec.shape == "box":
        return "box " + " ".join(f"{d:.4f}" for d in spec.dimensions)
    if spec.shape == "cylinder":
        return f"cylinder r={spec.dimensions[0]:.4f} h={spec.dimensions[1]:.4f}"
    if spec.shape == "sphere":
        return f"sphere r={spec.dimensions[0]:.4f}"
    name = spec.urdf.name if spec.urdf is not None else "?"
    return f"mesh {name} scale={spec.scale:.4f} roll={spec.roll:.4f} pitch={spec.pitch:.4f}"


def model_id_of(key: str) -> int:
    """The stable model id of a shape description (CRC-32 based, in [1, 10^6))."""
    return 1 + zlib.crc32(key.encode("utf-8")) % 999_999


class ModelRegistry:
    """The known shapes of a scene, by stable model id (until a grasp database exists)."""

    def __init__(self, models: dict[int, ModelRecord] | None = None) -> None:
        self.models: dict[int, ModelRecord] = dict(models or {})

    @staticmethod
    def from_scene(scene: Scene) -> ModelRegistry:
        """A registry of every ``known: true`` object's shape."""
        reg = ModelRegistry()
        for spec in scene.objects:
            if spec.known:
                reg.add(spec)
        return reg

    def add(self, spec: ObjectSpec) -> ModelRecord:
        """Register ``spec``'s shape; returns its model."""
        key = model_key(spec)
        mid = model_id_of(key)
        if spec.shape == "urdf":
            m = ModelRecord(mid, key, spec.name, "mesh", (), str(spec.urdf), spec.scale, resting=(spec.roll, spec.pitch))
        else:
            m = ModelRecord(mid, key, spec.name, spec.shape, tuple(spec.dimensions))
        self.models[mid] = m
        return m

    def model(self, model_id: int) -> ModelRecord:
        """The model of an id (KeyError when unknown)."""
        return self.models[model_id]

    def shapes(self) -> list[ModelRecord]:
        """The models, by id (as the recogniser takes them)."""
        return [m for _, m in sorted(self.models.items())]


# --------------------------------------------------------------------------- box fitting
def convex_hull_2d(points: FloatArray) -> FloatArray:
    """Convex hull (K, 2) of 2-D points (N, 2), counter-clockwise (Andrew's monotone chain)."""
    pts = np.unique(np.asarray(points, dtype=float), axis=0)
    if len(pts) < 3:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    seq = [(float(x), float(y)) for x, y in pts]
    lower, upper = half(seq), half(seq[::-1])
    return np.array(lower[:-1] + upper[:-1])


def fit_box(points: FloatArray, floor_z: float | None, padding: float = 0.005) -> tuple[Pose, tuple[float, float, float]]:
    """A z-up box containing ``points`` (N, 3) (world frame, m).

    The yaw is that of the minimum-area rectangle around the points' horizontal spread (one side
    along an edge of their convex hull), which is the principal-axes yaw for elongated clusters and
    stays tight for square ones, where principal axes are ill-defined. The box reaches from
    ``floor_z`` (the support's top) to the cluster's top, padded by ``padding`` on every side but a
    given floor; with ``floor_z`` ``None`` it reaches down to the cluster's lowest point, padded.

    Returns:
        (pose of the box centre, full extents (x, y, z)); x is the longer horizontal side.
    """
    pts = np.asarray(points, dtype=float)
    xy = pts[:, :2]
    hull = convex_hull_2d(xy)
    best: tuple[float, float] | None = None
    if len(hull) >= 3:
        edges = np.roll(hull, -1, axis=0) - hull
        for e in edges:
            ang = math.atan2(e[1], e[0])
            c, s = math.cos(ang), math.sin(ang)
            local = hull @ np.array([[c, -s], [s, c]])
            area = float(np.ptp(local[:, 0]) * np.ptp(local[:, 1]))
            if best is None or area < best[0] - 1e-12:
                best = (area, ang)
    yaw = best[1] if best is not None else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    local = xy @ np.array([[c, -s], [s, c]])
    if np.ptp(local[:, 1]) > np.ptp(local[:, 0]):  # make x the longer side
        yaw += math.pi / 2
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    if yaw > math.pi / 2:
        yaw -= math.pi
    elif yaw <= -math.pi / 2:
        yaw += math.pi
    c, s = math.cos(yaw), math.sin(yaw)
    axes = np.array([[c, s], [-s, c]])  # rows: the box's x and y axes in the world
    local = xy @ axes.T
    lo, hi = local.min(axis=0) - padding, local.max(axis=0) + padding
    center_xy = ((lo + hi) / 2) @ axes
    bottom = float(pts[:, 2].min()) - padding if floor_z is None else floor_z
    top = float(pts[:, 2].max()) + padding
    dims = (float(hi[0] - lo[0]), float(hi[1] - lo[1]), float(max(top - bottom, 1e-3)))
    pose = Pose.of([center_xy[0], center_xy[1], (top + bottom) / 2], quat_from_axis_angle([0, 0, 1], yaw))
    return pose, dims


#: A cluster gets a cylinder instead of its box when the cylinder's footprint is smaller than this
#: share of the box's (a round footprint: pi / 4 of its square box; a square's enclosing circle is
#: pi / 2 of it).
ROUND_AREA_RATIO = 0.9


def fit_circle(xy: FloatArray) -> tuple[FloatArray, float] | None:
    """The circle (centre (2,), radius) through the convex hull of points (N, 2) in the least-squares
    sense (the algebraic fit of the hull's vertices), or None for fewer than 3 hull vertices."""
    hull = convex_hull_2d(xy)
    if len(hull) < 3:
        return None
    a = np.c_[2 * hull, np.ones(len(hull))]
    sol, *_ = np.linalg.lstsq(a, (hull ** 2).sum(axis=1), rcond=None)
    centre = sol[:2]
    return centre, float(math.sqrt(max(float(sol[2] + centre @ centre), 0.0)))


def fit_collision_object(name: str, points: FloatArray, floor_z: float | None,
                         padding: float = 0.005) -> CollisionObject:
    """The collision object of an unknown object's cluster (world frame): its box (:func:`fit_box`),
    or, for a round footprint, an upright cylinder about the circle fitted to the cluster's
    horizontal spread (:func:`fit_circle`) that contains every point, padded alike, with the box's
    pose (its yaw, the object's frame) moved to the circle's centre. The cylinder when its
    footprint is under :data:`ROUND_AREA_RATIO` of the box's: a box's corners about a round
    object reach into the gap to a close neighbour (the fingers' way in, the lifted object's way
    out)."""
    pts = np.asarray(points, dtype=float)
    box_pose, dims = fit_box(pts, floor_z, padding)
    circle = fit_circle(pts[:, :2])
    if circle is None:
        return CollisionObject(name, "box", dims, box_pose)
    centre, _ = circle
    radius = float(np.linalg.norm(pts[:, :2] - centre, axis=1).max()) + padding
    if math.pi * radius ** 2 >= ROUND_AREA_RATIO * dims[0] * dims[1]:
        return CollisionObject(name, "box", dims, box_pose)
    z = box_pose.position[2]
    return CollisionObject(name, "cylinder", (radius, dims[2]), Pose.of([centre[0], centre[1], z], box_pose.orientation))


# --------------------------------------------------------------------------- the service
def spec_collision_object(spec: ObjectSpec, pose: Pose, name: str | None = None) -> CollisionObject:
    """The collision object of a scene object's own shape at ``pose`` (world frame)."""
    if spec.shape == "urdf":
        return CollisionObject(name or spec.name, "mesh", (), pose, str(spec.urdf), spec.scale)
    return CollisionObject(name or spec.name, spec.shape, tuple(spec.dimensions), pose)


def model_collision_object(model: ModelRecord, name: str, pose: Pose) -> CollisionObject:
    """The collision object of a recognised model at its fitted pose (world frame)."""
    if model.shape == "mesh":
        return CollisionObject(name, "mesh", (), pose, str(mesh_file(model.mesh)), model.scale)
    return CollisionObject(name, model.shape, tuple(model.dimensions), pose)


def camera_view(camera: SimCamera, frame: Frame) -> CameraView:
    """The recogniser's view of a frame (world frame)."""
    view, proj = camera.matrices()
    return CameraView(np.asarray(camera.spec.eye, dtype=float), np.asarray(view, dtype=float).reshape(4, 4, order="F"),
                      np.asarray(proj, dtype=float).reshape(4, 4, order="F"), frame.depth)


class SimPerception:
    """The perception service of the simulated robot (see the module docstring).

    Args:
        world: The physics world (rendered by the camera, segmented by its mask; no pose is read).
        camera: The camera; default the scene's camera.
        rng: Generator for depth and pose noise (needed when any noise is set).
        position_noise: Std (m) of Gaussian noise added to a recognised object's fitted position (x, y).
        yaw_noise: Std (rad) of Gaussian noise added to a recognised object's fitted yaw.
        box_padding: Padding (m) of fitted boxes.
        min_points: Fewer pixels than this means "not seen".
        registry: Known models; default from the scene (the recogniser's models when none is given).
        recogniser: Fits known models to clusters; default one over ``registry``'s models.
    """

    def __init__(self, world: SimWorld, camera: SimCamera | None = None, rng: np.random.Generator | None = None,
                 position_noise: float = 0.0, yaw_noise: float = 0.0, box_padding: float = 0.005,
                 min_points: int = 10, registry: ModelRegistry | None = None,
                 recogniser: ModelFitRecogniser | None = None) -> None:
        self.world = world
        self.camera = camera or SimCamera(world)
        self.rng = rng
        self.position_noise = position_noise
        self.yaw_noise = yaw_noise
        self.box_padding = box_padding
        self.min_points = min_points
        self.registry = registry or ModelRegistry.from_scene(world.scene)
        self.recogniser = recogniser or ModelFitRecogniser(self.registry.shapes())
        self.last_frame: Frame | None = None
        self.last_timing: dict[str, float] = {}

    def _rng(self) -> np.random.Generator:
        if self.rng is None:
            raise ValueError("perception noise needs a generator (rng)")
        return self.rng

    def perceive(self) -> PerceptionResult:
        """Render the camera and report what it sees (see the module docstring)."""
        t0 = time.perf_counter()
        frame = self.camera.capture(self.rng if self.camera.spec.depth_noise > 0 else None, with_rgb=False)
        t1 = time.perf_counter()
        w = self.world
        robot_frame = w.robot.hand.robot_frame
        T_robot_world = w.frame_pose(robot_frame).inverse()
        table = w.scene.table
        objects: list[GraspableObject] = []
        collision: list[CollisionObject] = []
        recognitions: list[tuple[str, Recognition]] = []
        view = camera_view(self.camera, frame)
        recognition_s = 0.0
        for name in w.movable_names:
            pts = self.camera.cluster(frame, w.body(name))
            if len(pts) < self.min_points:
                log.warning("perception: '%s' not seen (%d pixels)", name, len(pts))
                continue
            pts_robot = T_robot_world.apply(pts)
            cluster = PointCluster(robot_frame, tuple((float(x), float(y), float(z)) for x, y, z in pts_robot))
            cx, cy = pts[:, 0].mean(), pts[:, 1].mean()
            over_table = abs(cx - table.center[0]) <= table.size[0] / 2 and abs(cy - table.center[1]) <= table.size[1] / 2
            # standing on the table (lowest point seen within RESTING_GAP of the top): down to the top
            low = float(pts[:, 2].min())
            floor = table.top_z if over_table and table.top_z - 0.01 < low < table.top_z + RESTING_GAP else None
            tr = time.perf_counter()
            rec = self.recogniser.recognise(pts, view, floor)
            recognition_s += time.perf_counter() - tr
            recognitions.append((name, rec))
            models: tuple[ObjectModelPose, ...] = ()
            if rec.accepted is not None:
                fit = rec.accepted
                pose = self._perturbed(fit.pose)
                models = (ObjectModelPose(fit.model_id, T_robot_world @ pose, confidence=fit.score),)
                collision.append(model_collision_object(self.recogniser.models[fit.model_id], name, pose))
                log.info("perception: '%s' recognised as model %d (score %.2f)", name, fit.model_id, fit.score)
            else:
                collision.append(fit_collision_object(name, pts, floor, self.box_padding))
                log.info("perception: '%s' not recognised: %s", name, rec.reason)
            objects.append(GraspableObject(reference_frame_id=robot_frame, potential_models=models, cluster=cluster,
                                           collision_name=name))
        collision.append(CollisionObject(SUPPORT_NAME, "box", table.dimensions, table.pose, is_support=True))
        for spec in w.scene.obstacles:
            collision.append(spec_collision_object(spec, spec.pose))
        t2 = time.perf_counter()
        self.last_frame = frame
        self.last_timing = {"render_s": t1 - t0, "segmentation_s": t2 - t1 - recognition_s,
                            "recognition_s": recognition_s, "total_s": t2 - t0}
        log.info("perception: %d objects, %d collision objects in %.3f s", len(objects), len(collision), t2 - t0)
        return PerceptionResult(tuple(objects), tuple(collision), SUPPORT_NAME, tuple(recognitions))

    def _perturbed(self, pose: Pose) -> Pose:
        """A recognised pose with the configured noise (none by default)."""
        if self.position_noise <= 0 and self.yaw_noise <= 0:
            return pose
        rng = self._rng()
        dp = np.zeros(3)
        if self.position_noise > 0:
            dp[:2] = rng.normal(0.0, self.position_noise, 2)
        dyaw = rng.normal(0.0, self.yaw_noise) if self.yaw_noise > 0 else 0.0
        rot = Pose.of([0, 0, 0], quat_from_axis_angle([0, 0, 1], dyaw))
        return Pose.of(pose.p + dp, (rot @ Pose.of([0, 0, 0], pose.q)).q)
