"""The robot's bodies in the planning scene's pybullet client: their kinematics (the URDF's joint
tables, :class:`~bt_manip.kinematic_tree.KinematicTree`) and collision bounds (boxes, slab boxes,
inner spheres and hulls from :mod:`bt_manip.meshes`), and the floating hand (the ``attach_link``
sub-tree loaded as a body of its own).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.geometry import FloatArray, Pose
from bt_manip.kinematic_tree import KinematicTree
from bt_manip.meshes import Box, box_of_points, collision_points, corners, hull_vertices, inner_spheres, slab_boxes
from bt_manip.urdf import read_urdf


@dataclass
class BodyLink:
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
class BodyModel:
    """Kinematics and collision bounds of one pybullet multibody built from a URDF.

    ``links`` are in pybullet order (base first, parents before children). Joint values are
    given per movable joint in ``movable`` order.
    """

    body: int
    links: list[BodyLink]
    by_name: dict[str, int]  # link name -> position in ``links``
    movable: list[str]  # joint names with a degree of freedom, pybullet order
    inertial: FloatArray  # (4, 4) base URDF frame -> base inertial frame (pybullet's base pose)

    tree: KinematicTree  # the joint tables of ``links`` (same order)

    def fk(self, base: FloatArray, qj: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Link frames in the world: :meth:`bt_manip.kinematic_tree.KinematicTree.fk`."""
        return self.tree.fk(base, qj)


def body_model(pb: Any, cid: int, body: int, urdf: Path) -> BodyModel:
    """The kinematic model and link boxes of a body loaded from ``urdf`` (with useFixedBase)."""
    doc = read_urdf(urdf)
    name_to_index = {doc.base: -1}
    for i in range(pb.getNumJoints(body, physicsClientId=cid)):
        info = pb.getJointInfo(body, i, physicsClientId=cid)
        name_to_index[info[12].decode()] = i
    links: list[BodyLink] = [BodyLink(-1, doc.base, -2, np.eye(4), "fixed", np.zeros(3), "")]
    movable: list[str] = []
    for i in range(pb.getNumJoints(body, physicsClientId=cid)):
        info = pb.getJointInfo(body, i, physicsClientId=cid)
        lname = info[12].decode()
        j = doc.joint_of(lname)
        assert j is not None  # pybullet loaded the same file
        links.append(BodyLink(i, lname, name_to_index[j.parent], j.origin, j.type, j.axis, j.name))
        if j.movable:
            movable.append(j.name)
    dyn = pb.getDynamicsInfo(body, -1, physicsClientId=cid)
    inertial = Pose.of(dyn[3], dyn[4]).matrix()
    tree = KinematicTree.from_urdf(doc, [lk.name for lk in links[1:]])
    assert tree.movable == movable
    model = BodyModel(body, links, {lk.name: k for k, lk in enumerate(links)}, movable, inertial, tree)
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
        base = body_base_matrix(pb, cid, body, model)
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


def body_base_matrix(pb: Any, cid: int, body: int, model: BodyModel) -> FloatArray:
    """World pose (4, 4) of a body's base URDF frame (pybullet reports the inertial frame)."""
    p, q = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
    return Pose.of(p, q).matrix() @ np.linalg.inv(model.inertial)


def load_hand(pb: Any, cid: int, urdf: Path, attach_link: str) -> tuple[int, BodyModel]:
    """Write the attach_link sub-tree as a URDF (absolute mesh paths) and load it."""
    text = read_urdf(urdf).subtree_xml(attach_link, "floating_hand")
    fd, tmp = tempfile.mkstemp(suffix=".urdf", prefix="bt_manip_hand_")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        body = pb.loadURDF(tmp, useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        model = body_model(pb, cid, body, Path(tmp))
    except pb.error as exc:
        raise ServiceError(f"pybullet cannot load the hand sub-tree of '{urdf.name}': {exc}") from None
    finally:
        os.unlink(tmp)
    return body, model
