"""Grasp planning for unknown objects: the cluster planner (after the PR2's point-cluster planner).

:class:`ClusterGraspPlanner` turns a segmented point cluster into an ordered list of
:class:`~bt_manip.msgs.Grasp` candidates:

1. A z-up bounding box of the cloud (:func:`fit_bounding_box`): outliers trimmed along each axis,
   yaw by PCA of the horizontal coordinates (refined by a minimum-area search, which settles the
   yaw of nearly square footprints), bounds from the 0.5 / 99.5 percentiles along each axis and z
   (sensor noise does not inflate the box). The table top is taken to be at the lowest point, or
   at ``support_z`` when the caller knows the support's height and the cluster's lowest point is
   above it by at most :data:`RESTING_GAP` (a cluster seen only from above, its sides hidden by a
   wall or a taller neighbour: the object is taken to stand on the support, as perception's
   collision box does).
2. Candidates: overhead grasps (approach straight down) closing across each horizontal box axis,
   at several offsets along the other axis of long objects; side grasps (approach horizontal, from
   the robot's side, within ``side_cone`` of the direction from the robot base to the object)
   closing horizontally or vertically, for objects taller than ``side_min_height``; overhead
   grasps centred on the highest region of the cloud. Each closing direction with both signs (the
   hand's yaw and yaw + pi).
3. Every candidate slides along its approach as deep as the palm allows (the palm face stays
   ``palm_clearance`` short of the cloud and, for side grasps, of the box's near face, which the
   camera may not see), but no deeper than the box centre (side grasps) or the lowest height that
   keeps the fingertips above the table (overhead grasps). It is then scored
   against the cloud in one vectorised pass: points between the finger pads, centring between the
   fingers, margin left in the opening, balance about the object's centre, alignment of the
   closing axis with a box axis, depth of the object between the fingers. Candidates whose
   finger slab holds points outside the opening (the object does not fit, or the open fingers
   would sweep through it on the approach) are dropped; so are candidates with next to nothing
   between the fingers. A side grasp's finger slab reaches on to the box's far face (the object
   is taken to fill its box along the approach). ``success_probability`` is the weighted score
   times a small preference per kind and wrist orientation, in (0, 1].

The hand's geometry comes from the robot description: the opening, pad width and finger depth
from ``config/<robot>.yaml``'s ``gripper``; the approach axis from ``hand.hand_approach_direction``;
the closing axis (the first finger joint's axis), the fingertip reach and the palm's extent from
the URDF (joints, links and their collision meshes), see :class:`HandGeometry`.

Frames: the cluster's points and every pose are in the robot's ``robot_frame`` (z up, the robot
base at the origin); lengths in metres.
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.geometry import FloatArray, Pose, matrix_to_quat, quat_to_matrix, rot_x, rot_y, rot_z
from bt_manip.msgs import CollisionObject, Grasp, GraspableObject, GripperTranslation, JointState
from bt_manip.robot import RobotModel

log = logging.getLogger(__name__)

#: Candidate kinds (index into the per-kind prior of :class:`ClusterGraspPlanner`).
OVERHEAD, SIDE, HIGH_POINT = 0, 1, 2
KIND_NAMES = ("overhead", "side", "high_point")


#: A cluster whose lowest point is at most this high (m) above a known support is taken to stand on it.
RESTING_GAP = 0.25

#: Overhead closing directions tried on a round footprint (over half a turn: this many / 2).
ROUND_YAWS = 12
#: The same with surroundings near the target (every 10 degrees: one closes parallel to a slot).
ROUND_YAWS_TIGHT = 36
#: Offsets (m) between overhead grasps along the axis across the closing one, with surroundings
#: near (else the pad width): the hand centred in a gap that is not centred on the target.
TIGHT_OFFSET_STEP = 0.006
#: Leans (rad) about the hand's other axis, the approach tilted towards the closing axis, with
#: surroundings near: the wrist moves along a slot, past the end of a taller neighbour.
TIGHT_LEANS = (math.radians(15.0), math.radians(30.0))
#: Prior penalty of those leans: their pads meet an upright object's sides at the lean's angle
#: (closing turns a box in the hand), so they rank after every other candidate that clears.
LEAN_PENALTY = 0.15
#: A candidate whose body (:attr:`HandGeometry.body`) clears the surroundings by less than this
#: (m) ranks after the ones that clear them.
BODY_CLEARANCE = 0.002


# --------------------------------------------------------------------------- bounding box
@dataclass(frozen=True)
class ClusterBox:
    """A z-up bounding box of a point cluster (robot_frame).

    Attributes:
        center: (3,) box centre (x, y at the footprint's centre, z half-way up).
        yaw: Angle (rad) of ``axes[0]`` about z, in (-pi/2, pi/2].
        axes: (2, 3) the horizontal box axes as unit vectors; ``axes[0]`` is the major one.
        extents: (2,) full extents along ``axes`` (m).
        z_min: Lowest point (m): the table top is taken to be here.
        z_max: Highest point (m).
        num_points: Points left after trimming.
        num_trimmed: Points dropped as outliers.
        area_ratio: Largest over smallest footprint area of the yaw-rotated bounding rectangles:
            about 1 for a round footprint, at least 2 for a rectangle.
    """

    center: FloatArray
    yaw: float
    axes: FloatArray
    extents: FloatArray
    z_min: float
    z_max: float
    num_points: int
    num_trimmed: int
    area_ratio: float = 2.0

    @property
    def height(self) -> float:
        """Box height (m)."""
        return self.z_max - self.z_min

    @property
    def is_round(self) -> bool:
        """Whether the footprint looks round (no preferred closing direction)."""
        return self.area_ratio < 1.3


def _percentiles(v: FloatArray, pcts: tuple[float, float]) -> FloatArray:
    """Nearest-rank percentiles of ``v`` (N,) or (N, K) along axis 0: (2,) or (2, K). Cheaper than np.percentile."""
    srt = np.sort(v, axis=0)
    n = len(srt)
    idx = [min(n - 1, max(0, int(round(p / 100.0 * (n - 1))))) for p in pcts]
    return srt[idx]


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product of two 3-vectors (np.cross is slow for single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _trim_mask(v: FloatArray, lo_pct: float, hi_pct: float, rel: float, abs_margin: float) -> np.ndarray:
    """Inliers of a 1-D sample: within the percentile range widened by ``rel`` x range + ``abs_margin``.

    The percentiles come from a stride subsample of at most ~2,000 values (plenty for 2/98 %).
    """
    lo, hi = _percentiles(v[:: max(1, len(v) // 2000)], (lo_pct, hi_pct))
    pad = rel * (hi - lo) + abs_margin
    return (v >= lo - pad) & (v <= hi + pad)


def fit_bounding_box(points: FloatArray, trim_percentile: float = 2.0, trim_margin: float = 0.005,
                     max_fit_points: int = 600, bound_percentile: float = 0.5) -> ClusterBox:
    """The z-up bounding box of a cluster, with outliers trimmed.

    Trimming: along x, y and z (then again along the box axes) a point is an outlier when it lies
    beyond the [p, 100 - p] percentile range widened by 5 % of that range plus ``trim_margin``:
    far stray points go, the true edges (within a few percent of the percentiles) stay.

    Yaw: PCA of the trimmed horizontal coordinates, then compared against a minimum-area search
    over yaws (3 degree grid, refined to 0.25 degree) on at most ``max_fit_points`` points; the
    minimum-area yaw wins when its footprint is more than 2 % smaller (nearly square footprints,
    where PCA is undetermined).

    Bounds: the [b, 100 - b] percentiles of the inliers along each box axis and z, so that sensor
    noise does not inflate the box by its extreme values.

    Args:
        points: (N, 3) points in robot_frame (z up), N >= 3.
        trim_percentile: p above (percent).
        trim_margin: Absolute widening of the inlier range (m).
        max_fit_points: Subsample size for the yaw search (deterministic stride).
        bound_percentile: b above (percent).

    Raises:
        ServiceError: fewer than 3 points, or not of shape (N, 3).
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 3:
        raise ServiceError(f"fit_bounding_box needs points of shape (N >= 3, 3), got {p.shape}")
    lo_pct, hi_pct = trim_percentile, 100.0 - trim_percentile
    keep = np.ones(len(p), dtype=bool)
    for k in range(3):
        keep &= _trim_mask(p[:, k], lo_pct, hi_pct, 0.05, trim_margin)
    q = p[keep]
    xy = q[:, :2]
    mean = xy.mean(axis=0)
    cov = np.cov((xy - mean).T) if len(xy) > 1 else np.eye(2)
    w, v = np.linalg.eigh(cov)
    major = v[:, int(np.argmax(w))]
    yaw = math.atan2(major[1], major[0])

    # minimum-area refinement on a subsample
    sub = xy[:: max(1, len(xy) // max_fit_points)] - mean

    def areas(angles: FloatArray) -> FloatArray:
        c, s = np.cos(angles), np.sin(angles)
        u = sub @ np.stack([c, s])     # (n, A) coordinate along the axis at angle
        t = sub @ np.stack([-s, c])
        return (u.max(0) - u.min(0)) * (t.max(0) - t.min(0))

    grid = np.deg2rad(np.arange(0.0, 90.0, 3.0))
    ga = areas(grid)
    area_ratio = float(ga.max() / max(float(ga.min()), 1e-12))
    best = float(grid[int(np.argmin(ga))])
    fine = best + np.deg2rad(np.arange(-3.0, 3.01, 0.25))
    fa = areas(fine)
    best = float(fine[int(np.argmin(fa))])
    if float(fa.min()) < 0.98 * float(areas(np.array([yaw]))[0]):
        yaw = best

    def axes_of(a: float) -> FloatArray:
        return np.array([[math.cos(a), math.sin(a), 0.0], [-math.sin(a), math.cos(a), 0.0]])

    ax = axes_of(yaw)
    uv = q[:, :2] @ ax[:, :2].T
    keep2 = (_trim_mask(uv[:, 0], lo_pct, hi_pct, 0.05, trim_margin)
             & _trim_mask(uv[:, 1], lo_pct, hi_pct, 0.05, trim_margin))
    q, uv = q[keep2], uv[keep2]
    bp = (bound_percentile, 100.0 - bound_percentile)
    lo, hi = _percentiles(uv, bp)
    ext = hi - lo
    if ext[1] > ext[0]:  # axes[0] is the major axis
        yaw += math.pi / 2
        ax = axes_of(yaw)
        uv = q[:, :2] @ ax[:, :2].T
        lo, hi = _percentiles(uv, bp)
        ext = hi - lo
    # canonical yaw in (-pi/2, pi/2]
    while yaw <= -math.pi / 2:
        yaw += math.pi
    while yaw > math.pi / 2:
        yaw -= math.pi
    new_ax = axes_of(yaw)
    if float(new_ax[0] @ ax[0]) < 0:  # flipped by pi: the box is the same, re-express it
        lo, hi = -hi, -lo
    ax = new_ax
    mid = (lo + hi) / 2
    z_min, z_max = (float(v) for v in _percentiles(q[:, 2], bp))
    center = mid[0] * ax[0] + mid[1] * ax[1]
    center[2] = (z_min + z_max) / 2
    return ClusterBox(center=center, yaw=yaw, axes=ax, extents=ext, z_min=z_min, z_max=z_max,
                      num_points=len(q), num_trimmed=len(p) - len(q), area_ratio=area_ratio)


# --------------------------------------------------------------------------- hand geometry
@dataclass(frozen=True)
class HandGeometry:
    """What the planner needs of the hand, in ``hand_frame`` (m).

    Attributes:
        approach: (3,) unit approach axis (``hand_approach_direction``).
        closing: (3,) unit closing axis: the first finger joint's axis, made orthogonal to
            ``approach``.
        opening: Distance between the finger pads when open (``gripper.max_opening``).
        pad_width: Finger pad width across the closing axis (``gripper.finger_width``).
        tip: Reach of the fingertips along ``approach`` beyond the hand_frame origin.
        palm_dist: Distance from the hand_frame origin back to the palm's face, against ``approach``.
        palm_half: (half extent along ``closing x approach``, half extent along ``closing``) of the palm.
        finger_thickness: Extent of one finger along the closing axis.
        source: ``"urdf"`` when read from the URDF's collision geometry, else ``"config"`` (estimates
            from the gripper figures).
        body: The collision vertices (K, 3), in (other, closing, approach) coordinates of the hand's
            :attr:`basis`, of each link that moves with the hand: the links below ``attach_link``
            (the fingers open) and the links rigidly fixed above it (the Panda's ``panda_link7``,
            the wrist, 10 to 16 cm behind the grasp and wider than the palm). Their convex hulls
            rank candidates by their clearance from the surroundings (see :func:`body_clearance`).
    """

    approach: FloatArray
    closing: FloatArray
    opening: float
    pad_width: float
    tip: float
    palm_dist: float
    palm_half: tuple[float, float]
    finger_thickness: float
    source: str
    body: tuple[FloatArray, ...] = ()

    @property
    def basis(self) -> FloatArray:
        """(3, 3) columns (other, closing, approach) in hand_frame; right-handed."""
        b = np.cross(self.closing, self.approach)
        return np.stack([b, self.closing, self.approach], axis=1)

    @staticmethod
    def from_robot(robot: RobotModel) -> HandGeometry:
        """Derive the geometry from the robot description (URDF collision meshes when readable)."""
        g = robot.gripper
        approach = np.asarray(robot.hand.hand_approach_direction, dtype=float)
        approach = approach / np.linalg.norm(approach)
        cfg_axis = getattr(g, "closing_axis", None)
        estimates = dict(tip=0.0, palm_dist=g.finger_depth, palm_half=(1.5 * g.finger_width,
                         g.max_opening / 2 + g.finger_width), finger_thickness=g.finger_width)
        urdf: dict[str, object] = {}
        try:
            urdf = _hand_from_urdf(robot, approach)
        except (OSError, ET.ParseError, KeyError, ValueError, AttributeError, IndexError, TypeError) as exc:
            log.warning("hand geometry of %s: cannot read it from the URDF (%s); using estimates from the "
                        "gripper figures", robot.name, exc)
        axis = cfg_axis if cfg_axis is not None else urdf.get("closing")
        if axis is None:
            log.warning("hand geometry of %s: no finger joint axis found; assuming the closing axis is y", robot.name)
            axis = (0.0, 1.0, 0.0)
        c = np.asarray(axis, dtype=float)
        c = c - (c @ approach) * approach
        if np.linalg.norm(c) < 1e-6:
            raise ServiceError(f"{robot.name}: the closing axis {tuple(axis)} is parallel to the approach "  # type: ignore[arg-type]
                               f"direction {tuple(approach)}")
        c = c / np.linalg.norm(c)
        have_meshes = "tip" in urdf
        vals = urdf if have_meshes else estimates
        body: tuple[FloatArray, ...]
        if have_meshes:
            body = tuple(np.asarray(v, dtype=float) for v in urdf["body"])  # type: ignore[attr-defined]
        else:  # the palm as a box from the estimates
            px, py = (float(v) for v in estimates["palm_half"])  # type: ignore[attr-defined]
            corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (0, 1)], dtype=float)
            body = (corners * np.array([px, py, -0.05]) - np.array([0.0, 0.0, g.finger_depth]),)
        return HandGeometry(
            approach=approach, closing=c, opening=g.max_opening, pad_width=g.finger_width,
            tip=float(vals["tip"]), palm_dist=float(vals["palm_dist"]),  # type: ignore[arg-type]
            palm_half=tuple(vals["palm_half"]),  # type: ignore[arg-type]
            finger_thickness=float(vals["finger_thickness"]),  # type: ignore[arg-type]
            source="urdf" if have_meshes else "config", body=body)


def _origin(e: ET.Element | None) -> FloatArray:
    m = np.eye(4)
    if e is None:
        return m
    xyz = [float(v) for v in e.get("xyz", "0 0 0").split()]
    r, p, y = (float(v) for v in e.get("rpy", "0 0 0").split())
    m[:3, :3] = rot_z(y) @ rot_y(p) @ rot_x(r)
    m[:3, 3] = xyz
    return m


def _geometry_vertices(link: ET.Element, urdf_dir: Path) -> FloatArray | None:
    """Collision vertices (K, 3) of a link in its own frame (boxes: corners; .obj meshes: vertices)."""
    out = []
    for col in link.findall("collision"):
        geo = col.find("geometry")
        if geo is None:
            continue
        t = _origin(col.find("origin"))
        mesh, box = geo.find("mesh"), geo.find("box")
        if box is not None:
            s = np.array([float(v) for v in box.get("size", "0 0 0").split()]) / 2
            v = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float) * s
        elif mesh is not None:
            name = mesh.get("filename", "")
            for prefix in ("package://", "file://"):
                if name.startswith(prefix):
                    name = name[len(prefix):]
            path = Path(name) if Path(name).is_absolute() else urdf_dir / name
            if path.suffix.lower() != ".obj":
                return None
            with open(path, encoding="utf-8", errors="replace") as f:
                v = np.array([[float(x) for x in line.split()[1:4]] for line in f if line.startswith("v ")])
            scale = np.array([float(x) for x in mesh.get("scale", "1 1 1").split()])
            v = v * scale
        else:
            return None
        out.append(v @ t[:3, :3].T + t[:3, 3])
    return np.concatenate(out) if out else None


