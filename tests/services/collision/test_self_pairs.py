"""Self-collision pairs: which are checked, and their grids against the reference."""

from __future__ import annotations

import numpy as np
import pytest

from bt_manip.services.base import CollisionContext
from tests.services.collision.scenes import (
    HAND_IN_LINK0,
    HAND_IN_LINK1,
    clutter,
)


@pytest.mark.parametrize("q, link", [(HAND_IN_LINK0, "panda_link0"), (HAND_IN_LINK1, "panda_link1")])
def test_self_collision(scene, q, link):
    assert not scene.valid(q)
    contacts = scene.contacts(q)
    assert [(c.a, c.b) for c in contacts] == [(link, "panda_hand")]
    assert contacts[0].distance < 0
    assert scene.valid(q, CollisionContext(allowed=frozenset({("panda_hand", link)})))


def test_excluded_self_pairs_are_adjacency_and_fingers(scene):
    ex = set(scene.excluded_self_pairs)
    assert ("panda_link0", "panda_link1") in ex
    assert ("panda_hand", "panda_link7") in ex  # through the geometry-less panda_link8
    assert ("panda_leftfinger", "panda_rightfinger") in ex
    assert ("panda_link0", "panda_link2") not in ex
    assert ("panda_link5", "panda_link7") not in ex
    assert len(ex) == 11


def test_wrist_self_pairs_match_reference(scene, robot):
    """Joints 6 and 7 sweep the hand past link 5: the grid proofs (apart / in contact) agree with pybullet."""
    rng = np.random.default_rng(21)
    Q = np.tile(robot.home, (400, 1))
    Q[:, 5] = rng.uniform(robot.lower[5], robot.upper[5], 400)
    Q[:, 6] = rng.uniform(robot.lower[6], robot.upper[6], 400)
    fast = scene.valid(Q)
    ref = np.array([scene.valid_reference(q) for q in Q])
    assert np.array_equal(fast, ref)
    assert 0 < (~fast).sum() < 400  # both classes
    # outside the joint limits the grid is not used (no claim either way)
    q = robot.home.copy()
    q[5] = robot.upper[5] + 0.3
    assert scene.valid(q) == scene.valid_reference(q)


def test_fingers_beyond_the_grids_match_reference(scene, robot):
    """Fingers outside the URDF's range (MBM's 0.065 m): the hand-only pairs are decided once per finger
    vector (memoised), with the same answers as pybullet asked about every pair."""
    clutter(scene)
    rng = np.random.default_rng(31)
    Q = rng.uniform(robot.lower, robot.upper, (120, robot.dof))
    for fingers in ((0.065, 0.065), (0.0, 0.0), (0.04, 0.04)):
        fast = scene.valid(Q, fingers=fingers)
        ref = np.array([scene.valid_reference(q, fingers=fingers) for q in Q])
        assert np.array_equal(fast, ref), fingers
        assert scene.valid(Q[0], fingers=fingers) == ref[0]
