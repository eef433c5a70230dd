"""The robot's collision environment: a pybullet client of its own (never the physics world's).

:class:`PybulletPlanningScene` implements :class:`bt_manip.services.base.PlanningScene`. It holds
the robot (loaded from ``robot.urdf_path``, fixed at ``robot.base_pose``), a floating copy of the
hand sub-tree for :meth:`~PybulletPlanningScene.hand_valid`, and one pybullet body per collision
object. Frames: the scene's world frame is the frame of the collision objects' poses; the robot's
base sits at ``robot.base_pose`` in it (identity for the shipped Panda, so world == robot_frame).
Hand poses given to :meth:`~PybulletPlanningScene.hand_valid` are ``hand_frame`` in ``robot_frame``.

How a query is answered. Steps 1 to 3 run, for arm and floating-hand queries, in the compiled
loop of :mod:`bt_manip.services.collision_kernel` (numba; one call per batch, a few microseconds
per configuration), which also separates a pair when its volumes' boxes are apart by the
separating-axis test; with ``compiled=False`` (and for :meth:`~PybulletPlanningScene.contacts`)
they run vectorised in numpy, chunks of :data:`CHUNK` configurations. Both give the same verdicts
(tested):

1. Forward kinematics of every link, vectorised over the batch, from the URDF's joint origins
   (pybullet is not asked). Tested against pybullet's link states.
2. Broad phase over the pairs the query's :class:`CollisionContext` checks (the pair tables are
   cached per context and scene version):

   * self pairs whose relative pose depends on two arm joints only (the parent-grandparent
     pairs of a serial arm) use a precomputed grid over those two joints (64 x 64 cells, cells
     near contact refined twice to 256 x 256), pairs that depend on one joint (arm or finger,
     e.g. link 6 and the hand, link 7 and a finger) a 1024-cell grid: a cell is *apart* when the
     pair's distance at its centre exceeds the largest motion of the links' points within the
     cell (a Lipschitz bound from the hull's vertices), *in contact* when the penetration
     exceeds it, else *maybe*. Grids are computed once per process and URDF (a few seconds for
     the Panda, then cached); outside the joint limits they claim nothing;
   * every other pair: the world AABBs of the links' boxes, then the link's slab boxes (its
     convex hull cut into up to 4 slabs, each slab's exact bounding box) and a separating-axis
     test on the boxes' face axes, each box grown by the pair's padding plus
     :data:`BROAD_PHASE_MARGIN`.

   A configuration whose pairs are all apart is free without any pybullet call.
3. Contact proofs without pybullet: a configuration is in collision when a grid cell says so,
   or when a sphere inscribed in a link's convex hull (one per slab) is closer than the padding
   to a primitive object (box, cylinder, sphere: exact point distances) or overlaps a sphere of
   the other link of a self pair (with :data:`SURE_MARGIN` to spare).
4. Narrow phase, only for what is left: the arm and finger joints are set in ONE
   ``resetJointStatesMultiDof`` call, attached objects are moved, and
   ``getClosestPoints(distance=padding)`` is asked per remaining pair, stopping at the first
   contact. :meth:`PybulletPlanningScene.valid_reference` asks pybullet about every pair and is
   the ground truth the fast path is tested against.

Without the kernel, a single configuration (q of shape (dof,)) takes a leaner path, because numpy's
per-call overhead dominates there: the grids, then the joints set in one call, pybullet's world
AABBs of the links (padded) against each other and the objects', then the narrow phase. Either
way batches are several times faster per configuration (see ``benchmarks/bench_collision.py``):
check an edge's states with one ``valid(Q)`` call rather than one call per state, or through
:meth:`PybulletPlanningScene.motion_checker`, which a planner binds once per request.

Collision rules:

* Robot link vs object: in contact when the closest distance is below the link's padding
  (``ctx.padding_of(link, robot.default_padding)``); objects themselves are not padded.
* Attached object vs object and vs arm links: closest distance below ``ctx.attached_padding``.
  Never checked against ``attach_link`` and the ``hand_touch_links`` (it is held by them), nor
  against other attached objects (they move rigidly together).
* Self-collision: unpadded (the robot's own geometry is known exactly), over every pair of links
  with collision geometry except (a) URDF-adjacent links, where links without collision geometry
  (e.g. ``panda_link8``) are collapsed into their parent, (b) parent-grandparent pairs that are in
  contact in *every* one of 256 seeded random configurations (they always touch; for the Panda
  none is found, so none is excluded), and (c) links whose relative motion comes only from the
  hand joints (the two fingers, which close onto each other by design). No pair is excluded
  because it is "never" or "often" in collision in samples.
* ``ctx.allowed`` pairs by name (object collision names, robot link names, :data:`ALL`) are not
  checked; ``ctx.ignore_all`` makes every query valid.

Joint limits are not checked here (the planners bound their samples). Primitive objects are exact;
``.obj`` meshes are their convex hull (pybullet's default for a mesh collision shape); URDF meshes
are loaded as pybullet loads them.
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.errors import ServiceError, choices_text, suggest
from bt_manip.geometry import FloatArray, Pose, quat_of_rows
from bt_manip.kinematic_tree import KinematicTree
from bt_manip.meshes import (
    Box,
    box_of_points,
    collision_points,
    corners,
    hull_vertices,
    inner_spheres,
    obj_vertices,
    slab_boxes,
)
from bt_manip.msgs import CollisionObject
from bt_manip.robot import RobotModel
from bt_manip.services.base import ALL, CollisionContext, Contact
from bt_manip.urdf import read_urdf, resolve_asset

log = logging.getLogger(__name__)

#: Broad-phase inflation (m) on top of a pair's padding: covers Bullet's collision margins and
#: float32 rounding, so that the broad phase never rejects a pair pybullet would report.
BROAD_PHASE_MARGIN = 0.005
#: Random configurations sampled to find the parent-grandparent pairs that always touch.
ALWAYS_TOUCH_SAMPLES = 256
#: Cells per joint of the distance grids of self pairs that depend on two joints only, and the
#: distance (m) beyond which a grid cell is simply "far".
GRID_CELLS = 64
GRID_CELLS_1D = 1024
GRID_DMAX = 0.2
#: Refinement levels: cells that may touch are split 2 x 2 (up to 64 * 2**(levels-1) cells a side).
GRID_LEVELS = 3
#: A grid cell is "in contact" when its centre penetrates deeper than the cell's slack plus this (m).
GRID_SURE_MARGIN = 0.002
#: Inner-sphere contact proofs must beat the threshold by this much (m): Bullet's own tolerance.
SURE_MARGIN = 1e-3
#: A link's hull this much (m) beyond its padding outside a face of a box (or a cylinder's cap) is
#: apart from it (the compiled broad phase's last test; pybullet's shapes carry a margin of ~1 mm).
HULL_MARGIN = 2e-3
#: Object compositions whose frames are kept (see ``PybulletPlanningScene._frame_memo``).
FRAME_MEMO = 8
#: Configurations per vectorised chunk of a batched query (bounds the temporary arrays).
CHUNK = 1024


# --------------------------------------------------------------------------- small math helpers
def _mv(M: FloatArray, v: FloatArray) -> FloatArray:
    """``M @ v`` for stacks of 3x3 matrices (..., 3, 3) and vectors (..., 3), elementwise (numpy's
    stacked matmul is slow for 3x3 blocks)."""
    return M[..., 0] * v[..., 0:1] + M[..., 1] * v[..., 1:2] + M[..., 2] * v[..., 2:3]


def _mtv(M: FloatArray, v: FloatArray) -> FloatArray:
    """``M.T @ v`` for stacks of 3x3 matrices (..., 3, 3) and vectors (..., 3), elementwise."""
    return M[..., 0, :] * v[..., 0:1] + M[..., 1, :] * v[..., 1:2] + M[..., 2, :] * v[..., 2:3]


# --------------------------------------------------------------------------- URDF kinematics
@dataclass
class _Link:
    index: int  # pybullet link index (-1 = base)
    name: str
    parent: int  # pybullet index of the parent link (-2 for the base)
    origin: FloatArray  # (4, 4) parent link frame -> joint frame
    jtype: str  # revolute, continuous, prismatic, fixed
    axis: FloatArray  # (3,) in the joint frame
    joint: str
    box: Box | None = None  # collision geometry bound in the link frame
    boxes: list[Box] = field(default_factory=list)  # tighter cover of the geometry (link frame)
    spheres: list[tuple[FloatArray, float]] = field(default_factory=list)  # inside the geometry (link frame)
    points: FloatArray | None = None  # (V, 3) points whose hull bounds the geometry (link frame)
    hull: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))  # the vertices of their hull


@dataclass
class _BodyModel:
    """Kinematics and collision bounds of one pybullet multibody built from a URDF.

    ``links`` are in pybullet order (base first, parents before children). Joint values are
    given per movable joint in ``movable`` order.
    """

    body: int
    links: list[_Link]
    by_name: dict[str, int]  # link name -> position in ``links``
    movable: list[str]  # joint names with a degree of freedom, pybullet order
    inertial: FloatArray  # (4, 4) base URDF frame -> base inertial frame (pybullet's base pose)

    tree: KinematicTree  # the joint tables of ``links`` (same order)

    def fk(self, base: FloatArray, qj: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Link frames in the world: :meth:`bt_manip.kinematic_tree.KinematicTree.fk`."""
        return self.tree.fk(base, qj)


def _body_model(pb: Any, cid: int, body: int, urdf: Path) -> _BodyModel:
    """The kinematic model and link boxes of a body loaded from ``urdf`` (with useFixedBase)."""
    doc = read_urdf(urdf)
    name_to_index = {doc.base: -1}
    for i in range(pb.getNumJoints(body, physicsClientId=cid)):
        info = pb.getJointInfo(body, i, physicsClientId=cid)
        name_to_index[info[12].decode()] = i
    links: list[_Link] = [_Link(-1, doc.base, -2, np.eye(4), "fixed", np.zeros(3), "")]
    movable: list[str] = []
    for i in range(pb.getNumJoints(body, physicsClientId=cid)):
        info = pb.getJointInfo(body, i, physicsClientId=cid)
        lname = info[12].decode()
        j = doc.joint_of(lname)
        assert j is not None  # pybullet loaded the same file
        links.append(_Link(i, lname, name_to_index[j.parent], j.origin, j.type, j.axis, j.name))
        if j.movable:
            movable.append(j.name)
    dyn = pb.getDynamicsInfo(body, -1, physicsClientId=cid)
    inertial = Pose.of(dyn[3], dyn[4]).matrix()
    tree = KinematicTree.from_urdf(doc, [lk.name for lk in links[1:]])
    assert tree.movable == movable
    model = _BodyModel(body, links, {lk.name: k for k, lk in enumerate(links)}, movable, inertial, tree)
    fallback = []
    for lk in links:
        has_geom = bool(pb.getCollisionShapeData(body, lk.index, physicsClientId=cid))
        if not has_geom:
            continue
        pts = collision_points(doc.links[lk.name])
        if pts is None or len(pts) == 0:
            fallback.append(lk)
            continue
        c, h = box_of_points(pts)
        lk.box = Box(c, np.eye(3), h)
        lk.boxes = slab_boxes(pts)
        lk.spheres = inner_spheres(doc.links[lk.name], lk.boxes)
        lk.points = pts
        lk.hull = hull_vertices(pts)
    if fallback:  # bound by pybullet's world AABB at the zero configuration, expressed in the link frame
        qz = np.zeros((1, len(movable)))
        base = _body_base_matrix(pb, cid, body, model)
        rot, pos = model.fk(base, qz)
        for lk in fallback:
            k = model.by_name[lk.name]
            lo, hi = pb.getAABB(body, lk.index, physicsClientId=cid)
            world = corners((np.array(lo) + np.array(hi)) / 2, (np.array(hi) - np.array(lo)) / 2)
            local = (world - pos[0, k]) @ rot[0, k]
            c, h = box_of_points(local)
            lk.box = Box(c, np.eye(3), h)
            lk.boxes = [lk.box]
    return model