def _hand_from_urdf(robot: RobotModel, approach: FloatArray) -> dict[str, object]:
    """Closing axis, fingertip reach, palm face and extent from the URDF (all movable joints at 0)."""
    root = ET.parse(robot.urdf_path).getroot()
    links = {e.get("name", ""): e for e in root.findall("link")}
    by_child = {e.find("child").get("link"): e for e in root.findall("joint")}  # type: ignore[union-attr]
    by_name = {e.get("name", ""): e for e in root.findall("joint")}

    def pose_of(link: str) -> FloatArray:
        m = np.eye(4)
        seen = 0
        while link in by_child and seen < 1000:
            j = by_child[link]
            m = _origin(j.find("origin")) @ m
            link = j.find("parent").get("link", "")  # type: ignore[union-attr]
            seen += 1
        return m

    hand_inv = np.linalg.inv(pose_of(robot.hand.hand_frame))
    out: dict[str, object] = {}
    joint = by_name[robot.hand.hand_joints[0]]
    axis = np.array([float(v) for v in (joint.find("axis").get("xyz", "1 0 0")  # type: ignore[union-attr]
                                        if joint.find("axis") is not None else "1 0 0").split()])
    finger_link = joint.find("child").get("link", "")  # type: ignore[union-attr]
    t_finger = hand_inv @ pose_of(finger_link)
    closing = t_finger[:3, :3] @ axis
    closing = closing / np.linalg.norm(closing)
    out["closing"] = closing
    urdf_dir = robot.urdf_path.parent
    palm_v = _geometry_vertices(links[robot.hand.attach_link], urdf_dir)
    finger_v = _geometry_vertices(links[finger_link], urdf_dir)
    if palm_v is None or finger_v is None:
        return out
    palm_h = palm_v @ (hand_inv @ pose_of(robot.hand.attach_link))[:3, :3].T + (hand_inv @ pose_of(
        robot.hand.attach_link))[:3, 3]
    finger_h = finger_v @ t_finger[:3, :3].T + t_finger[:3, 3]
    c = closing - (closing @ approach) * approach
    c = c / np.linalg.norm(c)
    b = np.cross(c, approach)
    # the boxes of the links moving with the hand, in (b, c, approach) coordinates: the attach_link
    # subtree with the fingers open, and the links rigidly fixed above attach_link
    opened = dict(zip(robot.hand.hand_joints, robot.hand_posture("open"), strict=True))

    def pose_open(link: str) -> FloatArray:
        m = np.eye(4)
        seen = 0
        while link in by_child and seen < 1000:
            j = by_child[link]
            t = _origin(j.find("origin"))
            name = j.get("name", "")
            if name in opened and j.get("type") == "prismatic":
                ax_e = j.find("axis")
                ax = np.array([float(v) for v in (ax_e.get("xyz", "1 0 0") if ax_e is not None else "1 0 0").split()])
                shift = np.eye(4)
                shift[:3, 3] = ax * opened[name]
                t = t @ shift
            m = t @ m
            link = j.find("parent").get("link", "")  # type: ignore[union-attr]
            seen += 1
        return m

    children: dict[str, list[str]] = {}
    for j in root.findall("joint"):
        children.setdefault(j.find("parent").get("link", ""), []).append(j.find("child").get("link", ""))  # type: ignore[union-attr]
    moving = [robot.hand.attach_link]
    stack = list(children.get(robot.hand.attach_link, []))
    while stack:
        link = stack.pop()
        moving.append(link)
        stack += children.get(link, [])
    cur = robot.hand.attach_link
    while cur in by_child and by_child[cur].get("type") == "fixed":
        cur = by_child[cur].find("parent").get("link", "")  # type: ignore[union-attr]
        moving.append(cur)
    basis = np.stack([np.cross(closing - (closing @ approach) * approach, approach), closing, approach], axis=1)
    basis[:, 0] /= np.linalg.norm(basis[:, 0])
    boxes = []
    for link in moving:
        v = _geometry_vertices(links[link], urdf_dir) if link in links else None
        if v is None:
            continue
        t = hand_inv @ pose_open(link)
        boxes.append((v @ t[:3, :3].T + t[:3, 3]) @ basis)
    out["body"] = boxes
    out["tip"] = float((finger_h @ approach).max())
    out["palm_dist"] = float(-(palm_h @ approach).max())
    out["palm_half"] = (float(np.abs(palm_h @ b).max()), float(np.abs(palm_h @ c).max()))
    fc = finger_h @ c
    out["finger_thickness"] = float(fc.max() - fc.min())
    if not out["palm_dist"] > 0 or not out["tip"] > -out["palm_dist"]:  # type: ignore[operator]
        raise ValueError(f"implausible hand geometry (palm face {out['palm_dist']}, tip {out['tip']})")
    return out


