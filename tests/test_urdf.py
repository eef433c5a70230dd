"""The URDF reader (bt_manip/urdf.py) and the collision-shape geometry (bt_manip/meshes.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bt_manip.errors import ServiceError
from bt_manip.meshes import collision_points, inner_spheres, slab_boxes
from bt_manip.urdf import read_urdf, rpy_matrix

TWO_LINKS = """<?xml version="1.0"?>
<robot name="two">
  <link name="base">
    <collision><origin xyz="0 0 0.1"/><geometry><box size="0.2 0.1 0.2"/></geometry></collision>
  </link>
  <link name="arm">
    <collision><geometry><cylinder radius="0.03" length="0.4"/></geometry></collision>
    <visual><geometry><sphere radius="0.05"/></geometry></visual>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.2" rpy="0 1.5707963 0"/>
    <axis xyz="0 0 2"/>
    <limit lower="-1" upper="1.5" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "robot.urdf"
    p.write_text(text)
    return p


def test_links_joints_origins_limits(tmp_path):
    doc = read_urdf(write(tmp_path, TWO_LINKS))
    assert doc.name == "two" and doc.base == "base"
    assert list(doc.links) == ["base", "arm"] and list(doc.joints) == ["j1"]
    j = doc.joints["j1"]
    assert (j.type, j.parent, j.child, j.lower, j.upper, j.line) == ("revolute", "base", "arm", -1.0, 1.5, 10)
    np.testing.assert_allclose(j.axis, [0, 0, 1])  # normalised
    np.testing.assert_allclose(j.origin[:3, 3], [0, 0, 0.2])
    np.testing.assert_allclose(j.origin[:3, :3], rpy_matrix(0, 1.5707963, 0))
    assert doc.joint_of("arm") is j and doc.joint_of("base") is None
    box = doc.links["base"].collisions[0]
    assert box.kind == "box" and box.size == (0.2, 0.1, 0.2)
    np.testing.assert_allclose(box.origin[:3, 3], [0, 0, 0.1])
    arm = doc.links["arm"]
    assert (arm.collisions[0].kind, arm.collisions[0].radius, arm.collisions[0].length) == ("cylinder", 0.03, 0.4)
    assert arm.visuals[0].kind == "sphere" and arm.visuals[0].radius == 0.05
    assert doc.subtree("base") == ["base", "arm"]


def test_collision_points_boxes_and_spheres(tmp_path):
    doc = read_urdf(write(tmp_path, TWO_LINKS))
    pts = collision_points(doc.links["base"])
    np.testing.assert_allclose(pts.min(axis=0), [-0.1, -0.05, 0.0])
    np.testing.assert_allclose(pts.max(axis=0), [0.1, 0.05, 0.2])
    boxes = slab_boxes(collision_points(doc.links["arm"]))
    assert len(boxes) == 4  # 0.4 m long: cut into the most slabs
    spheres = inner_spheres(doc.links["arm"], boxes)
    assert len(spheres) == 1 and spheres[0][1] == pytest.approx(0.03)


def test_shipped_panda_parses():
    from bt_manip.robot import load_robot

    robot = load_robot("panda")
    doc = read_urdf(robot.urdf_path)
    assert set(robot.arm_joints) <= set(doc.joints)
    meshes = [s for lk in doc.links.values() for s in lk.collisions if s.kind == "mesh"]
    assert meshes and all(s.mesh is not None and s.mesh.is_file() for s in meshes)


@pytest.mark.parametrize("text, expected", [
    (TWO_LINKS.replace('xyz="0 0 0.2"', 'xyz="0 0"'), r'robot\.urdf:12: <origin> xyz="0 0": expected 3 numbers'),
    (TWO_LINKS.replace('radius="0.03"', 'radius="thin"'), r'robot\.urdf:7: <cylinder> radius="thin": expected 1 number'),
    (TWO_LINKS.replace("<child link=\"arm\"/>", ""), r"robot\.urdf:10: <joint> 'j1': expected a <parent"),
    (TWO_LINKS.replace("</robot>", ""), r"robot\.urdf:\d+: not well-formed XML"),
    (TWO_LINKS.replace("</robot>", '<link name="loose"/></robot>'), "exactly one root link"),
])
def test_bad_urdf_names_file_line_and_expectation(tmp_path, text, expected):
    with pytest.raises(ServiceError, match=expected):
        read_urdf(write(tmp_path, text))


def test_missing_file(tmp_path):
    with pytest.raises(ServiceError, match="cannot read URDF"):
        read_urdf(tmp_path / "none.urdf")