def _body_base_matrix(pb: Any, cid: int, body: int, model: _BodyModel) -> FloatArray:
    """World pose (4, 4) of a body's base URDF frame (pybullet reports the inertial frame)."""
    p, q = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
    return Pose.of(p, q).matrix() @ np.linalg.inv(model.inertial)


# --------------------------------------------------------------------------- objects and pairs
@dataclass
class _Object:
    msg: CollisionObject
    body: int
    box: Box  # bound in the object's frame
    inertial: FloatArray  # (4, 4) object frame -> pybullet base (inertial) frame
    pose: FloatArray  # (4, 4) world pose of the object frame
    rel: FloatArray | None = None  # (4, 4) attach_link -> object frame when attached
    serial: int = 0  # unique per added object (pybullet may reuse body ids)

    @property
    def name(self) -> str:
        return self.msg.name


#: Grids computed once per URDF (pure geometry, no simulator state): key -> (G, G) bool "maybe".
_GRID_CACHE: dict[tuple[Any, ...], np.ndarray] = {}


@dataclass
class _Grid:
    """A self pair whose relative pose depends on arm joints j1, j2 only.

    ``maybe[i, k]`` is 0 when the pair is provably apart in the whole cell i (joint j1), k
    (joint j2): its distance at the cell centre exceeds the largest motion of the distal link's
    points within the cell (a Lipschitz bound from the links' dimensions) plus the margin; 2 when
    it is provably in contact in the whole cell (penetration deeper than that motion); else 1.
    """

    j1: int
    j2: int
    lo: FloatArray  # (2,) rad
    width: FloatArray  # (2,) cell width, rad
    maybe: np.ndarray  # (G, G) or (G,) for one joint (j2 == j1), int8: 0 apart, 1 maybe, 2 in contact


@dataclass
class _Pairs:
    """The pairs a context checks, in a vectorised layout.

    Volumes: 0..M-1 move with the query (robot links, then attached objects), M.. are the static
    objects. ``a``/``b`` index volumes, ``thr`` is the contact threshold (padding) per pair and
    ``calls`` the pybullet ``getClosestPoints`` arguments per pair.
    """

    a: np.ndarray
    b: np.ndarray
    thr: FloatArray
    calls: list[tuple[int, int, float, dict[str, int]]]
    names: list[tuple[str, str]]
    uses_attached: np.ndarray  # (P,) bool
    # box pairs (moving box a, moving box b | static box b, pair index, padding + margin):
    mm: tuple[np.ndarray, ...] = ()  # moving vs moving
    ms: tuple[np.ndarray, ...] = ()  # moving vs static
    grids: list[tuple[int, _Grid]] = field(default_factory=list)  # (pair index, grid) instead of boxes
    # grids: pair indices (K,), joints (K, 2), lo (K, 2), cell width (K, 2), cells (K, 2), offset (K,), states
    grid_flat: tuple[np.ndarray, ...] = ()
    # proofs of contact by inner spheres: (sphere, static object, threshold) and (sphere, sphere, threshold)
    sure: tuple[np.ndarray, ...] = ()  # per pair: kind (0-2 object shape, 3 self, -1 none), spheres, thresholds
    # self pairs whose relative pose depends on the hand joints alone: their verdict is a function of
    # the fingers, asked of pybullet once per finger vector (finger tuple -> in contact)
    hand_only: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    hand_memo: dict[tuple[float, ...], bool] = field(default_factory=dict)
    proof: _Proof | None = None  # inner spheres vs primitive objects (arm only), see ``_contact_proof``
    kernel: tuple[Any, ...] | None = None  # the tables of collision_kernel.classify for this context
    kernel_rel: tuple[bytes, ...] = ()  # the attach poses (rel) of the attached objects they were built for


@dataclass
class _Proof:
    """Tables of :meth:`PybulletPlanningScene._contact_proof`: the links' inner spheres against
    the static box, cylinder and sphere objects.

    ``owner`` (S,): link position in the body model of each sphere; ``cen`` (S, 3): centres in
    their links' frames; ``coll_t2`` (1, S, O): a sphere whose squared distance to
    object o is below this is a contact of a checked pair (-1: never, e.g. an allowed pair or a
    mesh object); ``groups``: indices of the static objects that are boxes, cylinders, spheres.
    """

    owner: np.ndarray
    cen: FloatArray
    coll_t2: FloatArray
    groups: tuple[np.ndarray, ...]


@dataclass
class _Frame:
    """Volumes of one query kind (arm or hand): moving boxes and static boxes."""

    link_keys: list[int]  # positions in the body model of the links with boxes
    attached: list[str]
    static: list[str]
    cache: dict[CollisionContext, _Pairs] = field(default_factory=dict)
    n_link_boxes: int = 0
    box_owner: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # link position in the model
    box_vol: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # moving volume of each box
    box_rot: FloatArray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    box_cen: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    box_half: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    vol_owner: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # links' overall boxes
    sph_vol: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # inner spheres: volume,
    sph_owner: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # link position in the model,
    sph_cen: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))  # centre (link frame),
    sph_rad: FloatArray = field(default_factory=lambda: np.zeros(0))  # radius
    vol_cen: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    vol_half: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    hull_off: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=np.int64))  # moving volumes' hull
    hull_pts: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))  # points (owner link frame)


