"""Pair tables kept across attach and detach."""

from __future__ import annotations

import numpy as np

from bt_manip.geometry import Pose
from bt_manip.msgs import CollisionObject
from bt_manip.services.base import CollisionContext
from tests.services.collision.scenes import (
    clutter,
    held_object,
)


def test_pair_tables_kept_across_attach_and_detach_give_the_reference_answers(scene, robot):
    """The frames of an earlier object composition are reused when the scene comes back to it (an
    attach then a detach; a move): the answers stay the reference ones, with the object where it
    was detached, at another attach pose, and after an object is replaced by another shape."""
    clutter(scene)
    held_object(scene, robot)
    rng = np.random.default_rng(13)
    Q = rng.uniform(robot.lower, robot.upper, (120, robot.dof))
    ctx = CollisionContext(attached_padding=0.01)

    def same() -> None:
        assert np.array_equal(scene.valid(Q, ctx), [scene.valid_reference(q, ctx) for q in Q])
        hand = Pose.of((0.55, 0.0, 0.1), (1.0, 0.0, 0.0, 0.0))
        assert scene.hand_valid(hand, robot.hand_posture("open"), ctx) == (not scene.hand_contacts(
            hand, robot.hand_posture("open"), ctx))

    same()
    q2 = robot.home.copy()
    q2[0] += 0.5
    for q in (robot.home, q2, robot.home):  # attach at home twice: the second finds its tables kept
        scene.attach("bar", q)
        same()
        scene.detach("bar", q2)  # the bar stays where the hand put it
        same()
    scene.move_object("box1", Pose.of((0.5, 0.1, 0.06)))
    same()
    scene.add_object(CollisionObject("box1", "cylinder", (0.05, 0.2), Pose.of((0.5, 0.1, 0.1))))  # replaced
    same()
    assert len(scene._frame_memo) <= 8
