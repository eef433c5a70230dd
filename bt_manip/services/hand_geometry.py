"""The hand model of the cluster planner: what it needs of the hand, from the robot description.

The opening, pad width and finger depth come from ``config/<robot>.yaml``'s ``gripper``; the
approach axis from ``hand.hand_approach_direction``; the closing axis (the first finger joint's
axis), the fingertip reach, the palm's extent and the collision vertices of the links moving with
the hand from the URDF (joints, links and their collision meshes), see :class:`HandGeometry`.
Lengths in metres, in ``hand_frame``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.geometry import FloatArray
from bt_manip.meshes import collision_points
from bt_manip.robot import RobotModel
from bt_manip.urdf import Link, read_urdf

log = logging.getLogger(__name__)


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
        except (OSError, ServiceError, KeyError, ValueError, AttributeError, IndexError, TypeError) as exc:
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


def _geometry_vertices(link: Link) -> FloatArray | None:
    """Collision vertices (K, 3) of a link in its own frame (boxes: corners; .obj meshes: vertices);
    None when it has other shapes or none."""
    if any(shape.kind not in ("box", "mesh") for shape in link.collisions):
        return None
    pts = collision_points(link)
    return pts if pts is not None and len(pts) else None


def _hand_from_urdf(robot: RobotModel, approach: FloatArray) -> dict[str, object]:
    """Closing axis, fingertip reach, palm face and extent from the URDF (all movable joints at 0)."""
    doc = read_urdf(robot.urdf_path)
    links = doc.links

    def pose_of(link: str) -> FloatArray:
        m = np.eye(4)
        seen = 0
        while (j := doc.joint_of(link)) is not None and seen < 1000:
            m = j.origin @ m
            link = j.parent
            seen += 1
        return m

    hand_inv = np.linalg.inv(pose_of(robot.hand.hand_frame))
    out: dict[str, object] = {}
    joint = doc.joints[robot.hand.hand_joints[0]]
    axis = joint.axis
    finger_link = joint.child
    t_finger = hand_inv @ pose_of(finger_link)
    closing = t_finger[:3, :3] @ axis
    closing = closing / np.linalg.norm(closing)
    out["closing"] = closing
    palm_v = _geometry_vertices(links[robot.hand.attach_link])
    finger_v = _geometry_vertices(links[finger_link])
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
        while (j := doc.joint_of(link)) is not None and seen < 1000:
            t = j.origin
            if j.name in opened and j.type == "prismatic":
                shift = np.eye(4)
                shift[:3, 3] = j.axis * opened[j.name]
                t = t @ shift
            m = t @ m
            link = j.parent
            seen += 1
        return m

    children: dict[str, list[str]] = {}
    for jt in doc.joints.values():
        children.setdefault(jt.parent, []).append(jt.child)
    moving = [robot.hand.attach_link]
    stack = list(children.get(robot.hand.attach_link, []))
    while stack:
        link = stack.pop()
        moving.append(link)
        stack += children.get(link, [])
    cur = robot.hand.attach_link
    while (j := doc.joint_of(cur)) is not None and j.type == "fixed":
        cur = j.parent
        moving.append(cur)
    basis = np.stack([np.cross(closing - (closing @ approach) * approach, approach), closing, approach], axis=1)
    basis[:, 0] /= np.linalg.norm(basis[:, 0])
    boxes = []
    for link in moving:
        v = _geometry_vertices(links[link]) if link in links else None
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

