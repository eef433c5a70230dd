"""The numpy broad phase and proofs against the single-configuration path and the reference."""

from __future__ import annotations

import numpy as np

from bt_manip.geometry import Pose
from bt_manip.msgs import CollisionObject
from bt_manip.services.base import ALL, CollisionContext
from tests.services.collision.scenes import (
    clutter,
    held_object,
)


def test_batched_equals_single_and_reference(scene, robot):
    clutter(scene)
    rng = np.random.default_rng(11)
    Q = rng.uniform(robot.lower, robot.upper, (300, robot.dof))
    batch = scene.valid(Q)
    assert batch.shape == (300,) and batch.dtype == bool
    single = np.array([scene.valid(q) for q in Q])
    ref = np.array([scene.valid_reference(q) for q in Q])
    assert np.array_equal(batch, single)
    assert np.array_equal(batch, ref)
    assert 0.2 < batch.mean() < 0.95  # both classes present
    ctx = CollisionContext(default_padding=0.0, allowed=frozenset({("table", ALL)}))
    assert np.array_equal(scene.valid(Q, ctx), [scene.valid_reference(q, ctx) for q in Q])
    assert scene.valid(np.zeros((0, robot.dof))).shape == (0,)


def test_batched_with_attached_matches_reference(scene, robot):
    held_object(scene, robot)
    scene.attach("bar", robot.home)
    clutter(scene)
    rng = np.random.default_rng(12)
    Q = rng.uniform(robot.lower, robot.upper, (150, robot.dof))
    ctx = CollisionContext(attached_padding=0.01)
    assert np.array_equal(scene.valid(Q, ctx), [scene.valid_reference(q, ctx) for q in Q])


def test_contact_proofs_are_contacts(scene, robot):
    """Every configuration the inner-sphere proofs call in contact is in contact for pybullet, and they
    settle a good share of the colliding ones (boxes, cylinders and a sphere, zero and default padding)."""
    clutter(scene)
    scene.add_object(CollisionObject("ball", "sphere", (0.08,), Pose.of((0.3, 0.3, 0.4))))
    rng = np.random.default_rng(32)
    Q = rng.uniform(robot.lower, robot.upper, (400, robot.dof))
    for ctx in (CollisionContext(), CollisionContext(default_padding=0.0)):
        pairs = scene._pairs("arm", ctx)
        assert pairs.proof is not None
        rot, pos = scene._robot_fk(Q, np.asarray(scene.fingers))
        proven = scene._contact_proof(scene._frame("arm"), pairs, rot, pos)
        ref = np.array([scene.valid_reference(q, ctx) for q in Q])
        assert not np.any(proven & ref)
        assert proven.sum() > 0.3 * (~ref).sum()
