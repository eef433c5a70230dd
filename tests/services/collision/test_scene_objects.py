"""The planning scene's objects: add, replace, remove, meshes, attach and detach."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bt_manip.geometry import Pose, quat_from_axis_angle
from bt_manip.msgs import CollisionObject, PickupGoal
from bt_manip.services.base import CollisionContext
from bt_manip.services.contexts import stage_context
from tests.services.collision.scenes import (
    held_object,
)


def test_attached_object_moves_and_collides(scene, robot):
    obj = held_object(scene, robot)
    scene.attach("bar", robot.home)
    assert scene.attached_objects() == ["bar"]
    assert scene.object_names() == ["bar"]
    assert scene.valid(robot.home)  # the hand holds it: attach link and touch links are exempt
    q2 = robot.home.copy()
    q2[0] += 0.6
    assert scene.valid(q2)
    pose2 = scene.object_pose("bar")  # follows the last checked q
    rz = Pose.of((0, 0, 0), quat_from_axis_angle((0, 0, 1), 0.6))
    expect = rz @ obj.pose
    assert np.allclose(pose2.p, expect.p, atol=1e-6)
    # an obstacle where the bar's lower end is at q2, far from the arm
    end = pose2.apply([0.0, 0.0, -0.08])
    scene.add_object(CollisionObject("post", "box", (0.04, 0.04, 0.04), Pose.of(end - (0, 0, 0.01))))  # 1 cm in
    assert scene.valid(robot.home)
    assert not scene.valid(q2)
    assert {(c.a, c.b) for c in scene.contacts(q2)} == {("bar", "post")}
    # the bar's own padding (place_padding)
    scene.move_object("post", Pose.of(end - (0, 0, 0.02 + 0.02)))  # 2 cm below the bar
    assert scene.valid(q2)
    assert not scene.valid(q2, CollisionContext(attached_padding=0.03))
    assert scene.valid(q2, CollisionContext(attached_padding=0.03).with_allowed(("bar", "post")))
    # lift rule: the attached object may touch the support
    lift = stage_context(robot, PickupGoal(collision_object_name="bar", collision_support_surface_name="post"), "lift")
    assert scene.valid(q2, replace(lift, attached_padding=0.03))


def test_detach_at_new_pose(scene, robot):
    held_object(scene, robot)
    scene.attach("bar", robot.home)
    q2 = robot.home.copy()
    q2[0] -= 0.5
    pose = scene.detach("bar", q2)
    assert scene.attached_objects() == []
    rz = Pose.of((0, 0, 0), quat_from_axis_angle((0, 0, 1), -0.5))
    before = scene.link_poses(robot.home)["panda_grasptarget"]
    assert np.allclose(pose.p, rz.apply(before.p - (0, 0, 0.05)), atol=1e-6)
    assert scene.object_pose("bar") == pose
    scene.valid(robot.home)  # moving the arm away leaves it there
    assert scene.object_pose("bar") == pose
    # now an ordinary obstacle: far from the arm at home; at q2 the open fingers (2.5 cm from
    # its sides) are within the 2 cm padding, no longer exempt as touch links of a held object
    assert scene.valid(robot.home)
    assert not scene.valid(q2)
    assert {c.b for c in scene.contacts(q2)} == {"bar"}
    assert scene.valid(q2, CollisionContext(default_padding=0.0))


def test_objects_add_replace_remove_and_meshes(scene, robot):
    scene.add_object(CollisionObject("s", "sphere", (0.05,), Pose.of((0.307, 0.0, 0.45))))
    assert not scene.valid(robot.home)  # fingertips at z ~0.485: 3.5 cm from the sphere centre
    scene.add_object(CollisionObject("s", "sphere", (0.05,), Pose.of((2.0, 0.0, 0.45))))  # replace
    assert scene.object_names() == ["s"]
    assert scene.valid(robot.home)
    scene.remove_object("s")
    assert scene.object_names() == []
    scene.add_object(CollisionObject("cube", "mesh", (), Pose.of((0.307, 0.0, 0.45)), mesh="cube_small.urdf"))
    scene.add_object(CollisionObject("duck", "mesh", (), Pose.of((2.0, 0.0, 0.0)), mesh="duck_vhacd.obj", scale=1.0))
    assert not scene.valid(robot.home)
    assert {c.b for c in scene.contacts(robot.home)} == {"cube"}
    assert scene.object_pose("cube").position == pytest.approx((0.307, 0.0, 0.45))
    scene.move_object("cube", Pose.of((2.0, 1.0, 0.0)))
    assert scene.valid(robot.home)
    scene.move_object("duck", Pose.of((0.307, 0.0, 0.45)))
    assert not scene.valid(robot.home)