# --------------------------------------------------------------------------- helpers for callers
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


def pregrasp_pose(robot: RobotModel, grasp: Grasp, distance: float | None = None) -> Pose:
    """The pregrasp: the grasp pose backed off along ``-hand_approach_direction``.

    Args:
        robot: For the approach direction (in hand_frame).
        grasp: The grasp; its ``grasp_pose`` is the hand_frame in robot_frame.
        distance: Back-off (m); ``grasp.desired_approach_distance`` when None.

    Returns:
        The hand_frame pose in robot_frame, same orientation as the grasp.
    """
    d = grasp.desired_approach_distance if distance is None else float(distance)
    a = np.asarray(robot.hand.hand_approach_direction, dtype=float)
    a_world = grasp.grasp_pose.rotation @ (a / np.linalg.norm(a))
    return grasp.grasp_pose.translated(-d * a_world)


def lift_pose(grasp_pose: Pose, lift: GripperTranslation) -> Pose:
    """The hand pose after a lift of ``lift.desired_distance`` along ``lift.direction`` (robot_frame).

    Raises:
        ServiceError: a zero lift direction.
    """
    v = np.asarray(lift.direction.vector, dtype=float)
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ServiceError("lift direction is the zero vector")
    return grasp_pose.translated(lift.desired_distance * v / n)


