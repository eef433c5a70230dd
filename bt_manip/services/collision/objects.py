"""The planning scene's collision objects: add, remove, move, attach and detach, and their tables.

Shapes are ``box``, ``cylinder``, ``sphere`` and ``mesh`` (a ``.urdf`` or ``.obj`` file; an ``.obj``
mesh is its convex hull). Every change bumps the scene version, which the pair tables and the
static objects' boxes and shapes are cached against.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

from bt_manip.errors import ServiceError, choices_text, suggest
from bt_manip.geometry import FloatArray, Pose
from bt_manip.meshes import Box, box_of_points, corners, obj_vertices
from bt_manip.msgs import CollisionObject
from bt_manip.services.base import ALL
from bt_manip.services.collision.self_pairs import SelfPairs
from bt_manip.services.collision.state import Frame, SceneObject
from bt_manip.urdf import resolve_asset

#: Object compositions whose frames are kept (see ``PybulletPlanningScene._frame_memo``).
FRAME_MEMO = 8


class SceneObjects(SelfPairs):
    """The object API of the scene, and the static objects' world boxes and primitive shapes."""

    def _init_objects(self) -> None:
        """An empty scene."""
        self._objects = {}
        self._attached = []
        self._version = 0
        self._frames = {}
        # The frames (and their pair tables) of the last few object compositions (which objects,
        # which of them attached): an attach and a detach (the place checks of every grasp plan)
        # come back to a composition whose tables were built already. Object poses are not part
        # of them (the static boxes and shapes are read per scene version; the attached objects'
        # boxes in the kernel tables are rebuilt when the attach pose differs).
        self._frame_memo = OrderedDict()
        self._serial = 0
        self._static_cache = None
        self._shape_cache = None
        self._aabb_cache = None
        self._qframe_cache = None
        self._last_q = self.robot.home.copy()
        self._last_fingers = self._fingers

    def _unknown(self, name: str, pool: Sequence[str], what: str = "object") -> ServiceError:
        return ServiceError(f"unknown {what} '{name}'{suggest(name, pool)}; known: "
                            f"{choices_text(pool) if pool else '(none)'}")

    def _get(self, name: str) -> SceneObject:
        try:
            return self._objects[name]
        except KeyError:
            raise self._unknown(name, list(self._objects)) from None

    def _changed(self) -> None:
        self._version += 1
        key = (tuple((n, o.serial) for n, o in self._objects.items()), tuple(self._attached))
        frames = self._frame_memo.pop(key, None)
        self._frames = {} if frames is None else frames
        self._frame_memo[key] = self._frames
        while len(self._frame_memo) > FRAME_MEMO:
            self._frame_memo.popitem(last=False)
        self._static_cache = None
        self._shape_cache = None
        self._aabb_cache = None

    def add_object(self, obj: CollisionObject) -> None:
        """Add (or replace) an object under its collision name (pose in the world frame).

        Shapes: ``box`` (full extents x, y, z), ``cylinder`` (radius, height; axis z), ``sphere``
        (radius,), ``mesh`` (``obj.mesh`` = a ``.urdf`` file or a ``.obj`` mesh, ``obj.scale``).

        Raises:
            ServiceError: bad shape or dimensions, a name that is a robot link or ``all``, or a
                mesh file that cannot be found or loaded.
        """
        pb, cid = self._pb, self.cid
        name = obj.name
        if not name:
            raise ServiceError("a collision object needs a non-empty name")
        if name == ALL or name in self._robot.by_name:
            raise ServiceError(f"collision name '{name}' is reserved (the special name '{ALL}' or a robot link)")
        shapes = ("box", "cylinder", "sphere", "mesh")
        if obj.shape not in shapes:
            raise ServiceError(f"object '{name}': unknown shape '{obj.shape}'{suggest(obj.shape, shapes)}; "
                               f"shapes: {choices_text(shapes)}")
        need = {"box": 3, "cylinder": 2, "sphere": 1}
        dims = tuple(float(d) for d in obj.dimensions)
        if obj.shape in need and (len(dims) != need[obj.shape] or any(not d > 0 for d in dims)):
            raise ServiceError(f"object '{name}': a {obj.shape} needs {need[obj.shape]} positive dimensions, "
                               f"got {list(dims)}")
        if name in self._objects:
            self.remove_object(name)
        T = obj.pose.matrix()
        inertial = np.eye(4)
        if obj.shape == "mesh":
            path = resolve_asset(obj.mesh) if obj.mesh else None
            if path is None:
                raise ServiceError(f"object '{name}': mesh file '{obj.mesh}' not found (absolute, relative to "
                                   "the working directory, or in pybullet_data)")
            if not obj.scale > 0:
                raise ServiceError(f"object '{name}': mesh scale must be positive, got {obj.scale}")
            try:
                if path.suffix.lower() == ".urdf":
                    body = pb.loadURDF(str(path), obj.pose.position, obj.pose.orientation, useFixedBase=True,
                                       globalScaling=obj.scale, physicsClientId=cid)
                    dyn = pb.getDynamicsInfo(body, -1, physicsClientId=cid)
                    inertial = Pose.of(dyn[3], dyn[4]).matrix()
                    box = self._box_from_aabbs(body, T)
                elif path.suffix.lower() == ".obj":
                    s = pb.createCollisionShape(pb.GEOM_MESH, fileName=str(path), meshScale=[obj.scale] * 3,
                                                physicsClientId=cid)
                    body = pb.createMultiBody(0.0, s, basePosition=obj.pose.position,
                                              baseOrientation=obj.pose.orientation, physicsClientId=cid)
                    c, h = box_of_points(obj_vertices(path) * obj.scale)
                    box = Box(c, np.eye(3), h)
                else:
                    raise ServiceError(f"object '{name}': mesh '{obj.mesh}' must be a .urdf or .obj file")
            except pb.error as exc:
                raise ServiceError(f"object '{name}': pybullet cannot load '{path}': {exc}") from None
        else:
            if obj.shape == "box":
                s = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[d / 2 for d in dims], physicsClientId=cid)
                half = np.array(dims) / 2
            elif obj.shape == "cylinder":
                s = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=dims[0], height=dims[1], physicsClientId=cid)
                half = np.array([dims[0], dims[0], dims[1] / 2])
            else:
                s = pb.createCollisionShape(pb.GEOM_SPHERE, radius=dims[0], physicsClientId=cid)
                half = np.array([dims[0]] * 3)
            body = pb.createMultiBody(0.0, s, basePosition=obj.pose.position, baseOrientation=obj.pose.orientation,
                                      physicsClientId=cid)
            box = Box(np.zeros(3), np.eye(3), half)
        self._serial += 1
        self._objects[name] = SceneObject(obj, body, box, inertial, T, serial=self._serial)
        self._changed()

    def _box_from_aabbs(self, body: int, T: FloatArray) -> Box:
        """A box in the object frame enclosing pybullet's AABBs of every link of ``body``."""
        pb, cid = self._pb, self.cid
        pts = []
        for li in range(-1, pb.getNumJoints(body, physicsClientId=cid)):
            lo, hi = pb.getAABB(body, li, physicsClientId=cid)
            lo, hi = np.array(lo), np.array(hi)
            pts.append(corners((lo + hi) / 2, (hi - lo) / 2))
        local = (np.concatenate(pts) - T[:3, 3]) @ T[:3, :3]
        c, h = box_of_points(local)
        return Box(c, np.eye(3), h)

    def remove_object(self, name: str) -> None:
        """Remove an object (attached or not); unknown names raise ServiceError listing the known ones."""
        o = self._get(name)
        self._pb.removeBody(o.body, physicsClientId=self.cid)
        del self._objects[name]
        if name in self._attached:
            self._attached.remove(name)
        self._changed()

    def move_object(self, name: str, pose: Pose) -> None:
        """Move an object (not attached) to a new world pose."""
        o = self._get(name)
        if o.rel is not None:
            raise ServiceError(f"object '{name}' is attached to '{self.robot.hand.attach_link}'; detach it first")
        o.pose = pose.matrix()
        self._set_base(o.body, o.inertial, o.pose)
        self._static_cache = None
        self._shape_cache = None
        self._aabb_cache = None

    def object_names(self) -> list[str]:
        """Collision names of every object, attached ones included (insertion order)."""
        return list(self._objects)

    def object_pose(self, name: str) -> Pose:
        """World pose of an object; an attached object's follows the last queried configuration."""
        o = self._get(name)
        if o.rel is not None:
            return Pose.from_matrix(self._attach_matrix(self._last_q) @ o.rel)
        return Pose.from_matrix(o.pose)

    def object(self, name: str) -> CollisionObject:
        """The collision object as added (its ``pose`` is the pose when added)."""
        return self._get(name).msg

    def attach(self, name: str, q: FloatArray) -> None:
        """Attach an object rigidly to ``attach_link``, keeping its pose relative to the hand at ``q``."""
        o = self._get(name)
        if o.rel is not None:
            raise ServiceError(f"object '{name}' is already attached")
        q = self._check_q(q).reshape(-1)
        o.rel = np.linalg.inv(self._attach_matrix(q)) @ o.pose
        self._attached.append(name)
        self._last_q = q.copy()
        self._changed()

    def detach(self, name: str, q: FloatArray) -> Pose:
        """Detach at the hand pose of ``q``: the object stays in the scene there; returns that pose."""
        o = self._get(name)
        if o.rel is None:
            raise self._unknown(name, self._attached, "attached object")
        q = self._check_q(q).reshape(-1)
        o.pose = self._attach_matrix(q) @ o.rel
        o.rel = None
        self._attached.remove(name)
        self._set_base(o.body, o.inertial, o.pose)
        self._last_q = q.copy()
        self._changed()
        return Pose.from_matrix(o.pose)

    def attached_objects(self) -> list[str]:
        """Names of the attached objects (attach order)."""
        return list(self._attached)

    def set_fingers(self, fingers: Sequence[float]) -> None:
        """Default finger joint positions (``hand_joints`` order, m) for queries that give none."""
        self._fingers = self._check_fingers(fingers)

    @property
    def fingers(self) -> tuple[float, ...]:
        """The default finger joint positions."""
        return tuple(float(f) for f in self._fingers)

    def _static_shapes(self, fr: Frame) -> tuple[np.ndarray, FloatArray, FloatArray, FloatArray]:
        """Static primitives: kind (0 box, 1 cylinder, 2 sphere, 3 other), rotation, position and
        dims (box: half extents; cylinder: radius, -, half height; sphere: radius)."""
        key = ("shapes", self._version)
        c = self._shape_cache
        if c is not None and c[0] == key:
            return c[1]
        S = len(fr.static)
        kinds = np.full(S, 3, dtype=int)
        Rs, ps, dims = np.zeros((S, 3, 3)), np.zeros((S, 3)), np.zeros((S, 3))
        for j, name in enumerate(fr.static):
            o = self._objects[name]
            Rs[j], ps[j] = o.pose[:3, :3], o.pose[:3, 3]
            d = o.msg.dimensions
            if o.msg.shape == "box":
                kinds[j], dims[j] = 0, np.array(d, dtype=float) / 2
            elif o.msg.shape == "cylinder":
                kinds[j], dims[j] = 1, (d[0], 0.0, d[1] / 2)
            elif o.msg.shape == "sphere":
                kinds[j], dims[j] = 2, (d[0], 0.0, 0.0)
        self._shape_cache = (key, (kinds, Rs, ps, dims))
        return kinds, Rs, ps, dims

    def _static_boxes(self, fr: Frame) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """World boxes of the static objects (one each): rot (S,3,3), centre (S,3), half (S,3),
        world-AABB half extents (S,3)."""
        c = self._static_cache
        if c is not None and c[0] == self._version:
            return c[1]
        S = len(fr.static)
        rot, cen, half = np.zeros((S, 3, 3)), np.zeros((S, 3)), np.zeros((S, 3))
        for j, n in enumerate(fr.static):
            o = self._objects[n]
            rot[j] = o.pose[:3, :3] @ o.box.rot
            cen[j] = o.pose[:3, :3] @ o.box.center + o.pose[:3, 3]
            half[j] = o.box.half
        ext = (np.abs(rot) @ half[..., None])[..., 0]
        self._static_cache = (self._version, (rot, cen, half, ext))
        return rot, cen, half, ext
