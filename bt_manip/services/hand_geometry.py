"""The hand model of the cluster planner: what it needs of the hand, from the robot description.

The opening, pad width and finger depth come from ``config/<robot>.yaml``'s ``gripper``; the
approach axis from ``hand.hand_approach_direction``; the closing axis (the first finger joint's
axis), the fingertip reach, the palm's extent and the collision vertices of the links moving with
the hand from the URDF (joints, links and their collision meshes), see :class:`HandGeometry`.
Lengths in metres, in ``hand_frame``.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.geometry import FloatArray, rot_x, rot_y, rot_z
from bt_manip.robot import RobotModel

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