class PybulletPlanningScene:
    """The planning scene of one robot in its own pybullet DIRECT client.

    Args:
        robot: The robot model; its URDF is loaded at ``robot.base_pose`` with a fixed base.
        fingers: Initial finger joint positions (``robot.hand.hand_joints`` order); default open.
        compiled: Arm and floating-hand queries run the broad phase and the proofs in the compiled kernel of
            :mod:`bt_manip.services.collision_kernel` (the same verdicts, much less overhead per
            call); ``False`` runs them in numpy (the reference the kernel is tested against).
        warm_up: Load the compiled kernel (numba, ~0.5 s) now rather than at the first query.

    Raises:
        ServiceError: the URDF cannot be loaded or the hand description does not match it.
    """

    def __init__(self, robot: RobotModel, fingers: Sequence[float] | None = None, compiled: bool = True,
                 warm_up: bool = False) -> None:
        from bt_manip.services.native import pybullet_module

        pb = pybullet_module()
        self._pb = pb
        self.robot = robot
        self.compiled = bool(compiled)
        self._cid: int | None = pb.connect(pb.DIRECT)
        try:
            self._setup(fingers)
            if self.compiled and warm_up:  # loads the kernel (compiled once, then cached on disk) now
                self.valid(robot.home)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ setup
    def _setup(self, fingers: Sequence[float] | None) -> None:
        pb, cid, robot = self._pb, self.cid, self.robot
        urdf = Path(robot.urdf_path)
        bp = robot.base_pose
        try:
            body = pb.loadURDF(str(urdf), bp.position, bp.orientation, useFixedBase=True,
                               flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        except pb.error as exc:
            raise ServiceError(f"pybullet cannot load the robot URDF '{urdf}': {exc}") from None
        self._robot = _body_model(pb, cid, body, urdf)
        names = [lk.name for lk in self._robot.links]
        hd = robot.hand
        for key, link in (("attach_link", hd.attach_link), ("hand_frame", hd.hand_frame),
                          ("robot_frame", hd.robot_frame)):
            if link not in self._robot.by_name:
                raise ServiceError(f"hand.{key} '{link}' is not a link of '{urdf.name}'; links: {choices_text(names)}")
        jmap = {pb.getJointInfo(body, i, physicsClientId=cid)[1].decode(): i
                for i in range(pb.getNumJoints(body, physicsClientId=cid))}
        for j in (*robot.arm_joints, *hd.hand_joints):
            if j not in jmap:
                raise ServiceError(f"joint '{j}' is not in '{urdf.name}'{suggest(j, jmap)}")
            if j not in self._robot.movable:
                raise ServiceError(f"joint '{j}' of '{urdf.name}' is not movable")
        self._joint_ids = [jmap[j] for j in (*robot.arm_joints, *hd.hand_joints)]
        self._dof = robot.dof
        self._nh = len(hd.hand_joints)
        # columns of the model's movable-joint vector fed from (q, fingers); others stay 0
        mov = self._robot.movable
        self._cols = np.array([mov.index(j) for j in (*robot.arm_joints, *hd.hand_joints)])
        self._base = bp.matrix()
        self._fingers = self._check_fingers(fingers if fingers is not None else robot.hand_posture("open"))

        # the robot frame in the world (fixed: not moved by the arm joints)
        rot, pos = self._robot_fk(robot.home[None, :], self._fingers)
        k_rf = self._robot.by_name[hd.robot_frame]
        self._T_world_rf = np.eye(4)
        self._T_world_rf[:3, :3], self._T_world_rf[:3, 3] = rot[0, k_rf], pos[0, k_rf]
        k_att, k_hf = self._robot.by_name[hd.attach_link], self._robot.by_name[hd.hand_frame]
        T_att, T_hf = np.eye(4), np.eye(4)
        T_att[:3, :3], T_att[:3, 3] = rot[0, k_att], pos[0, k_att]
        T_hf[:3, :3], T_hf[:3, 3] = rot[0, k_hf], pos[0, k_hf]
        self._T_hf_att = np.linalg.inv(T_hf) @ T_att  # hand_frame -> attach_link (fixed in the hand)

        # geometry-collapsed tree for adjacency
        model = self._robot
        self._link_keys = [k for k, lk in enumerate(model.links) if lk.box is not None]
        idx_to_key = {lk.index: k for k, lk in enumerate(model.links)}

        def geom_parent(k: int) -> int | None:
            p = model.links[k].parent
            while p != -2:
                kp = idx_to_key[p]
                if model.links[kp].box is not None:
                    return kp
                p = model.links[kp].parent
            return None

        def moved_by(k: int) -> list[str]:
            out = []
            while model.links[k].parent != -2:
                if model.links[k].jtype != "fixed":
                    out.append(model.links[k].joint)
                k = idx_to_key[model.links[k].parent]
            return out

        gp = {k: geom_parent(k) for k in self._link_keys}
        adjacent = {frozenset((k, p)) for k, p in gp.items() if p is not None}
        grand: set[frozenset[int]] = set()
        for k, p in gp.items():
            g2 = gp.get(p) if p is not None else None
            if g2 is not None:
                grand.add(frozenset((k, g2)))
        hand_joints = set(hd.hand_joints)
        by_hand = set()
        hand_only: set[frozenset[int]] = set()  # relative pose set by the hand joints alone
        for i, ka in enumerate(self._link_keys):
            for kb in self._link_keys[i + 1:]:
                ma, mb = set(moved_by(ka)), set(moved_by(kb))
                diff = ma ^ mb
                if diff and diff <= hand_joints:
                    hand_only.add(frozenset((ka, kb)))
                    if ma & hand_joints and mb & hand_joints:
                        by_hand.add(frozenset((ka, kb)))
        by_hand -= adjacent
        always = self._always_touching(sorted(grand - adjacent, key=sorted), body)
        excluded = adjacent | always | by_hand
        self.excluded_self_pairs: list[tuple[str, str]] = sorted(
            tuple(sorted(model.links[k].name for k in pr)) for pr in excluded)  # type: ignore[misc]
        self._self_pairs = [(ka, kb) for i, ka in enumerate(self._link_keys) for kb in self._link_keys[i + 1:]
                            if frozenset((ka, kb)) not in excluded]
        self._hand_only_pairs = {(ka, kb) for ka, kb in self._self_pairs if frozenset((ka, kb)) in hand_only}
        log.debug("planning scene: %d self-collision pairs; excluded %s", len(self._self_pairs),
                  self.excluded_self_pairs)
        self._grids = self._cached_self_grids(body, urdf, idx_to_key)

        # the floating hand: the attach_link sub-tree as a body of its own
        self._hand_body, self._hand = self._load_hand(urdf)
        self._hand_cols = np.array([self._hand.movable.index(j) for j in hd.hand_joints if j in self._hand.movable])
        self._hand_joint_ids = []
        hmap = {pb.getJointInfo(self._hand_body, i, physicsClientId=cid)[1].decode(): i
                for i in range(pb.getNumJoints(self._hand_body, physicsClientId=cid))}
        for j in hd.hand_joints:
            if j not in hmap:
                raise ServiceError(f"hand joint '{j}' is not below attach_link '{hd.attach_link}'")
            self._hand_joint_ids.append(hmap[j])
        self._hand_keys = [k for k, lk in enumerate(self._hand.links) if lk.box is not None]
        self._park_hand()

        self._objects: dict[str, _Object] = {}
        self._attached: list[str] = []
        self._version = 0
        self._frames: dict[str, _Frame] = {}
        # The frames (and their pair tables) of the last few object compositions (which objects,
        # which of them attached): an attach and a detach (the place checks of every grasp plan)
        # come back to a composition whose tables were built already. Object poses are not part
        # of them (the static boxes and shapes are read per scene version; the attached objects'
        # boxes in the kernel tables are rebuilt when the attach pose differs).
        self._frame_memo: OrderedDict[tuple[Any, ...], dict[str, _Frame]] = OrderedDict()
        self._serial = 0
        self._static_cache: tuple[int, tuple[FloatArray, FloatArray, FloatArray, FloatArray]] | None = None
        self._shape_cache: tuple[Any, Any] | None = None
        self._aabb_cache: tuple[int, list[Any]] | None = None
        self._qframe_cache: tuple[Any, ...] | None = None
        self._last_q = robot.home.copy()
        self._last_fingers = self._fingers

    def _cached_self_grids(self, body: int, urdf: Path, idx_to_key: dict[int, int]) -> dict[tuple[int, int], _Grid]:
        """:meth:`_self_grids` through the disk cache (:mod:`bt_manip.services.disk_cache`), keyed by
        the URDF and its collision meshes, the joints, limits, home and fingers, the self pairs and
        this module's code (the grids cost tens of thousands of pybullet queries)."""
        from bt_manip.services import disk_cache

        if not disk_cache.enabled():
            return self._self_grids(body, urdf, idx_to_key)
        robot = self.robot
        key = {"urdf": disk_cache.urdf_digest(urdf), "code": disk_cache.file_digest(Path(__file__)),
               "joints": [*robot.arm_joints, *robot.hand.hand_joints], "lower": robot.lower, "upper": robot.upper,
               "home": robot.home, "fingers": self._fingers, "pairs": self._self_pairs}
        t = disk_cache.load("self_grids", key, ("pairs", "joints", "lo", "width"))
        if t is not None:
            try:
                return {(int(ka), int(kb)): _Grid(int(j1), int(j2), lo, w, t[f"state_{i}"])
                        for i, ((ka, kb), (j1, j2), lo, w) in enumerate(zip(t["pairs"], t["joints"], t["lo"],
                                                                            t["width"], strict=True))}
            except (KeyError, ValueError, TypeError) as exc:
                log.warning("the cached self-collision grids of %s are incomplete (%s): rebuilding them",
                            urdf.name, exc)
        grids = self._self_grids(body, urdf, idx_to_key)
        items = list(grids.items())
        disk_cache.store("self_grids", key, {
            "pairs": np.array([p for p, _ in items], dtype=np.int64).reshape(-1, 2),
            "joints": np.array([(g.j1, g.j2) for _, g in items], dtype=np.int64).reshape(-1, 2),
            "lo": np.array([g.lo for _, g in items], dtype=float).reshape(-1, 2),
            "width": np.array([g.width for _, g in items], dtype=float).reshape(-1, 2),
            **{f"state_{i}": g.maybe for i, (_, g) in enumerate(items)}})
        return grids

    def _self_grids(self, body: int, urdf: Path, idx_to_key: dict[int, int]) -> dict[tuple[int, int], _Grid]:
        """Distance grids of the self pairs whose relative pose depends on exactly two arm joints."""
        pb, cid, model = self._pb, self.cid, self._robot
        arm = list(self.robot.arm_joints)
        out: dict[tuple[int, int], _Grid] = {}
        rot, pos = self._robot_fk(self.robot.home[None, :], self._fingers)
        try:
            mtime = urdf.stat().st_mtime
        except OSError:
            mtime = 0.0
        G = GRID_CELLS
        for ka, kb in self._self_pairs:
            # kb must descend from ka through exactly two arm joints
            lo_k, hi_k = sorted((ka, kb))
            chain: list[int] = []
            k = hi_k
            while k != lo_k and model.links[k].parent != -2:
                if model.links[k].jtype != "fixed":
                    chain.append(k)
                k = idx_to_key[model.links[k].parent]
            if k != lo_k or not chain:
                continue
            if len(chain) == 1:
                g1 = self._grid_1d(body, urdf, mtime, lo_k, hi_k, chain[0], rot, pos)
                if g1 is not None:
                    out[(ka, kb)] = g1
                continue
            if len(chain) != 2 or any(model.links[c].joint not in arm for c in chain):
                continue
            k2, k1 = chain  # distal, proximal joint (their child links)
            j1, j2 = arm.index(model.links[k1].joint), arm.index(model.links[k2].joint)
            lo = np.array([self.robot.lower[j1], self.robot.lower[j2]])
            hi = np.array([self.robot.upper[j1], self.robot.upper[j2]])
            bx = model.links[hi_k].box
            assert bx is not None
            local_pts = model.links[hi_k].points
            if local_pts is None or len(local_pts) == 0:
                local_pts = corners(bx.center, bx.half)
            world = local_pts @ rot[0, hi_k].T + pos[0, hi_k]
            o1, o2 = pos[0, k1], pos[0, k2]
            r2 = float(np.max(np.linalg.norm(world - o2, axis=1)))
            r1 = float(np.linalg.norm(o2 - o1)) + r2
            key = (str(urdf), mtime, model.links[lo_k].name, model.links[hi_k].name, j1, j2, tuple(lo), tuple(hi),
                   GRID_CELLS, GRID_LEVELS, GRID_SURE_MARGIN)
            maybe = _GRID_CACHE.get(key)
            if maybe is None:
                ids = [self._joint_ids[j1], self._joint_ids[j2]]
                ia, ib = model.links[lo_k].index, model.links[hi_k].index
                self._set_robot(self.robot.home, self._fingers)
                G = GRID_CELLS
                todo = np.ones((G, G), dtype=bool)
                maybe = np.zeros((G, G), dtype=bool)
                surely = np.zeros((G, G), dtype=bool)
                for level in range(GRID_LEVELS):
                    if level:  # refine: each cell that may touch is split in 2 x 2
                        G *= 2
                        todo = np.repeat(np.repeat(maybe, 2, axis=0), 2, axis=1)
                    w = (hi - lo) / G
                    slack = r1 * w[0] / 2 + r2 * w[1] / 2
                    maybe = np.zeros((G, G), dtype=bool)
                    surely = np.zeros((G, G), dtype=bool)
                    for i, j in zip(*np.nonzero(todo), strict=True):
                        c1, c2 = lo[0] + w[0] * (i + 0.5), lo[1] + w[1] * (j + 0.5)
                        pb.resetJointStatesMultiDof(body, ids, [[c1], [c2]], physicsClientId=cid)
                        pts = pb.getClosestPoints(body, body, GRID_DMAX, ia, ib, physicsClientId=cid)
                        d = min(pt[8] for pt in pts) if pts else GRID_DMAX
                        maybe[i, j] = d - slack <= BROAD_PHASE_MARGIN
                        surely[i, j] = d + slack < -GRID_SURE_MARGIN
                    if not maybe.any():
                        break
                maybe = maybe.astype(np.int8) + surely.astype(np.int8)  # 0 apart, 1 maybe, 2 in contact
                _GRID_CACHE[key] = maybe
            G = maybe.shape[0]
            w = (hi - lo) / G
            out[(ka, kb)] = _Grid(j1, j2, lo, w, maybe)
            log.debug("self pair %s-%s: %d x %d grid over joints %d, %d: %.1f%% of cells in contact, %.1f%% need "
                      "the narrow phase", model.links[lo_k].name, model.links[hi_k].name, G, G, j1, j2,
                      100 * (maybe == 2).mean(), 100 * (maybe == 1).mean())
        return out

    def _grid_1d(self, body: int, urdf: Path, mtime: float, lo_k: int, hi_k: int, kj: int, rot: FloatArray,
                 pos: FloatArray) -> _Grid | None:
        """A 1-D grid for a self pair whose relative pose depends on one joint (arm or hand)."""
        pb, cid, model = self._pb, self.cid, self._robot
        names = [*self.robot.arm_joints, *self.robot.hand.hand_joints]
        jl = model.links[kj]
        if jl.joint not in names:
            return None
        j = names.index(jl.joint)
        lo, hi = self._joint_limit(jl.joint)
        if jl.jtype == "prismatic":
            r = 1.0  # points move by the joint's displacement
        else:
            bx = model.links[hi_k].box
            assert bx is not None
            pts = model.links[hi_k].points
            if pts is None or len(pts) == 0:
                pts = corners(bx.center, bx.half)
            world = pts @ rot[0, hi_k].T + pos[0, hi_k]
            r = float(np.max(np.linalg.norm(world - pos[0, kj], axis=1)))
        G = GRID_CELLS_1D
        w = (hi - lo) / G
        slack = r * w / 2
        key = ("1d", str(urdf), mtime, model.links[lo_k].name, model.links[hi_k].name, j, lo, hi, G, GRID_SURE_MARGIN)
        state = _GRID_CACHE.get(key)
        if state is None:
            self._set_robot(self.robot.home, self._fingers)
            ia, ib = model.links[lo_k].index, model.links[hi_k].index
            state = np.zeros(G, dtype=np.int8)
            for i in range(G):
                pb.resetJointStatesMultiDof(body, [self._joint_ids[j]], [[lo + w * (i + 0.5)]], physicsClientId=cid)
                pts_ = pb.getClosestPoints(body, body, GRID_DMAX, ia, ib, physicsClientId=cid)
                d = min(pt[8] for pt in pts_) if pts_ else GRID_DMAX
                state[i] = 2 if d + slack < -GRID_SURE_MARGIN else (1 if d - slack <= BROAD_PHASE_MARGIN else 0)
            _GRID_CACHE[key] = state
        log.debug("self pair %s-%s: %d-cell grid over joint %s: %.1f%% in contact, %.1f%% need the narrow phase",
                  model.links[lo_k].name, model.links[hi_k].name, G, jl.joint, 100 * (state == 2).mean(),
                  100 * (state == 1).mean())
        return _Grid(j, j, np.array([lo, lo]), np.array([w, w]), state)

    def _always_touching(self, pairs: list[frozenset[int]], body: int) -> set[frozenset[int]]:
        """Pairs in contact in every one of ALWAYS_TOUCH_SAMPLES seeded random configurations."""
        if not pairs:
            return set()
        pb, cid = self._pb, self.cid
        rng = np.random.default_rng(0)
        lo = np.array([self._joint_limit(j)[0] for j in (*self.robot.arm_joints, *self.robot.hand.hand_joints)])
        hi = np.array([self._joint_limit(j)[1] for j in (*self.robot.arm_joints, *self.robot.hand.hand_joints)])
        alive = list(pairs)
        model = self._robot
        for _ in range(ALWAYS_TOUCH_SAMPLES):
            x = rng.uniform(lo, hi)
            pb.resetJointStatesMultiDof(body, self._joint_ids, [[v] for v in x], physicsClientId=cid)
            still = []
            for pr in alive:
                ka, kb = sorted(pr)
                if pb.getClosestPoints(body, body, 0.0, model.links[ka].index, model.links[kb].index,
                                       physicsClientId=cid):
                    still.append(pr)
            alive = still
            if not alive:
                break
        return set(alive)

    def _joint_limit(self, joint: str) -> tuple[float, float]:
        if joint in self.robot.arm_joints:
            i = self.robot.arm_joints.index(joint)
            return float(self.robot.lower[i]), float(self.robot.upper[i])
        g = self.robot.gripper
        return min(g.closed_position, g.open_position), max(g.closed_position, g.open_position)

    def _load_hand(self, urdf: Path) -> tuple[int, _BodyModel]:
        """Write the attach_link sub-tree as a URDF (absolute mesh paths) and load it."""
        pb, cid = self._pb, self.cid
        text = read_urdf(urdf).subtree_xml(self.robot.hand.attach_link, "floating_hand")
        fd, tmp = tempfile.mkstemp(suffix=".urdf", prefix="bt_manip_hand_")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            body = pb.loadURDF(tmp, useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
            model = _body_model(pb, cid, body, Path(tmp))
        except pb.error as exc:
            raise ServiceError(f"pybullet cannot load the hand sub-tree of '{urdf.name}': {exc}") from None
        finally:
            os.unlink(tmp)
        return body, model

    def _park_hand(self) -> None:
        self._set_base(self._hand_body, self._hand.inertial, np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -100.0],
                                                                        [0, 0, 0, 1]]))

    # ------------------------------------------------------------------ lifetime
    @property
    def cid(self) -> int:
        """The pybullet client id owned by this scene."""
        if self._cid is None:
            raise ServiceError("the planning scene is closed")
        return self._cid

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if self._cid is not None:
            try:
                self._pb.disconnect(physicsClientId=self._cid)
            except self._pb.error:
                pass
            self._cid = None

    def __enter__(self) -> PybulletPlanningScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ helpers
    def _check_fingers(self, fingers: Sequence[float] | None) -> FloatArray:
        _ = self.cid  # a closed scene answers nothing
        if fingers is None:
            return self._fingers
        f = np.asarray(fingers, dtype=float).reshape(-1)
        if f.shape != (self._nh,):
            raise ServiceError(f"expected {self._nh} finger positions ({', '.join(self.robot.hand.hand_joints)}), "
                               f"got {f.shape[0]}")
        return f

    def _check_q(self, q: FloatArray) -> FloatArray:
        _ = self.cid  # a closed scene answers nothing
        a = np.asarray(q, dtype=float)
        if a.ndim not in (1, 2) or a.shape[-1] != self._dof:
            raise ServiceError(f"expected q of shape ({self._dof},) or (N, {self._dof}), got {a.shape}")
        return a

    def _robot_fk(self, q: FloatArray, fingers: FloatArray) -> tuple[FloatArray, FloatArray]:
        n = q.shape[0]
        qj = np.zeros((n, len(self._robot.movable)))
        qj[:, self._cols[: self._dof]] = q
        qj[:, self._cols[self._dof:]] = fingers
        return self._robot.fk(self._base, qj)

    def _attach_matrix(self, q: FloatArray) -> FloatArray:
        rot, pos = self._robot_fk(np.asarray(q, dtype=float).reshape(1, -1), self._fingers)
        k = self._robot.by_name[self.robot.hand.attach_link]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = rot[0, k], pos[0, k]
        return T

    def _set_base(self, body: int, inertial: FloatArray, T: FloatArray) -> None:
        M = (T @ inertial).tolist()
        self._pb.resetBasePositionAndOrientation(body, (M[0][3], M[1][3], M[2][3]), quat_of_rows(M),
                                                 physicsClientId=self.cid)

    def _unknown(self, name: str, pool: Sequence[str], what: str = "object") -> ServiceError:
        return ServiceError(f"unknown {what} '{name}'{suggest(name, pool)}; known: "
                            f"{choices_text(pool) if pool else '(none)'}")

    def _get(self, name: str) -> _Object:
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

    # ------------------------------------------------------------------ objects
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
        self._objects[name] = _Object(obj, body, box, inertial, T, serial=self._serial)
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

    # ------------------------------------------------------------------ pair lists
    def _frame(self, kind: str) -> _Frame:
        fr = self._frames.get(kind)
        if fr is None:
            keys = self._link_keys if kind == "arm" else self._hand_keys
            fr = _Frame(keys, list(self._attached), [n for n in self._objects if n not in self._attached])
            self._box_layout(self._robot if kind == "arm" else self._hand, fr)
            self._frames[kind] = fr
        return fr

    def _pairs(self, kind: str, ctx: CollisionContext) -> _Pairs:
        fr = self._frame(kind)
        cached = fr.cache.get(ctx)
        if cached is not None:
            return cached
        model = self._robot if kind == "arm" else self._hand
        body = model.body
        hd = self.robot.hand
        nl, na = len(fr.link_keys), len(fr.attached)
        a: list[int] = []
        b: list[int] = []
        thr: list[float] = []
        calls: list[tuple[int, int, float, dict[str, int]]] = []
        names: list[tuple[str, str]] = []
        uses: list[bool] = []
        default = self.robot.default_padding

        def add(ia: int, ib: int, t: float, call: tuple[int, int, float, dict[str, int]], nm: tuple[str, str],
                att: bool) -> None:
            if ctx.allows(*nm):
                return
            a.append(ia)
            b.append(ib)
            thr.append(t)
            calls.append(call)
            names.append(nm)
            uses.append(att)

        for i, k in enumerate(fr.link_keys):
            lk = model.links[k]
            pad = ctx.padding_of(lk.name, default)
            for j, oname in enumerate(fr.static):
                o = self._objects[oname]
                add(i, nl + na + j, pad, (body, o.body, pad, {"linkIndexA": lk.index}), (lk.name, oname), False)
        exempt = {hd.attach_link, *hd.hand_touch_links}
        for i, aname in enumerate(fr.attached):
            o = self._objects[aname]
            pad = ctx.attached_padding
            for j, oname in enumerate(fr.static):
                add(nl + i, nl + na + j, pad, (o.body, self._objects[oname].body, pad, {}), (aname, oname), True)
            for li, k in enumerate(fr.link_keys):
                lk = model.links[k]
                if lk.name in exempt:
                    continue
                add(nl + i, li, pad, (o.body, body, pad, {"linkIndexB": lk.index}), (aname, lk.name), True)
        gridded: list[tuple[int, _Grid]] = []
        hand_only: list[int] = []
        if kind == "arm":
            pos = {k: i for i, k in enumerate(fr.link_keys)}
            for ka, kb in self._self_pairs:
                la, lb = model.links[ka], model.links[kb]
                if (ka, kb) in self._hand_only_pairs and not ctx.allows(la.name, lb.name):
                    hand_only.append(len(a))
                if (ka, kb) in self._grids and not ctx.allows(la.name, lb.name):
                    gridded.append((len(a), self._grids[(ka, kb)]))
                add(pos[ka], pos[kb], 0.0, (body, body, 0.0, {"linkIndexA": la.index, "linkIndexB": lb.index}),
                    (la.name, lb.name), False)
        pairs = _Pairs(np.array(a, dtype=int), np.array(b, dtype=int), np.array(thr, dtype=float), calls, names,
                       np.array(uses, dtype=bool))
        pairs.hand_only = np.array(hand_only, dtype=int)
        # grids replace the boxes of some self pairs
        skip = {p for p, _ in gridded}
        pairs.grids = gridded
        if gridded:  # every grid flattened into one array: cell (i1, i2) of grid k at off[k] + i1 * G2[k] + i2
            dims, lo_, w_, js, offs, flat = [], [], [], [], [], []
            off = 0
            for _, g in gridded:
                if g.maybe.ndim == 1:  # one joint: a second axis of one cell spanning its range
                    G1 = g.maybe.shape[0]
                    dims.append((G1, 1))
                    lo_.append((g.lo[0], g.lo[0]))
                    w_.append((g.width[0], g.width[0] * G1))
                else:
                    dims.append(g.maybe.shape)
                    lo_.append(tuple(g.lo))
                    w_.append(tuple(g.width))
                js.append((g.j1, g.j2))
                offs.append(off)
                flat.append(g.maybe.reshape(-1))
                off += g.maybe.size
            pairs.grid_flat = (np.array([p for p, _ in gridded]), np.array(js), np.array(lo_), np.array(w_),
                               np.array(dims), np.array(offs), np.concatenate(flat))
        # volume pairs (level 1) with, per pair, its box pairs (level 2), padded to a fixed width
        boxes_of: dict[int, list[int]] = {}
        for bi, v in enumerate(fr.box_vol):
            boxes_of.setdefault(int(v), []).append(bi)
        nv = nl + na
        for kind_static in (False, True):
            rows = [p for p in range(len(a)) if p not in skip and (b[p] >= nv) == kind_static]
            width = max([len(boxes_of.get(a[p], [])) * (1 if kind_static else len(boxes_of.get(b[p], [])))
                         for p in rows] or [1])
            bxa = np.zeros((len(rows), width), dtype=int)
            bxb = np.zeros((len(rows), width), dtype=int)
            bxv = np.zeros((len(rows), width), dtype=bool)
            for r, p in enumerate(rows):
                if kind_static:
                    combos = [(x, b[p] - nv) for x in boxes_of.get(a[p], [])]
                else:
                    combos = [(x, y) for x in boxes_of.get(a[p], []) for y in boxes_of.get(b[p], [])]
                for c, (x, y) in enumerate(combos):
                    bxa[r, c], bxb[r, c], bxv[r, c] = x, y, True
            rows_ = np.array(rows, dtype=int)
            va = np.array([a[p] for p in rows], dtype=int)
            vb = np.array([b[p] - (nv if kind_static else 0) for p in rows], dtype=int)
            grow = np.array([thr[p] + BROAD_PHASE_MARGIN for p in rows], dtype=float)
            table = (va, vb, rows_, grow, bxa, bxb, bxv)
            if kind_static:
                pairs.ms = table
            else:
                pairs.mm = table
        # inner-sphere proofs, per pair: a sphere inside a link closer than the padding to an object,
        # or two spheres of a self pair overlapping, is a contact pybullet would report
        sph_of: dict[int, list[int]] = {}
        for si, vi in enumerate(fr.sph_vol):
            sph_of.setdefault(int(vi), []).append(si)
        kind_code = {"box": 0, "cylinder": 1, "sphere": 2}
        rows_sure: list[tuple[int, list[tuple[int, int, float]]]] = []
        for p in range(len(a)):
            va_, vb_ = int(a[p]), int(b[p])
            if vb_ >= nv:  # link vs static object
                oname = fr.static[vb_ - nv]
                code = kind_code.get(self._objects[oname].msg.shape, -1)
                items = [(si, vb_ - nv, thr[p] + float(fr.sph_rad[si]) - SURE_MARGIN) for si in sph_of.get(va_, [])]
            else:  # link vs link (attached volumes have no spheres)
                code = 3
                items = [(si, sj, thr[p] + float(fr.sph_rad[si] + fr.sph_rad[sj]) - SURE_MARGIN)
                         for si in sph_of.get(va_, []) for sj in sph_of.get(vb_, [])]
            rows_sure.append((code if items else -1, items))
        width = max([len(it) for _, it in rows_sure] or [1]) or 1
        sk = np.array([c for c, _ in rows_sure], dtype=int)
        sa = np.zeros((len(a), width), dtype=int)
        sb = np.zeros((len(a), width), dtype=int)
        st = np.full((len(a), width), -1.0)
        for p, (_, items) in enumerate(rows_sure):
            for w, (x, y, t) in enumerate(items):
                sa[p, w], sb[p, w], st[p, w] = x, y, t
        pairs.sure = (sk, sa, sb, st)
        if kind == "arm":
            pairs.proof = self._proof_tables(fr, pairs)
        fr.cache[ctx] = pairs
        return pairs

    def _proof_tables(self, fr: _Frame, pairs: _Pairs) -> _Proof | None:
        """Tables of :meth:`_contact_proof`, or None without inner spheres or primitive objects."""
        kinds, _, _, _ = self._static_shapes(fr)
        if not len(fr.sph_owner) or not np.any(kinds <= 2):
            return None
        nv = len(fr.link_keys) + len(fr.attached)
        thr = np.full((len(fr.link_keys), len(fr.static)), -1.0)  # link volume x object, -1: unchecked
        for p in range(len(pairs.a)):
            a_, b_ = int(pairs.a[p]), int(pairs.b[p])
            if b_ >= nv and a_ < len(fr.link_keys):
                thr[a_, b_ - nv] = pairs.thr[p]
        thr[:, kinds > 2] = -1.0
        t_in = thr[fr.sph_vol]  # (S, O)
        t = np.where(t_in >= 0, fr.sph_rad[:, None] + t_in - SURE_MARGIN, -1.0)
        t2 = np.where(t > 0, t * t, -1.0)[:, None, :]
        if not np.any(t2 > 0):
            return None
        groups = tuple(np.flatnonzero(kinds == k) for k in (0, 1, 2))
        return _Proof(fr.sph_owner.astype(int), fr.sph_cen.reshape(-1, 3).copy(), t2[:, 0][None], groups)

    def _contact_proof(self, fr: _Frame, pairs: _Pairs, rot: FloatArray, pos: FloatArray) -> np.ndarray:
        """(N,) bool: configurations (link frames ``rot``/``pos``) proven in contact, without
        pybullet, by a link's inner sphere closer than the pair's padding to a static box,
        cylinder or sphere (:data:`SURE_MARGIN` to spare: exact point-primitive distances).

        Cheaper than the broad phase (it runs before it): it settles most colliding states of a
        motion check at once.
        """
        pf = pairs.proof
        assert pf is not None
        n = rot.shape[0]
        kinds, Rs, ps, dims = self._static_shapes(fr)
        # world centres (N, S, 3) and centres in every object's frame (N, S, 3 n_obj): elementwise
        # products (BLAS products of these shapes slow down badly on a loaded machine)
        ro = rot[:, pf.owner]  # (N, S, 3, 3)
        cen = pf.cen
        c = pos[:, pf.owner] + ro[..., 0] * cen[:, 0:1] + ro[..., 1] * cen[:, 1:2] + ro[..., 2] * cen[:, 2:3]
        key = id(ps)
        cached = self._qframe_cache
        if cached is None or cached[0] != key:
            Rx = np.concatenate([Rs[:, :, 0], Rs[:, :, 1], Rs[:, :, 2]], axis=0).T  # (3, 3 n_obj)
            off = np.concatenate([np.einsum("oi,oi->o", ps, Rs[:, :, k]) for k in range(3)])
            cached = (key, Rx, off, ps)  # ps kept alive: its id stays unique
            self._qframe_cache = cached
        _, Rx, off = cached[:3]
        n_obj = len(kinds)
        S = len(pf.owner)
        loc = c[..., 0:1] * Rx[0] + c[..., 1:2] * Rx[1] + c[..., 2:3] * Rx[2] - off
        loc = loc.reshape(n, S, 3, n_obj)
        d2 = np.full((n, S, n_obj), np.inf)
        gb, gc, gs = pf.groups
        if len(gb):
            q = np.abs(loc[..., gb] if len(gb) < n_obj else loc)
            q -= dims[gb].T  # half extents (3, B)
            np.maximum(q, 0.0, out=q)
            q *= q
            d2[..., gb] = q[:, :, 0] + q[:, :, 1] + q[:, :, 2]
        if len(gc):
            lc = loc[..., gc]
            radial = np.maximum(np.sqrt(lc[:, :, 0] ** 2 + lc[:, :, 1] ** 2) - dims[gc, 0], 0.0)
            axial = np.maximum(np.abs(lc[:, :, 2]) - dims[gc, 2], 0.0)
            d2[..., gc] = radial * radial + axial * axial
        if len(gs):
            ls = loc[..., gs]
            d2[..., gs] = np.maximum(np.sqrt((ls * ls).sum(2)) - dims[gs, 0], 0.0) ** 2
        return np.asarray((d2 < pf.coll_t2).any(axis=(1, 2)))

    def _sure_contact(self, fr: _Frame, pairs: _Pairs, rot: FloatArray, pos: FloatArray,
                      cand: np.ndarray) -> np.ndarray:
        """(N,) bool: configurations proven in contact by the inner spheres (no pybullet call).

        Only the broad phase's candidate pairs ``cand`` (N, P) are examined.
        """
        n = rot.shape[0]
        sure = np.zeros(n, dtype=bool)
        if len(fr.sph_owner) == 0 or not pairs.sure:
            return sure
        sk, sa, sb, st = pairs.sure
        ni, pi = np.nonzero(cand & (sk >= 0))
        if len(ni) == 0:
            return sure
        lr = rot[:, fr.sph_owner]
        c = pos[:, fr.sph_owner] + _mv(lr, fr.sph_cen)  # (N, S, 3) world centres
        kinds = sk[pi]
        hit = np.zeros(len(ni), dtype=bool)
        m = kinds == 3
        if m.any():
            nn, pp = ni[m][:, None], pi[m]
            dv = c[nn, sa[pp]] - c[nn, sb[pp]]
            t = st[pp]
            hit[m] = (((dv * dv).sum(-1) < t * t) & (t > 0)).any(-1)
        if (kinds < 3).any():
            _, Rs, ps, dims = self._static_shapes(fr)
            for kind in (0, 1, 2):
                m = kinds == kind
                if not m.any():
                    continue
                nn, pp = ni[m][:, None], pi[m]
                j = sb[pp][:, 0]
                local = np.einsum("mwi,mij->mwj", c[nn, sa[pp]] - ps[j][:, None], Rs[j])  # object frame
                dm = dims[j][:, None]
                if kind == 0:
                    qd = np.maximum(np.abs(local) - dm, 0.0)
                    d2 = (qd * qd).sum(-1)
                elif kind == 1:
                    radial = np.maximum(np.sqrt(local[..., 0] ** 2 + local[..., 1] ** 2) - dm[..., 0], 0.0)
                    axial = np.maximum(np.abs(local[..., 2]) - dm[..., 2], 0.0)
                    d2 = radial * radial + axial * axial
                else:
                    d2 = np.maximum(np.sqrt((local * local).sum(-1)) - dm[..., 0], 0.0) ** 2
                t = st[pp]
                hit[m] = ((d2 < t * t) & (t > 0)).any(-1)
        sure[ni[hit]] = True
        return sure

    def _static_shapes(self, fr: _Frame) -> tuple[np.ndarray, FloatArray, FloatArray, FloatArray]:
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

    def _static_boxes(self, fr: _Frame) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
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

    def _box_layout(self, model: _BodyModel, fr: _Frame) -> None:
        """Flatten the moving volumes' boxes: owner link position, local rot/centre/half."""
        owner, rots, cens, halfs, vol = [], [], [], [], []
        for i, k in enumerate(fr.link_keys):
            for bx in model.links[k].boxes:
                owner.append(k)
                vol.append(i)
                rots.append(bx.rot)
                cens.append(bx.center)
                halfs.append(bx.half)
        fr.n_link_boxes = len(owner)
        for i, name in enumerate(fr.attached):
            bx = self._objects[name].box
            vol.append(len(fr.link_keys) + i)
            rots.append(bx.rot)
            cens.append(bx.center)
            halfs.append(bx.half)
        sph = [(i, k, c, r) for i, k in enumerate(fr.link_keys) for c, r in model.links[k].spheres]
        fr.sph_vol = np.array([x[0] for x in sph], dtype=int)
        fr.sph_owner = np.array([x[1] for x in sph], dtype=int)
        fr.sph_cen = np.array([x[2] for x in sph]).reshape(-1, 3)
        fr.sph_rad = np.array([x[3] for x in sph], dtype=float)
        fr.vol_owner = np.array(fr.link_keys, dtype=int)
        fr.vol_cen = np.array([model.links[k].box.center for k in fr.link_keys]).reshape(-1, 3)  # type: ignore[union-attr]
        fr.vol_half = np.array([model.links[k].box.half for k in fr.link_keys]).reshape(-1, 3)  # type: ignore[union-attr]
        hulls = [model.links[k].hull for k in fr.link_keys] + [np.zeros((0, 3))] * len(fr.attached)
        fr.hull_off = np.concatenate([[0], np.cumsum([len(h) for h in hulls])]).astype(np.int64)
        fr.hull_pts = np.ascontiguousarray(np.concatenate(hulls).reshape(-1, 3), dtype=float)
        fr.box_owner = np.array(owner, dtype=int)
        fr.box_vol = np.array(vol, dtype=int)
        fr.box_rot = np.array(rots).reshape(-1, 3, 3)
        fr.box_cen = np.array(cens).reshape(-1, 3)
        fr.box_half = np.array(halfs).reshape(-1, 3)

    @staticmethod
    def _apply_grids(pairs: _Pairs, q: FloatArray | None, cand: np.ndarray) -> np.ndarray:
        """Grid verdicts: sets ``cand`` (N, P) for the gridded pairs; returns (N,) proven contacts.

        ``q`` is (N, dof + fingers): arm joints then finger joints (None: every gridded pair is a
        candidate). Outside a grid's range the pair is a candidate and nothing is proven.
        """
        n = cand.shape[0]
        if not pairs.grid_flat:
            return np.zeros(n, dtype=bool)
        gp, gj, glo, gw, gdim, goff, flat = pairs.grid_flat
        if q is None:
            cand[:, gp] = True
            return np.zeros(n, dtype=bool)
        x = (q[:, gj] - glo) / gw  # (N, K, 2) in cells
        inside = ((x >= -1e-9) & (x <= gdim + 1e-9)).all(-1)
        i = np.minimum(np.maximum(x.astype(int), 0), gdim - 1)
        st = flat[goff + i[..., 0] * gdim[:, 1] + i[..., 1]]
        cand[:, gp] = (st > 0) | ~inside
        return np.asarray(((st == 2) & inside).any(-1))

    def _moving_boxes(self, model: _BodyModel, fr: _Frame, rot: FloatArray, pos: FloatArray,
                      att_T: FloatArray | None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """World boxes (N, B, ...) of the moving volumes' boxes (links, then attached objects)."""
        n = rot.shape[0]
        nb = fr.n_link_boxes
        lr = rot[:, fr.box_owner]  # (N, B, 3, 3); link boxes are axis-aligned in their link frame
        R = lr
        C = pos[:, fr.box_owner] + _mv(lr, fr.box_cen[:nb])
        H = np.broadcast_to(fr.box_half[:nb], (n, nb, 3))
        if fr.attached and att_T is not None:
            Rs, Cs, Hs = [R], [C], [H]
            for i, name in enumerate(fr.attached):
                o = self._objects[name]
                assert o.rel is not None
                Tw = att_T @ o.rel  # (N, 4, 4)
                Rs.append((Tw[:, :3, :3] @ o.box.rot)[:, None])
                Cs.append((Tw[:, :3, :3] @ o.box.center + Tw[:, :3, 3])[:, None])
                Hs.append(np.broadcast_to(fr.box_half[nb + i], (n, 1, 3)))
            R, C, H = np.concatenate(Rs, 1), np.concatenate(Cs, 1), np.concatenate(Hs, 1)
        return R, C, H

    @staticmethod
    def _overlap(Ra: FloatArray, Ca: FloatArray, Ha: FloatArray, Rb: FloatArray, Cb: FloatArray,
                 Hb: FloatArray) -> np.ndarray:
        """Separating-axis test on the 6 face axes of box pairs (K, ...); True = may overlap."""
        Rab = np.swapaxes(Ra, -1, -2) @ Rb  # b's axes in a's frame (K, 3, 3)
        A = np.abs(Rab) + 1e-9
        d = Cb - Ca
        t = _mtv(Ra, d)
        sep_a = np.abs(t) > Ha + _mv(A, Hb)
        tb = _mtv(Rb, d)
        sep_b = np.abs(tb) > Hb + _mtv(A, Ha)
        return np.asarray(~(sep_a.any(-1) | sep_b.any(-1)))

    def _candidates(self, model: _BodyModel, fr: _Frame, pairs: _Pairs, rot: FloatArray, pos: FloatArray,
                    att_T: FloatArray | None, q: FloatArray | None = None,
                    prove: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Broad phase: (N, P) bool pairs it cannot separate, and (N,) bool configurations proven
        in contact (by a self-pair grid; with ``prove`` also by the inner spheres).

        Level 1 compares the volumes' world AABBs; with ``prove``, the configurations with level-1
        survivors are tried with the inner spheres (a proof ends a configuration); level 2
        compares the survivors' slab boxes' AABBs, then runs the separating-axis test.
        """
        n = rot.shape[0]
        cand = np.zeros((n, len(pairs.a)), dtype=bool)
        sure = np.zeros(n, dtype=bool)
        if len(pairs.a) == 0:
            return cand, sure
        if pairs.grids:
            sure = self._apply_grids(pairs, q, cand)
        R, C, H = self._moving_boxes(model, fr, rot, pos, att_T)
        E = _mv(np.abs(R), H)  # boxes' world AABB half extents (N, B, 3)
        # level 1: the volumes' world AABBs (links: their overall box; attached objects: their box)
        lr = rot[:, fr.vol_owner]
        Cv = pos[:, fr.vol_owner] + _mv(lr, fr.vol_cen)
        Ev = _mv(np.abs(lr), fr.vol_half)
        nb = fr.n_link_boxes
        if fr.attached:
            Cv = np.concatenate([Cv, C[:, nb:]], 1)
            Ev = np.concatenate([Ev, E[:, nb:]], 1)
        Rs, Cs, Hs, Es = self._static_boxes(fr)
        level1 = []
        for table, static in ((pairs.mm, False), (pairs.ms, True)):
            va, vb = table[0], table[1]
            if not len(va):
                level1.append((np.zeros(0, dtype=int), np.zeros(0, dtype=int)))
                continue
            if static:
                gap = np.abs(Cv[:, va] - Cs[vb]) - Ev[:, va] - Es[vb]
            else:
                gap = np.abs(Cv[:, va] - Cv[:, vb]) - Ev[:, va] - Ev[:, vb]
            ni_, ki_ = np.nonzero((gap <= table[3][:, None]).all(-1))
            level1.append((ni_, ki_))
        if prove:
            c1 = cand.copy()
            for (ni, ki), table in zip(level1, (pairs.mm, pairs.ms), strict=True):
                c1[ni, table[2][ki]] = True
            rows = np.flatnonzero(c1.any(axis=1) & ~sure)
            if len(rows):
                sure[rows] = self._sure_contact(fr, pairs, rot[rows], pos[rows], c1[rows])
            if sure.any():
                level1 = [(ni[~sure[ni]], ki[~sure[ni]]) for ni, ki in level1]
        for (ni, ki), table, static in zip(level1, (pairs.mm, pairs.ms), (False, True), strict=True):
            if not len(ni):
                continue
            va, vb, pp, g, bxa, bxb, bxv = table
            ia, ib = bxa[ki], bxb[ki]  # (M, K)
            nn = ni[:, None]
            gk = g[ki][:, None, None]
            if static:
                gap2 = np.abs(C[nn, ia] - Cs[ib]) - E[nn, ia] - Es[ib]
            else:
                gap2 = np.abs(C[nn, ia] - C[nn, ib]) - E[nn, ia] - E[nn, ib]
            mi, ci = np.nonzero((gap2 <= gk).all(-1) & bxv[ki])
            if not len(mi):
                continue
            n2, a2, b2 = ni[mi], ia[mi, ci], ib[mi, ci]
            if static:
                ok = self._overlap(R[n2, a2], C[n2, a2], H[n2, a2] + g[ki[mi]][:, None], Rs[b2], Cs[b2], Hs[b2])
            else:
                ok = self._overlap(R[n2, a2], C[n2, a2], H[n2, a2] + g[ki[mi]][:, None],
                                   R[n2, b2], C[n2, b2], H[n2, b2])
            cand[n2[ok], pp[ki[mi[ok]]]] = True
        return cand, sure

    # ------------------------------------------------------------------ narrow phase
    @contextmanager
    def _hand_placed(self) -> Iterator[None]:
        """Park the floating hand far away again after a hand query."""
        try:
            yield
        finally:
            self._park_hand()

    def _set_robot(self, q: FloatArray, fingers: FloatArray) -> None:
        vals = [[float(v)] for v in q] + [[float(v)] for v in fingers]
        self._pb.resetJointStatesMultiDof(self._robot.body, self._joint_ids, vals, physicsClientId=self.cid)

    def _place_attached(self, att_T: FloatArray) -> None:
        for name in self._attached:
            o = self._objects[name]
            self._set_base(o.body, o.inertial, att_T @ o.rel)  # type: ignore[operator]

    def _hand_only_contact(self, pairs: _Pairs, q: FloatArray, f: FloatArray) -> bool:
        """Whether a self pair set by the hand joints alone is in contact with fingers ``f``.

        Exact (pybullet, at arm configuration ``q``: any gives the same answer), memoised per
        finger vector on ``pairs``. Leaves the robot at ``(q, f)``.
        """
        key = tuple(float(v) for v in f)
        hit = pairs.hand_memo.get(key)
        if hit is None:
            self._set_robot(q, f)
            cand = np.zeros(len(pairs.a), dtype=bool)
            cand[pairs.hand_only] = True
            hit = self._first_contact(pairs, cand) >= 0
            pairs.hand_memo[key] = hit
        return hit

    def _first_contact(self, pairs: _Pairs, cand: np.ndarray) -> int:
        """Index of the first candidate pair in contact, or -1."""
        gcp = self._pb.getClosestPoints
        cid = self.cid
        for p in np.flatnonzero(cand):
            ba, bb, thr, kw = pairs.calls[p]
            pts = gcp(ba, bb, thr, physicsClientId=cid, **kw)
            if pts and any(pt[8] < thr for pt in pts):
                return int(p)
        return -1

    # ------------------------------------------------------------------ queries
    def valid(self, q: FloatArray, ctx: CollisionContext | None = None,
              fingers: Sequence[float] | None = None) -> Any:
        """Whether configuration(s) are collision-free under ``ctx``.

        Args:
            q: (dof,) or (N, dof) arm joint positions (rad), ``robot.arm_joints`` order.
            ctx: Allowed pairs and padding; default: nothing allowed, ``robot.default_padding``.
            fingers: Finger joint positions (``hand_joints`` order); default :attr:`fingers`.

        Returns:
            ``bool`` for q (dof,), a bool array (N,) for q (N, dof).
        """
        qa = self._check_q(q)
        ctx = ctx or CollisionContext()
        f = self._check_fingers(fingers)
        single = qa.ndim == 1
        Q = qa.reshape(1, -1) if single else qa
        out = np.ones(len(Q), dtype=bool)
        if len(Q):
            self._last_q = Q[-1].copy()
        if ctx.ignore_all or len(Q) == 0:
            return bool(out[0]) if single else out
        pairs = self._pairs("arm", ctx)
        fr = self._frame("arm")
        ho = pairs.hand_only
        if len(ho) and self._hand_only_contact(pairs, Q[0], f):
            out[:] = False
            return bool(out[0]) if single else out
        if self.compiled:
            res = self._kernel_batch(Q, f, pairs, fr, stop=False)
            return bool(res[0]) if single else res
        if single:
            return self._valid_one(qa, f, pairs, fr)
        for s in range(0, len(Q), CHUNK):
            Qc = Q[s:s + CHUNK]
            rot, pos = self._robot_fk(Qc, f)
            out[s:s + len(Qc)] = self._batch(Qc, rot, pos, f, pairs, fr, proof=False, stop=False)
        return bool(out[0]) if single else out

    def motion_free(self, Q: FloatArray, ctx: CollisionContext | None = None,
                    fingers: Sequence[float] | None = None, coarse: int = 8) -> bool:
        """Whether every configuration of ``Q`` (N, dof) is collision-free: ``valid(Q).all()``.

        For motion checks: stops at the first contact found. The first ``coarse`` rows are
        checked first (with the inner-sphere proofs of :meth:`_contact_proof` before the broad
        phase), then the rest; give ``Q`` in the order it should be tried (e.g. a few
        configurations spread over the motion first).
        """
        qa = self._check_q(Q)
        if qa.ndim != 2:
            raise ServiceError(f"motion_free() takes configurations (N, {self._dof}), got {qa.shape}")
        ctx = ctx or CollisionContext()
        f = self._check_fingers(fingers)
        if len(qa):
            self._last_q = qa[-1].copy()
        if ctx.ignore_all or len(qa) == 0:
            return True
        pairs = self._pairs("arm", ctx)
        fr = self._frame("arm")
        if len(pairs.hand_only) and self._hand_only_contact(pairs, qa[0], f):
            return False
        if self.compiled:
            return bool(self._kernel_batch(qa, f, pairs, fr, stop=True).all())
        for s in range(0, len(qa), CHUNK):
            Qc = qa[s:s + CHUNK]
            rot, pos = self._robot_fk(Qc, f)
            for part in (slice(0, coarse), slice(coarse, len(Qc))) if s == 0 else (slice(0, len(Qc)),):
                if part.start >= len(Qc):
                    continue
                if not self._batch(Qc[part], rot[part], pos[part], f, pairs, fr, proof=part.start == 0,
                                   stop=True).all():
                    return False
        return True

    def _batch(self, Qc: FloatArray, rot: FloatArray, pos: FloatArray, f: FloatArray, pairs: _Pairs, fr: _Frame,
               proof: bool, stop: bool) -> np.ndarray:
        """(N,) validity of configurations ``Qc`` with link frames ``rot``/``pos`` (hand-only
        pairs already decided free). ``proof``: try :meth:`_contact_proof` first; ``stop``: return
        at the first contact (the rest of the answer is then meaningless)."""
        out = np.ones(len(Qc), dtype=bool)
        rows = np.arange(len(Qc))
        qf = np.concatenate([Qc, np.broadcast_to(f, (len(Qc), len(f)))], axis=1)
        if proof and pairs.proof is not None:
            coll = self._contact_proof(fr, pairs, rot, pos)
            if coll.any():
                out[coll] = False
                if stop:
                    return out
                rest = ~coll
                if not rest.any():
                    return out
                Qc, rot, pos, qf, rows = Qc[rest], rot[rest], pos[rest], qf[rest], rows[rest]
        att_T = None
        if fr.attached:
            kat = self._robot.by_name[self.robot.hand.attach_link]
            att_T = np.zeros((len(Qc), 4, 4))
            att_T[:, :3, :3], att_T[:, :3, 3], att_T[:, 3, 3] = rot[:, kat], pos[:, kat], 1.0
        # with ``stop`` the first contact ends the query: proving contacts of the other rows is wasted
        cand, surely = self._candidates(self._robot, fr, pairs, rot, pos, att_T, qf, prove=not stop)
        ho = pairs.hand_only
        if len(ho):  # decided by the caller for these fingers: free
            cand[:, ho] = False
        out[rows[surely]] = False
        if stop and surely.any():
            return out
        need = np.flatnonzero(cand.any(axis=1) & ~surely)
        out[rows[self._narrow(Qc, f, pairs, fr, need, cand, stop, att_T)]] = False
        return out

    def _kernel_tables(self, fr: _Frame, pairs: _Pairs, kind: str = "arm") -> tuple[Any, ...]:
        """The arguments of :func:`collision_kernel.classify` that depend on the context and the
        scene's objects (not on the static objects' poses), cached on ``pairs``. For the floating
        hand (``kind`` "hand") the base pose in the tables is a placeholder: each query sets it."""
        rel_key = tuple(self._objects[n].rel.tobytes() for n in fr.attached)  # type: ignore[union-attr]
        if pairs.kernel is not None and pairs.kernel_rel == rel_key:
            return pairs.kernel
        model = self._robot if kind == "arm" else self._hand
        cols = self._cols if kind == "arm" else self._hand_cols
        base = self._base if kind == "arm" else np.eye(4)
        kin = (np.ascontiguousarray(base, dtype=float), *model.tree.kernel_tables(), np.asarray(cols, dtype=np.int64),
               len(model.movable))
        # moving boxes and volumes: links' boxes (axis-aligned in their link), then attached objects'
        nb, nl = fr.n_link_boxes, len(fr.link_keys)
        k_att = model.by_name[self.robot.hand.attach_link]
        b_own, b_R, b_c = list(fr.box_owner[:nb]), [np.eye(3)] * nb, list(fr.box_cen[:nb])
        v_own, v_R, v_c, v_h = list(fr.vol_owner), [np.eye(3)] * nl, list(fr.vol_cen), list(fr.vol_half)
        for i, name in enumerate(fr.attached):
            o = self._objects[name]
            assert o.rel is not None
            R, c = o.rel[:3, :3] @ o.box.rot, o.rel[:3, :3] @ o.box.center + o.rel[:3, 3]
            b_own.append(k_att)
            b_R.append(R)
            b_c.append(c)
            v_own.append(k_att)
            v_R.append(R)
            v_c.append(c)
            v_h.append(fr.box_half[nb + i])
        moving = (np.array(b_own, dtype=np.int64), np.array(b_R, dtype=float).reshape(-1, 3, 3),
                  np.array(b_c, dtype=float).reshape(-1, 3), np.ascontiguousarray(fr.box_half, dtype=float),
                  np.array(v_own, dtype=np.int64), np.array(v_R, dtype=float).reshape(-1, 3, 3),
                  np.array(v_c, dtype=float).reshape(-1, 3), np.array(v_h, dtype=float).reshape(-1, 3))
        P = len(pairs.a)
        spheres = (fr.sph_owner.astype(np.int64), np.ascontiguousarray(fr.sph_cen, dtype=float).reshape(-1, 3))
        skip = np.zeros(P, dtype=bool)
        skip[pairs.hand_only] = True
        width = max([t[4].shape[1] for t in (pairs.mm, pairs.ms) if t] or [1])
        combo_a = np.zeros((P, width), dtype=np.int64)
        combo_b = np.zeros((P, width), dtype=np.int64)
        combo_n = np.zeros(P, dtype=np.int64)
        for table in (pairs.mm, pairs.ms):
            if not table:
                continue
            _, _, rows, _, bxa, bxb, bxv = table
            for r, p in enumerate(rows):
                m = int(bxv[r].sum())
                combo_n[p] = m
                combo_a[p, :m], combo_b[p, :m] = bxa[r, :m], bxb[r, :m]
        grid_of = np.full(P, -1, dtype=np.int64)
        if pairs.grid_flat:
            gp, gj, glo, gw, gdim, goff, flat = pairs.grid_flat
            grid_of[gp] = np.arange(len(gp))
            grids = (gj.astype(np.int64).reshape(-1, 2), glo.astype(float).reshape(-1, 2),
                     gw.astype(float).reshape(-1, 2), gdim.astype(np.int64).reshape(-1, 2), goff.astype(np.int64),
                     flat.astype(np.int8))
        else:
            grids = (np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2)), np.ones((0, 2)),
                     np.ones((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int8))
        sk, sa, sb, st = pairs.sure if pairs.sure else (np.full(P, -1), np.zeros((P, 1)), np.zeros((P, 1)),
                                                         np.full((P, 1), -1.0))
        pair_tables = (pairs.a.astype(np.int64), pairs.b.astype(np.int64), nl + len(fr.attached),
                       (pairs.thr + BROAD_PHASE_MARGIN).astype(float), skip, combo_a, combo_b, combo_n,
                       grid_of, *grids, fr.hull_off, fr.hull_pts, HULL_MARGIN - BROAD_PHASE_MARGIN,
                       np.asarray(sk, dtype=np.int64), np.asarray(sa, dtype=np.int64),
                       np.asarray(sb, dtype=np.int64), np.asarray(st, dtype=float))
        pairs.kernel = (kin, moving, spheres, pair_tables)
        pairs.kernel_rel = rel_key
        return pairs.kernel

    def motion_checker(self, ctx: CollisionContext | None = None,
                       fingers: Sequence[float] | None = None) -> Callable[..., bool]:
        """:meth:`motion_free` bound to one context and finger vector, for a planner's many edge
        checks: ``checker(Q)`` (extra arguments are ignored) answers like
        ``motion_free(Q, ctx, fingers)`` with the pair tables resolved once. It stays correct
        when the scene changes (it then takes the general path).
        """
        ctx = ctx or CollisionContext()
        f = self._check_fingers(fingers)
        if ctx.ignore_all:
            return lambda Q, *_: True
        if not self.compiled:
            return lambda Q, *_: self.motion_free(Q, ctx, fingers)
        from bt_manip.services import collision_kernel as ck

        pairs = self._pairs("arm", ctx)
        fr = self._frame("arm")
        if len(pairs.hand_only) and self._hand_only_contact(pairs, self._last_q, f):
            return lambda Q, *_: False
        version = self._version
        args = self._kernel_args(fr, pairs)
        caches = (self._static_cache, self._shape_cache)
        classify: Any = ck.classify
        contact, undecided = ck.CONTACT, ck.UNDECIDED

        def check(Q: FloatArray, *_: Any) -> bool:
            if self._version != version or self._static_cache is not caches[0] or self._shape_cache is not caches[1]:
                return self.motion_free(Q, ctx, fingers)  # the scene changed since
            status, cand, worst = classify(Q, f, True, *args)
            if worst == contact:
                return False
            return worst != undecided or not self._narrow(Q, f, pairs, fr, np.flatnonzero(status == undecided),
                                                          cand, True)

        return check

    def _kernel_args(self, fr: _Frame, pairs: _Pairs, kind: str = "arm",
                     base: FloatArray | None = None) -> tuple[Any, ...]:
        """The arguments of :func:`collision_kernel.classify` after ``Q, fingers, stop``: the
        cached tables of ``pairs`` and the static objects' current boxes and shapes; ``base``
        replaces the tables' base pose (the floating hand's, per query)."""
        kin, moving, spheres, pair_tables = self._kernel_tables(fr, pairs, kind)
        if base is not None:
            kin = (np.ascontiguousarray(base, dtype=float), *kin[1:])
        return (*kin, *moving, *self._static_boxes(fr), *self._static_shapes(fr), *spheres, *pair_tables)

    def _narrow(self, Q: FloatArray, f: FloatArray, pairs: _Pairs, fr: _Frame, rows: np.ndarray,
                cand: np.ndarray, stop: bool, att_T: FloatArray | None = None) -> list[int]:
        """The narrow phase: pybullet asked about the candidate pairs ``cand[i]`` of the arm
        configurations ``Q[i]``, i in ``rows``; returns the rows in contact (with ``stop``: the
        first one only). ``att_T`` (N, 4, 4): attach_link frames of ``Q`` (else computed when an
        attached object's pair is asked about)."""
        kat = self._robot.by_name[self.robot.hand.attach_link]
        hits: list[int] = []
        for i in rows:
            self._set_robot(Q[i], f)
            if fr.attached and pairs.uses_attached[cand[i]].any():
                if att_T is None:
                    rot, pos = self._robot_fk(Q[i:i + 1], f)
                    T = np.eye(4)
                    T[:3, :3], T[:3, 3] = rot[0, kat], pos[0, kat]
                else:
                    T = att_T[i]
                self._place_attached(T)
            if self._first_contact(pairs, cand[i]) >= 0:
                hits.append(int(i))
                if stop:
                    break
        return hits

    def _kernel_batch(self, Q: FloatArray, f: FloatArray, pairs: _Pairs, fr: _Frame, stop: bool) -> np.ndarray:
        """(N,) validity of arm configurations ``Q`` by :func:`collision_kernel.classify`, then
        pybullet for the pairs it leaves undecided (hand-only pairs already decided free).
        ``stop``: return at the first contact (the rest of the answer is then meaningless)."""
        from bt_manip.services import collision_kernel as ck

        classify: Any = ck.classify
        status, cand, _ = classify(np.ascontiguousarray(Q, dtype=float), np.asarray(f, dtype=float), stop,
                                   *self._kernel_args(fr, pairs))
        out = status != ck.CONTACT
        if stop and not out.all():
            return out
        out[self._narrow(Q, f, pairs, fr, np.flatnonzero(status == ck.UNDECIDED), cand, stop)] = False
        return out

    def _valid_one(self, q: FloatArray, f: FloatArray, pairs: _Pairs, fr: _Frame) -> bool:
        """One configuration, with pybullet doing the kinematics (numpy's per-call overhead
        dominates for one configuration): set the joints, read the links' world AABBs, keep the
        pairs whose padded AABBs overlap (grid pairs: the grid's verdict), ask pybullet about those.
        The same answer as the batched path (both exact; tested).
        """
        if len(pairs.a) == 0:
            return True
        pb, cid = self._pb, self.cid
        cand = np.zeros(len(pairs.a), dtype=bool)
        if pairs.grids:
            c1 = cand[None]
            if self._apply_grids(pairs, np.concatenate([q, f])[None], c1)[0]:
                return False
            cand = c1[0]
        self._set_robot(q, f)
        body = self._robot.body
        model = self._robot
        boxes = [pb.getAABB(body, model.links[k].index, physicsClientId=cid) for k in fr.link_keys]
        if fr.attached:
            st_ = pb.getLinkState(body, model.links[model.by_name[self.robot.hand.attach_link]].index,
                                  computeForwardKinematics=1, physicsClientId=cid)
            T = Pose.of(st_[4], st_[5]).matrix()
            self._place_attached(T)
            boxes += [pb.getAABB(self._objects[n].body, -1, physicsClientId=cid) for n in fr.attached]
        boxes += self._static_aabbs(fr)
        lohi = np.array(boxes)  # (V, 2, 3)
        lo, hi = lohi[:, 0], lohi[:, 1]
        a, b = pairs.a, pairs.b
        g = (pairs.thr + BROAD_PHASE_MARGIN)[:, None]
        over = ((lo[a] - g <= hi[b]) & (lo[b] - g <= hi[a])).all(-1)
        for p_, _ in pairs.grids:
            over[p_] = False
        cand |= over
        if len(pairs.hand_only):  # decided by valid() for these fingers: free
            cand[pairs.hand_only] = False
        return self._first_contact(pairs, cand) < 0

    def _static_aabbs(self, fr: _Frame) -> list[Any]:
        """pybullet's world AABBs of the static objects (cached per scene version and move)."""
        c = self._aabb_cache
        if c is not None and c[0] == self._version:
            return c[1]
        out = []
        for name in fr.static:
            body = self._objects[name].body
            n = self._pb.getNumJoints(body, physicsClientId=self.cid)
            los, his = [], []
            for li in range(-1, n):
                lo_, hi_ = self._pb.getAABB(body, li, physicsClientId=self.cid)
                los.append(lo_)
                his.append(hi_)
            out.append((tuple(np.min(los, axis=0)), tuple(np.max(his, axis=0))))
        self._aabb_cache = (self._version, out)
        return out

    def hand_valid(self, hand_pose: Pose, fingers: Sequence[float], ctx: CollisionContext | None = None) -> bool:
        """The floating hand alone (attach_link and the links below it), no arm, collision-free?

        Args:
            hand_pose: ``hand_frame`` in ``robot_frame``.
            fingers: Finger joint positions (``hand_joints`` order, m).
            ctx: Allowed pairs and padding (per hand link); attached objects move with the hand.
        """
        return bool(self.hand_valid_many([hand_pose], fingers, ctx)[0])

    def hand_valid_many(self, hand_poses: Sequence[Pose], fingers: Sequence[float],
                        ctx: CollisionContext | None = None,
                        contacts: dict[int, list[Contact]] | None = None) -> np.ndarray:
        """:meth:`hand_valid` of N hand poses (one finger vector and context): (N,) bool.

        The broad phase and the contact proofs of every pose run in one compiled call
        (:func:`collision_kernel.classify_bases`); pybullet is asked about the pairs it leaves
        undecided, pose by pose. With ``contacts`` (a dict), the rejected poses' contacts (as
        :meth:`hand_contacts` gives them) are put there under their index, from the same pass:
        the narrow phase of a rejected pose asks its remaining candidate pairs too, and the poses
        rejected by a proof get their candidate pairs from one more compiled call without proofs.
        """
        ctx = ctx or CollisionContext()
        f = self._check_fingers(fingers)
        n = len(hand_poses)
        ok = np.ones(n, dtype=bool)
        if ctx.ignore_all or not n:
            return ok
        T_att = self._T_world_rf @ np.stack([p.matrix() for p in hand_poses]) @ self._T_hf_att
        pairs = self._pairs("hand", ctx)
        fr = self._frame("hand")
        proven = np.zeros(0, dtype=int)
        if self.compiled and len(self._hand_cols) == self._nh:
            from bt_manip.services import collision_kernel as ck

            args = self._kernel_args(fr, pairs, "hand")[1:]
            status, cand = ck.classify_bases(T_att, np.asarray(f, dtype=float), *args)
            ok = np.asarray(status == ck.FREE)
            todo = np.flatnonzero(status == ck.UNDECIDED)
            proven = np.flatnonzero(status == ck.CONTACT)
            if contacts is not None and len(proven):
                no_proofs = list(args)
                no_proofs[-4] = np.full_like(args[-4], -1)  # every pair that may touch, unproven
                cand[proven] = ck.classify_bases(T_att[proven], np.asarray(f, dtype=float), *no_proofs)[1]
                todo = np.sort(np.concatenate([todo, proven]))
        else:
            qj = np.zeros((1, len(self._hand.movable)))
            qj[0, self._hand_cols] = f
            cand = np.zeros((n, len(pairs.a)), dtype=bool)
            for i in range(n):
                rot, pos = self._hand.fk(T_att[i], qj)
                cand[i] = self._candidates(self._hand, fr, pairs, rot, pos, T_att[i][None] if fr.attached else None)[0][0]
            ok = np.asarray(~cand.any(axis=1))
            todo = np.flatnonzero(~ok)
        if not len(todo):
            return ok
        by_proof = set(proven.tolist())
        with self._hand_placed():  # the fingers set once: every pose of the batch has them
            self._pb.resetJointStatesMultiDof(self._hand_body, self._hand_joint_ids, [[float(v)] for v in f],
                                              physicsClientId=self.cid)
            for i in todo.tolist():
                self._set_base(self._hand_body, self._hand.inertial, T_att[i])
                if fr.attached and pairs.uses_attached[cand[i]].any():
                    self._place_attached(T_att[i])
                if contacts is None:
                    ok[i] = self._first_contact(pairs, cand[i]) < 0
                    continue
                found = self._pair_contacts(pairs, cand[i])
                ok[i] = not found and i not in by_proof
                if not ok[i]:
                    contacts[i] = found
        return ok

    def _pair_contacts(self, pairs: _Pairs, cand: np.ndarray) -> list[Contact]:
        """pybullet's contacts of the candidate pairs ``cand`` (P,) as the bodies stand: one per
        pair below its padding, with its closest distance (m), closest first."""
        gcp = self._pb.getClosestPoints
        found: list[Contact] = []
        for p in np.flatnonzero(cand).tolist():
            ba, bb, thr, kw = pairs.calls[p]
            ds = [pt[8] for pt in gcp(ba, bb, thr, physicsClientId=self.cid, **kw) or () if pt[8] < thr]
            if ds:
                found.append(Contact(pairs.names[p][0], pairs.names[p][1], float(min(ds))))
        found.sort(key=lambda c: c.distance)
        return found

    def contacts(self, q: FloatArray, ctx: CollisionContext | None = None,
                 fingers: Sequence[float] | None = None) -> list[Contact]:
        """The disallowed contacts at q (dof,): one per pair, its closest distance (m, < padding).

        The distance is the true distance (negative = penetration); a pair is reported when it
        is below the pair's padding. Sorted by distance.
        """
        qa = self._check_q(q)
        if qa.ndim != 1:
            raise ServiceError(f"contacts() takes one configuration ({self._dof},), got {qa.shape}")
        ctx = ctx or CollisionContext()
        f = self._check_fingers(fingers)
        self._last_q = qa.copy()
        if ctx.ignore_all:
            return []
        pairs = self._pairs("arm", ctx)
        fr = self._frame("arm")
        rot, pos = self._robot_fk(qa[None], f)
        kat = self._robot.by_name[self.robot.hand.attach_link]
        att_T = None
        if fr.attached:
            att_T = np.eye(4)[None].copy()
            att_T[0, :3, :3], att_T[0, :3, 3] = rot[0, kat], pos[0, kat]
        cand = self._candidates(self._robot, fr, pairs, rot, pos, att_T, np.concatenate([qa, f])[None])[0][0]
        out: list[Contact] = []
        if not cand.any():
            return out
        self._set_robot(qa, f)
        if att_T is not None:
            self._place_attached(att_T[0])
        return self._pair_contacts(pairs, cand)

    def hand_contacts(self, hand_pose: Pose, fingers: Sequence[float],
                      ctx: CollisionContext | None = None) -> list[Contact]:
        """The disallowed contacts of the floating hand (as :meth:`hand_valid` checks it): one per
        pair below its padding, with its true distance (m, negative = penetration), closest first.

        The pairs the broad phase (link and object boxes) leaves are asked: for explaining a
        rejection, not for testing.
        """
        return self.hand_contacts_many([(hand_pose, fingers, ctx)])[0]

    def hand_contacts_many(self, queries: Sequence[tuple[Pose, Sequence[float], CollisionContext | None]],
                           ) -> list[list[Contact]]:
        """:meth:`hand_contacts` of several (hand pose, fingers, context) queries, the hand parked
        once after the last."""
        out: list[list[Contact]] = []
        no_proofs: dict[int, np.ndarray] = {}
        with self._hand_placed():
            for hand_pose, fingers, ctx in queries:
                ctx = ctx or CollisionContext()
                f = self._check_fingers(fingers)
                found: list[Contact] = []
                out.append(found)
                if ctx.ignore_all:
                    continue
                T_att = self._T_world_rf @ hand_pose.matrix() @ self._T_hf_att
                pairs = self._pairs("hand", ctx)
                fr = self._frame("hand")
                if self.compiled and len(self._hand_cols) == self._nh:
                    from bt_manip.services import collision_kernel as ck

                    args = list(self._kernel_args(fr, pairs, "hand", base=T_att))
                    if id(pairs) not in no_proofs:
                        no_proofs[id(pairs)] = np.full_like(args[-4], -1)
                    args[-4] = no_proofs[id(pairs)]  # no inner-sphere proofs: every pair that may touch
                    classify: Any = ck.classify
                    cand = classify(np.zeros((1, 0)), np.asarray(f, dtype=float), False, *args)[1][0]
                else:
                    cand = np.ones(len(pairs.a), dtype=bool)
                if not cand.any():
                    continue
                self._set_base(self._hand_body, self._hand.inertial, T_att)
                self._pb.resetJointStatesMultiDof(self._hand_body, self._hand_joint_ids, [[v] for v in f.tolist()],
                                                  physicsClientId=self.cid)
                if fr.attached:
                    self._place_attached(T_att)
                found.extend(self._pair_contacts(pairs, cand))
        return out

    # ------------------------------------------------------------------ reference and helpers
    def valid_reference(self, q: FloatArray, ctx: CollisionContext | None = None,
                        fingers: Sequence[float] | None = None) -> bool:
        """The same answer as :meth:`valid` for one q, without the broad phase (every pair asked).

        Slow; for tests and for checking a replacement checker.
        """
        qa = self._check_q(q).reshape(-1)
        ctx = ctx or CollisionContext()
        f = self._check_fingers(fingers)
        if ctx.ignore_all:
            return True
        pairs = self._pairs("arm", ctx)
        self._set_robot(qa, f)
        if self._attached:
            self._place_attached(self._attach_matrix(qa))
        return self._first_contact(pairs, np.ones(len(pairs.a), dtype=bool)) < 0

    def link_poses(self, q: FloatArray, fingers: Sequence[float] | None = None) -> dict[str, Pose]:
        """World poses of every robot link's URDF frame at q (dof,) (this scene's own FK)."""
        qa = self._check_q(q).reshape(1, -1)
        rot, pos = self._robot_fk(qa, self._check_fingers(fingers))
        out = {}
        for k, lk in enumerate(self._robot.links):
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = rot[0, k], pos[0, k]
            out[lk.name] = Pose.from_matrix(T)
        return out


def approach_context(robot: RobotModel, target: str, support: str | None = None, allow_support: bool = False,
                     base: CollisionContext | None = None) -> CollisionContext:
    """The context of an approach (pregrasp -> grasp): the original's rules.

    The target may touch every ``hand_touch_links`` link, the support surface too when
    ``allow_support``; the fingertip links are unpadded.
    """
    base = base or CollisionContext()
    pairs = [(target, link) for link in robot.hand.hand_touch_links]
    if allow_support and support:
        pairs += [(support, link) for link in robot.hand.hand_touch_links]
    pads = dict(base.link_padding)
    pads.update({link: 0.0 for link in robot.hand.hand_fingertip_links})
    return CollisionContext(base.allowed | frozenset(pairs), base.default_padding, tuple(sorted(pads.items())),
                            base.attached_padding, base.ignore_all)


def lift_context(robot: RobotModel, target: str, support: str | None = None,
                 base: CollisionContext | None = None) -> CollisionContext:
    """The context of a lift with ``target`` attached: it may touch the hand and the support."""
    ctx = approach_context(robot, target, support, allow_support=True, base=base)
    if support:
        ctx = ctx.with_allowed((target, support))
    return ctx
