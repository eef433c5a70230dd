"""The reference FK (bt_manip/kinematic_tree.py): the compiled kernel's FK runs on the same tables and
gives the same frames; the arm chain's FK agrees with it."""

from __future__ import annotations

import numpy as np
import pytest

from bt_manip.errors import ServiceError
from bt_manip.kinematic_tree import PRISMATIC, REVOLUTE, KinematicTree
from bt_manip.urdf import read_urdf


@pytest.fixture(scope="module")
def tree(robot):
    return KinematicTree.from_urdf(read_urdf(robot.urdf_path))


def random_q(tree, n, seed=0):
    return np.random.default_rng(seed).uniform(-2.5, 2.5, (n, len(tree.movable)))


def test_tables_of_the_panda(tree, robot):
    assert tree.links[0] == read_urdf(robot.urdf_path).base
    assert set(robot.arm_joints) | set(robot.hand.hand_joints) <= set(tree.movable)
    for k in range(1, len(tree.links)):
        assert tree.parent[k] < k  # parents first
    kinds = {tree.joints[k]: int(tree.jtype[k]) for k in range(1, len(tree.links))}
    assert all(kinds[j] == REVOLUTE for j in robot.arm_joints)
    assert all(kinds[j] == PRISMATIC for j in robot.hand.hand_joints)


def test_compiled_fk_equals_the_reference(tree):
    from bt_manip.services.collision import kernel

    Q = random_q(tree, 50)
    base = np.eye(4)
    base[:3, 3] = (0.1, -0.2, 0.3)
    rot, pos = tree.fk(base, Q)
    tables = tree.kernel_tables()
    T, local = np.empty((len(tree.links), 4, 4)), np.empty((4, 4))
    for n, q in enumerate(Q):
        kernel.fk(q, base, *tables, T, local)
        np.testing.assert_allclose(T[:, :3, :3], rot[n], atol=1e-12)
        np.testing.assert_allclose(T[:, :3, 3], pos[n], atol=1e-12)
    one = tree.fk(base, Q[:1])  # the single-configuration path
    np.testing.assert_allclose(one[1][0], pos[0], atol=1e-12)


def test_arm_chain_fk_agrees(tree, robot, kin):
    """TorchKinematics (robot_frame -> hand_frame) and the tree give the same hand pose, within the
    float32 rounding of pytorch-kinematics' URDF reader (its joint origins are off by ~1e-7)."""
    Q = np.random.default_rng(1).uniform(robot.lower, robot.upper, (20, robot.dof))
    qj = np.zeros((len(Q), len(tree.movable)))
    qj[:, [tree.movable.index(j) for j in robot.arm_joints]] = Q
    rot, pos = tree.fk(np.eye(4), qj)
    k_rf, k_hf = tree.links.index(robot.hand.robot_frame), tree.links.index(robot.hand.hand_frame)
    T = np.zeros((len(Q), 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = rot[:, k_hf], pos[:, k_hf], 1.0
    Trf = np.eye(4)
    Trf[:3, :3], Trf[:3, 3] = rot[0, k_rf], pos[0, k_rf]
    np.testing.assert_allclose(np.linalg.inv(Trf) @ T, kin.fk(Q), atol=1e-6)


def test_order_must_put_parents_first(robot):
    doc = read_urdf(robot.urdf_path)
    names = doc.subtree(doc.base)[1:]
    with pytest.raises(ServiceError, match="does not follow its parent"):
        KinematicTree.from_urdf(doc, names[::-1])
