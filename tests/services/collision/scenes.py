"""Scenes shared by the planning-scene tests."""

from __future__ import annotations

import numpy as np
import pytest

from bt_manip.geometry import Pose
from bt_manip.msgs import CollisionObject
from bt_manip.services.base import CollisionContext
from bt_manip.services.collision import PybulletPlanningScene

# The arm folded down through the table top (hand at about (0.56, -0.13, -0.09)), free of self-collision.
FOLDED = np.array([0.0, 1.71, -0.74, -0.94, 1.61, 0.87, -0.74])
# The hand driven into the base (panda_link0) / the first link (panda_link1).
HAND_IN_LINK0 = np.array([2.072, 0.997, 0.079, -2.517, 1.131, 2.048, 1.329])
HAND_IN_LINK1 = np.array([2.843, -0.396, 1.827, -2.998, 0.766, 0.991, -2.367])
TABLE = CollisionObject("table", "box", (0.8, 1.2, 0.04), Pose.of((0.55, 0.0, -0.02)), is_support=True)


def clutter(scene: PybulletPlanningScene) -> None:
    scene.add_object(TABLE)
    rng = np.random.default_rng(7)
    for k in range(6):
        x, y = rng.uniform(0.4, 0.7), rng.uniform(-0.3, 0.3)
        if k % 2:
            scene.add_object(CollisionObject(f"box{k}", "box", (0.05, 0.05, 0.12), Pose.of((x, y, 0.06))))
        else:
            scene.add_object(CollisionObject(f"cyl{k}", "cylinder", (0.03, 0.15), Pose.of((x, y, 0.075))))
    scene.add_object(CollisionObject("wall", "box", (0.04, 1.2, 0.8), Pose.of((0.95, 0.0, 0.4))))


def plate_under_hand(scene: PybulletPlanningScene, robot, gap: float) -> None:
    """A plate below the hand at home, moved so that its closest robot link is ``gap`` away."""
    plate = CollisionObject("plate", "box", (0.12, 0.12, 0.02), Pose.of((0.307, 0.0, 0.3)))
    scene.add_object(plate)
    far = CollisionContext(default_padding=0.5)
    d = min(c.distance for c in scene.contacts(robot.home, far))
    scene.move_object("plate", Pose.of((0.307, 0.0, 0.3 + d - gap)))
    d2 = min(c.distance for c in scene.contacts(robot.home, far))
    assert d2 == pytest.approx(gap, abs=1e-3)


def held_object(scene: PybulletPlanningScene, robot) -> CollisionObject:
    """A 3 x 3 x 16 cm bar between the open fingers at home, reaching 8 cm below the grasp frame."""
    gt = scene.link_poses(robot.home)["panda_grasptarget"]
    obj = CollisionObject("bar", "box", (0.03, 0.03, 0.16), Pose.of(gt.p - (0, 0, 0.05)))
    scene.add_object(obj)
    return obj