# --------------------------------------------------------------------------- the planner
@dataclass(frozen=True)
class _Candidates:
    """Candidate frames before scoring: M candidates."""

    frames: FloatArray    # (M, 3, 3) columns (other B, closing C, approach A) in robot_frame
    origins: FloatArray   # (M, 3) nominal grasp point (deepest allowed position)
    kinds: np.ndarray     # (M,) int
    prior: FloatArray     # (M,) preference factor
    balance: FloatArray   # (M,) in [0, 1], 1 at the object's centre
    orth: FloatArray      # (M,) in [0, 1], 1 when the closing axis is a box axis
    s_max: FloatArray     # (M,) <= 0: the furthest slide along the approach (m)
    half_a: FloatArray    # (M,) side grasps: the box's half extent along the approach (m); 0 otherwise


class ClusterGraspPlanner:
    """Grasp candidates for an unknown object from its point cluster (a :class:`GraspPlanner`).

    Args:
        robot: The robot model (hand description, gripper figures, URDF).
        desired_approach_distance: Written into every grasp (m).
        min_approach_distance: Written into every grasp (m).
        max_grasps: At most this many grasps are returned.
        fit_margin: The object's extent along the closing axis must be below the opening minus
            this (m).
        palm_clearance: Gap kept between the palm's face and the cloud (m).
        table_clearance: The fingertips stay at least this far above the table top (the lowest
            point), and the grasp frame at least 1 cm above it (m).
        side_min_height: Objects at least this tall get side grasps (m).
        side_cone: Side grasps approach within this angle (rad) of the direction from the robot
            base to the object.
        max_scored_points: The cloud is subsampled (deterministic stride) to this many points for
            scoring.
        min_points: Clusters with fewer points (after trimming) get no grasps.
        tilt: Tilt (rad) of the leaning overhead candidates (0: none).

    With ``surroundings`` (the points of the neighbours and walls around the target, see
    :func:`surroundings_points`) the planner adds the candidates of tight spaces: overhead grasps
    offset across the closing axis in :data:`TIGHT_OFFSET_STEP` steps, round footprints closed every
    10 degrees (:data:`ROUND_YAWS_TIGHT`), leans about the closing axis of half ``tilt`` too, and
    leans towards the closing axis (:data:`TIGHT_LEANS`); candidates whose hand and wrist boxes
    (:attr:`HandGeometry.body`, swept along the approach) come within :data:`BODY_CLEARANCE` of the
    surroundings rank after the ones that clear them (:func:`body_clearance`).
    """

    #: Score weights: contact, centring, margin, balance, orthogonality, depth (sum 1).
    WEIGHTS = (0.25, 0.20, 0.15, 0.15, 0.10, 0.15)
    #: Preference factor per kind (overhead, side, high point).
    KIND_PRIOR = (1.0, 0.95, 0.97)

    def __init__(self, robot: RobotModel, desired_approach_distance: float = 0.10,
                 min_approach_distance: float = 0.05, max_grasps: int = 40, *, fit_margin: float = 0.01,
                 palm_clearance: float = 0.006, table_clearance: float = 0.005, side_min_height: float = 0.05,
                 side_cone: float = math.radians(60.0), max_scored_points: int = 1500, min_points: int = 10,
                 tilt: float = math.radians(25.0)) -> None:
        if not 0 < min_approach_distance <= desired_approach_distance:
            raise ServiceError(f"need 0 < min_approach_distance ({min_approach_distance}) <= "
                               f"desired_approach_distance ({desired_approach_distance})")
        if max_grasps < 1:
            raise ServiceError(f"max_grasps must be at least 1, got {max_grasps}")
        self.robot = robot
        self.hand = HandGeometry.from_robot(robot)
        self.desired_approach_distance = float(desired_approach_distance)
        self.min_approach_distance = float(min_approach_distance)
        self.max_grasps = int(max_grasps)
        self.fit_margin = float(fit_margin)
        self.palm_clearance = float(palm_clearance)
        self.table_clearance = float(table_clearance)
        self.side_min_height = float(side_min_height)
        self.side_cone = float(side_cone)
        self.max_scored_points = int(max_scored_points)
        self.min_points = int(min_points)
        self.tilt = float(tilt)
        self._basis_t = self.hand.basis.T
        self._body = swept_body(self.hand, self.desired_approach_distance)
        self._pre = JointState(robot.hand.hand_joints, robot.hand_posture("open"))
        self._closed = JointState(robot.hand.hand_joints, robot.hand_posture("closed"),
                                  tuple(robot.gripper.max_effort for _ in robot.hand.hand_joints))
        log.debug("cluster planner hand geometry (%s): %s", self.hand.source, self.hand)

    # ------------------------------------------------------------------ public
    def plan(self, target: GraspableObject, support_z: float | None = None,
             surroundings: FloatArray | None = None) -> list[Grasp]:
        """Grasps for ``target`` from ``target.cluster``, best first (at most ``max_grasps``);
        ``support_z``: the height of the surface it stands on, when known (robot_frame, m);
        ``surroundings``: (M, 3) points (robot_frame) of what stands around it (see
        :func:`surroundings_points`), when known.

        Returns:
            Grasps whose ``grasp_pose`` is the hand_frame in robot_frame; empty when the cluster
            is too small or the object fits the hand's opening in no direction.

        Raises:
            ServiceError: the cluster is not in robot_frame (and its frame is named).
        """
        cluster = target.cluster
        frame = cluster.frame_id
        if frame and frame != self.robot.hand.robot_frame:
            raise ServiceError(f"cluster of '{target.collision_name}' is in frame '{frame}'; the cluster planner "
                               f"needs points in the robot frame '{self.robot.hand.robot_frame}'")
        points = np.asarray(cluster.points, dtype=float).reshape(-1, 3)
        return self.plan_points(points, name=target.collision_name, support_z=support_z, surroundings=surroundings)

    def plan_points(self, points: FloatArray, name: str = "", support_z: float | None = None,
                    surroundings: FloatArray | None = None) -> list[Grasp]:
        """As :meth:`plan`, from an (N, 3) array of points in robot_frame."""
        poses, scores, _ = self.candidates(points, name, support_z, surroundings)
        return [Grasp(pre_grasp_posture=self._pre, grasp_posture=self._closed, grasp_pose=pose,
                      success_probability=float(s), desired_approach_distance=self.desired_approach_distance,
                      min_approach_distance=self.min_approach_distance)
                for pose, s in zip(poses, scores, strict=True)]

    def candidates(self, points: FloatArray, name: str = "", support_z: float | None = None,
                   surroundings: FloatArray | None = None) -> tuple[list[Pose], FloatArray, np.ndarray]:
        """The ranked grasp poses, their scores in (0, 1] and their kinds (see :data:`KIND_NAMES`)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        p = p[np.isfinite(p).all(axis=1)]
        if len(p) < max(3, self.min_points):
            log.warning("cluster of '%s' has %d points (< %d): no grasps", name, len(p), self.min_points)
            return [], np.zeros(0), np.zeros(0, dtype=int)
        box = fit_bounding_box(p)
        keep = self._inliers(p, box)
        q = p[keep]
        if len(q) < self.min_points:
            log.warning("cluster of '%s': %d points left after trimming: no grasps", name, len(q))
            return [], np.zeros(0), np.zeros(0, dtype=int)
        if support_z is not None and 1e-3 < box.z_min - support_z <= RESTING_GAP:
            z0 = float(support_z)
            box = replace(box, z_min=z0, center=np.array([box.center[0], box.center[1], (z0 + box.z_max) / 2]))
        if len(q) > self.max_scored_points:
            q = q[np.linspace(0, len(q) - 1, self.max_scored_points).astype(int)]
        around = np.zeros((0, 3)) if surroundings is None else np.asarray(surroundings, dtype=float).reshape(-1, 3)
        around = around[around[:, 2] > box.z_min + 1e-3]  # not the support's top
        cand = self._generate(q, box, tight=len(around) > 0)
        if len(cand.kinds) == 0:
            return [], np.zeros(0), np.zeros(0, dtype=int)
        origins, scores, ok = self._score(q, cand)
        if len(around):
            scores = self._rank_by_clearance(cand, origins, ok, scores, around)
        idx = np.flatnonzero(ok)
        idx = idx[np.argsort(-scores[idx], kind="stable")]
        idx = self._dedupe(idx, origins, cand.frames)[: self.max_grasps]
        if len(idx) == 0:
            log.info("cluster of '%s' (box %.3f x %.3f x %.3f m): no candidate fits the hand's %.3f m opening",
                     name, box.extents[0], box.extents[1], box.height, self.hand.opening)
        poses = []
        for i in idx:
            r = cand.frames[i] @ self._basis_t
            poses.append(Pose.of(origins[i], matrix_to_quat(r)))
        return poses, scores[idx], cand.kinds[idx]

    # ------------------------------------------------------------------ internals
    def _rank_by_clearance(self, cand: _Candidates, origins: FloatArray, ok: np.ndarray, scores: FloatArray,
                           around: FloatArray, batch: int = 64) -> FloatArray:
        """The scores with the candidates whose body comes within :data:`BODY_CLEARANCE` of the
        surroundings after the ones that clear them (the least blocked first). Clearance is computed
        in score order, ``batch`` candidates at a time, until ``max_grasps`` clear ones are found
        (the rest rank after them and keep their order)."""
        order = np.flatnonzero(ok)
        order = order[np.argsort(-scores[order], kind="stable")]
        clear = np.full(len(scores), -np.inf)
        found = 0
        for start in range(0, len(order), batch):
            idx = order[start:start + batch]
            clear[idx] = body_clearance(self._body, cand.frames[idx], origins[idx], around)
            found += int((clear[idx] >= BODY_CLEARANCE).sum())
            if found >= self.max_grasps:
                break
        # unchecked candidates (after enough clear ones were found) rank after every checked one
        factor = np.where(clear >= BODY_CLEARANCE, 1.0, 0.5 - 0.4 * np.clip((BODY_CLEARANCE - clear) / 0.05, 0.0, 1.0))
        return scores * factor

    @staticmethod
    def _inliers(p: FloatArray, box: ClusterBox) -> np.ndarray:
        uv = (p[:, :2] - box.center[:2]) @ box.axes[:, :2].T
        tol = 1e-9
        return ((np.abs(uv[:, 0]) <= box.extents[0] / 2 + tol) & (np.abs(uv[:, 1]) <= box.extents[1] / 2 + tol)
                & (p[:, 2] >= box.z_min - tol) & (p[:, 2] <= box.z_max + tol))

    def _generate(self, q: FloatArray, box: ClusterBox, tight: bool = False) -> _Candidates:
        h = self.hand
        frames: list[FloatArray] = []
        origins: list[FloatArray] = []
        kinds: list[int] = []
        prior: list[float] = []
        balance: list[float] = []
        orth: list[float] = []
        s_max: list[float] = []
        half_a: list[float] = []
        radial = box.center[:2].copy()
        radial = radial / np.linalg.norm(radial) if np.linalg.norm(radial) > 1e-6 else np.array([1.0, 0.0])
        radial3 = np.array([radial[0], radial[1], 0.0])
        down = np.array([0.0, 0.0, -1.0])
        up = -down
        table = box.z_min
        # lowest grasp frame height that keeps the fingertips above the table
        z_low = table + max(self.table_clearance + h.tip, 0.01)

        def half_extent_along(v: FloatArray) -> float:
            return float(abs(v @ box.axes[0]) * box.extents[0] / 2 + abs(v @ box.axes[1]) * box.extents[1] / 2
                         + abs(v[2]) * box.height / 2)

        def orthogonality(cvec: FloatArray) -> float:
            if box.is_round:
                return 1.0
            m = max(abs(float(cvec @ box.axes[0])), abs(float(cvec @ box.axes[1])), abs(float(cvec[2])))
            ang = math.acos(min(1.0, m))
            return max(0.0, 1.0 - ang / (math.pi / 4))

        def add(c_vec: FloatArray, a_vec: FloatArray, origin: FloatArray, kind: int, bal: float,
                penalty: float = 0.0) -> None:
            b_vec = _cross(c_vec, a_vec)
            frames.append(np.stack([b_vec, c_vec, a_vec], axis=1))
            origins.append(origin)
            kinds.append(kind)
            # Wrist preferences (measured with the Panda's IK from home): overhead,
            # the hand's "other" (x) axis pointing away from the base is ~1.4 rad nearer home than
            # the opposite yaw; side grasps closing horizontally reach more often with x pointing
            # down. Side grasps straight from the robot are preferred to oblique ones.
            if kind == SIDE:
                bonus = 0.02 * float(a_vec @ radial3) + (0.02 if float(b_vec[2]) < -1e-6 else 0.0)
            else:
                bonus = 0.02 if float(b_vec @ radial3) > 1e-6 else 0.0
            prior.append(self.KIND_PRIOR[kind] + bonus - penalty)
            balance.append(bal)
            orth.append(orthogonality(c_vec))
            if kind == SIDE:
                # the box's hidden near face: the palm stays short of it too
                ha = half_extent_along(a_vec)
                half_a.append(ha)
                s_max.append(min(0.0, -ha + h.palm_dist - self.palm_clearance))
            else:
                half_a.append(0.0)
                s_max.append(0.0)

        # overhead: closing across each box axis, offsets along the other
        step = TIGHT_OFFSET_STEP if tight else max(h.pad_width, 0.01)
        for k in (0, 1):
            c_axis, o_axis = box.axes[k], box.axes[1 - k]
            half_o = float(box.extents[1 - k]) / 2
            reach = max(0.0, half_o - h.pad_width / 2)
            n_side = min(3, int(reach // step))
            for j in range(-n_side, n_side + 1):
                off = j * step
                o = box.center + off * o_axis
                o = np.array([o[0], o[1], z_low])
                bal = 1.0 - min(1.0, abs(off) / max(half_o, 1e-6))
                for sign in (1.0, -1.0):
                    add(sign * c_axis, down, o, OVERHEAD, bal)
        # overhead grasps tilted about the closing axis, both ways: next to a wall or a taller
        # neighbour the vertical grasp puts the wrist (15 to 25 cm above the grasp, offset towards
        # the robot) into it; leaning away from it moves the wrist clear. Ranked after the vertical ones.
        if self.tilt > 0:
            centre = np.array([box.center[0], box.center[1], z_low + h.pad_width / 2 * math.sin(self.tilt)])
            tilts = (self.tilt, -self.tilt, self.tilt / 2, -self.tilt / 2) if tight else (self.tilt, -self.tilt)
            for k in (0, 1):
                c_axis = box.axes[k]
                for tilt in tilts:
                    b_axis = _cross(c_axis, down)
                    a_vec = math.cos(tilt) * down + math.sin(tilt) * b_axis
                    for sign in (1.0, -1.0):
                        add(sign * c_axis, a_vec, centre, OVERHEAD, 1.0, penalty=0.04)

        closings = [box.axes[0], box.axes[1]]  # the horizontal closing directions (half a turn)
        if box.is_round:
            # a round footprint can be closed across any direction: more yaws, so that one of them
            # leaves the fingers clear of close neighbours (and, in tight spaces, closes along a slot)
            n_yaws = ROUND_YAWS_TIGHT if tight else ROUND_YAWS
            centre = np.array([box.center[0], box.center[1], z_low])
            radius = float(min(box.extents)) / 2
            reach = max(0.0, radius - h.pad_width / 2)
            n_side = min(2, int(reach // step)) if tight else 0
            for k in range(1, n_yaws // 2):
                if 2 * k == n_yaws // 2:
                    continue  # that one is box.axes[1]
                ang = k * math.pi / (n_yaws // 2)
                c_axis = math.cos(ang) * box.axes[0] + math.sin(ang) * box.axes[1]
                closings.append(c_axis)
                other = _cross(c_axis, down)
                for j in range(-n_side, n_side + 1):
                    bal = 1.0 - min(1.0, abs(j * step) / max(radius, 1e-6))
                    for sign in (1.0, -1.0):
                        add(sign * c_axis, down, centre + j * step * other, OVERHEAD, bal)
        if tight:
            # leaning towards the closing axis: the wrist moves along the gap the hand closes in;
            # the fingers reach lower on one side, so the grasp point rises by as much
            reach_c = h.opening / 2 + h.finger_thickness
            for c_axis in closings:
                for lean in TIGHT_LEANS:
                    centre = np.array([box.center[0], box.center[1], z_low + reach_c * math.sin(lean)])
                    for sign in (1.0, -1.0):
                        for side in (1.0, -1.0):
                            cv = sign * c_axis
                            a_vec = math.cos(lean) * down + side * math.sin(lean) * cv
                            c_vec = math.cos(lean) * cv - side * math.sin(lean) * down
                            add(c_vec, a_vec, centre, OVERHEAD, 1.0, penalty=LEAN_PENALTY)

        # side grasps, for tall objects
        if box.height >= self.side_min_height:
            dirs: list[FloatArray] = [radial3]
            for axis in box.axes:
                for sign in (1.0, -1.0):
                    d = sign * axis
                    if float(d @ radial3) >= math.cos(self.side_cone) and all(float(d @ e) < math.cos(math.radians(5))
                                                                               for e in dirs):
                        dirs.append(d)
            for a_vec in dirs:
                horiz = _cross(up, a_vec)
                horiz /= np.linalg.norm(horiz)
                lowest = {"h": h.palm_half[0], "v": max(h.palm_half[1], h.opening / 2 + h.finger_thickness)}
                for frac in (0.5, 0.65):
                    z = table + frac * box.height
                    for mode, cvecs in (("h", (horiz, -horiz)), ("v", (up, down))):
                        zz = max(z, table + lowest[mode] + self.table_clearance)
                        if zz > box.z_max - h.pad_width / 2 - 0.005:
                            continue
                        # the deepest allowed grasp point: the box centre at that height
                        o = np.array([box.center[0], box.center[1], zz])
                        half_v = box.height / 2
                        bal = 1.0 - min(1.0, abs(zz - box.center[2]) / max(half_v, 1e-6))
                        for c_vec in cvecs:
                            add(c_vec, a_vec, o, SIDE, bal)

        # overhead grasps centred on the highest region
        top = q[q[:, 2] >= box.z_max - 0.02]
        if len(top) >= 5:
            # the middle of the top region's extent along the box axes (its mean leans towards the camera)
            tuv = top[:, :2] @ box.axes[:, :2].T
            lo, hi = _percentiles(tuv, (2.0, 98.0))
            mid = (lo + hi) / 2
            hc = mid[0] * box.axes[0, :2] + mid[1] * box.axes[1, :2]
            if np.linalg.norm(hc - box.center[:2]) > 0.01:
                o = np.array([hc[0], hc[1], z_low])
                off_xy = o[:2] - box.center[:2]
                dirs2 = [box.axes[0], box.axes[1]]
                if len(top) >= 10:
                    w, v = np.linalg.eigh(np.cov(top[:, :2].T))
                    for col in v.T:
                        d = np.array([col[0], col[1], 0.0])
                        if all(abs(float(d @ e)) < math.cos(math.radians(10)) for e in dirs2):
                            dirs2.append(d)
                for c_axis in dirs2:
                    other = _cross(c_axis, down)
                    bal = 1.0 - min(1.0, abs(float(off_xy @ other[:2])) / max(half_extent_along(other), 1e-6))
                    for sign in (1.0, -1.0):
                        add(sign * c_axis, down, o, HIGH_POINT, bal)

        if not frames:
            return _Candidates(np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int), np.zeros(0),
                               np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
        return _Candidates(np.array(frames), np.array(origins), np.array(kinds, dtype=int), np.array(prior),
                           np.array(balance), np.array(orth), np.array(s_max), np.array(half_a))

    def _score(self, q: FloatArray, cand: _Candidates) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """Slide each candidate along its approach, then score it. Returns origins (M, 3), scores, valid."""
        h = self.hand
        half_open = h.opening / 2
        m = len(cand.kinds)
        # the points' (b, c, a) coordinates in every candidate's frame, (N, M) each, by one matrix product
        flat = cand.frames.transpose(1, 0, 2).reshape(3, 3 * m)          # (3, M*3)
        local = (q @ flat).reshape(len(q), m, 3) - np.einsum("mk,mkj->mj", cand.origins, cand.frames)
        b, c, a = local[..., 0], local[..., 1], local[..., 2]
        abs_b, abs_c = np.abs(b), np.abs(c)
        # slide back (s <= 0) until the palm face clears the points under the palm
        palm = (abs_b < h.palm_half[0]) & (abs_c < h.palm_half[1])
        min_a = np.where(palm, a, np.inf).min(axis=0)
        s = np.minimum(cand.s_max, min_a + h.palm_dist - self.palm_clearance)
        s = np.where(np.isfinite(s), s, cand.s_max)
        a = a - s
        origins = cand.origins + s[:, None] * cand.frames[:, :, 2]
        # The finger slab: pad width, from the far back (the approach path) to the fingertips. A side
        # grasp's slab reaches on to the box's far face: the camera may see only the far side of the
        # object, and the object is taken to fill its box along the approach.
        side = cand.kinds == SIDE
        far = np.where(side, np.maximum(h.tip, -s + cand.half_a + 0.005), h.tip)
        near_face = np.where(side, -s - cand.half_a, np.inf)
        slab = (abs_b < h.pad_width / 2) & (a <= far)
        pad = slab & (a >= -h.palm_dist) & (abs_c < half_open)
        n_pad = pad.sum(axis=0)
        any_slab = slab.any(axis=0)
        c_max = np.where(slab, c, -np.inf).max(axis=0)
        c_min = np.where(slab, c, np.inf).min(axis=0)
        limit = half_open - self.fit_margin / 2
        fits = any_slab & (c_max < limit) & (c_min > -limit)
        ok = fits & (n_pad >= max(3, int(0.01 * len(q))))
        if not ok.any():
            return origins, np.zeros(len(ok)), ok
        c_hi, c_lo = np.where(any_slab, c_max, half_open), np.where(any_slab, c_min, -half_open)
        extent = c_hi - c_lo
        mid = (c_hi + c_lo) / 2
        a_front = np.maximum(np.minimum(np.where(pad, a, np.inf).min(axis=0), near_face), -h.palm_dist)
        depth_span = h.tip + h.palm_dist
        # saturating at half the median support: visible faces add points unevenly, so counts above
        # that say little; the term only marks candidates with next to nothing between the fingers
        contact = np.clip(n_pad / max(1.0, 0.5 * float(np.median(n_pad[ok]))), 0.0, 1.0)
        centring = 1.0 - np.clip(np.abs(mid) / half_open, 0.0, 1.0)
        margin = np.clip((h.opening - extent) / h.opening, 0.0, 1.0)
        depth = np.clip((h.tip - a_front) / depth_span, 0.0, 1.0)
        # a side grasp held back from the centre (a deep object) is off balance along the approach
        balance = cand.balance * np.where(side, 1.0 - np.clip(-s / np.maximum(cand.half_a, 1e-6), 0.0, 1.0), 1.0)
        w = self.WEIGHTS
        score = (w[0] * contact + w[1] * centring + w[2] * margin + w[3] * balance + w[4] * cand.orth
                 + w[5] * depth)
        score = np.clip(cand.prior * score, 1e-3, 1.0)
        return origins, np.where(ok, score, 0.0), ok

    @staticmethod
    def _dedupe(idx: np.ndarray, origins: FloatArray, frames: FloatArray) -> np.ndarray:
        """Drop candidates (in ``idx`` order) within 3 mm and ~1.5 degrees of a better one."""
        if len(idx) < 2:
            return idx
        o, f = origins[idx], frames[idx].reshape(len(idx), 9)
        close = (np.linalg.norm(o[:, None, :] - o[None, :, :], axis=2) < 0.003) & (f @ f.T > 3.0 - 1e-3)
        keep = np.ones(len(idx), dtype=bool)
        for i in range(1, len(idx)):
            if np.any(close[i, :i] & keep[:i]):
                keep[i] = False
        return idx[keep]
