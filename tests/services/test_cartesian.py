"""InterpolatedIK: straight hand lines, stop reasons, the 5 mm line tolerance, reversed approaches."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bt_manip.errors import ServiceError
from bt_manip.services.base import CartesianPlanner, CollisionContext, Contact, StopReason
from bt_manip.services.cartesian import InterpolatedIK
from bt_manip.services.kinematics import TorchKinematics, rotation_angle


class FloorScene:
    """A stub planning scene: a configuration collides when the hand_frame is below ``z_min``."""

    def __init__(self, kin: TorchKinematics, z_min: float) -> None:
        self.kin = kin
        self.z_min = z_min
        self.calls: list[tuple[int, CollisionContext | None, object]] = []

    def valid(self, q, ctx=None, fingers=None):
        q = np.asarray(q)
        self.calls.append((len(np.atleast_2d(q)), ctx, fingers))
        ok = self.kin.fk(np.atleast_2d(q))[:, 2, 3] >= self.z_min
        return ok if q.ndim == 2 else bool(ok[0])

    def contacts(self, q, ctx=None, fingers=None):
        return [Contact("panda_grasptarget", "floor", float(self.kin.fk(q)[2, 3] - self.z_min))]


def planner(robot, kin, z_min=-10.0, **kw):
    scene = FloorScene(kin, z_min)
    return InterpolatedIK(robot, kin, scene, **kw), scene


def line_deviation(kin, path, start, direction, sub=10):
    """Largest distance (m) of the hand from the line, over the path densely interpolated in joint space."""
    t = np.linspace(0.0, 1.0, sub, endpoint=False)
    dense = (path[:-1, None] + t[None, :, None] * np.diff(path, axis=0)[:, None]).reshape(-1, path.shape[1])
    dense = np.vstack([dense, path[-1:]])
    p = kin.fk(dense)[:, :3, 3] - start
    along = p @ direction
    return float(np.max(np.linalg.norm(p - along[:, None] * direction, axis=1))), dense


def test_is_a_cartesian_planner(robot, kin):
    assert isinstance(planner(robot, kin)[0], CartesianPlanner)


def test_complete_line_in_robot_frame_stays_on_the_line(robot, kin):
    cart, scene = planner(robot, kin)
    t0 = kin.fk(robot.home)
    res = cart.line(robot.home, [2.0, 0.0, 0.0], 0.1)
    assert res.reason is StopReason.COMPLETE and res.message == ""
    assert res.distance == pytest.approx(0.1) and res.requested == pytest.approx(0.1)
    assert res.path.shape == (11, 7) and np.array_equal(res.path[0], robot.home)
    assert len(res.poses) == 11
    for pose, q in zip(res.poses, res.path, strict=True):  # the poses are the FK of the path
        assert np.allclose(pose.matrix(), kin.fk(q), atol=1e-9)
    assert np.allclose(res.poses[-1].p, t0[:3, 3] + [0.1, 0.0, 0.0], atol=1e-3)
    steps = np.linalg.norm(np.diff([p.p for p in res.poses], axis=0), axis=1)
    assert np.all(steps <= 0.01 + 1e-3)
    dev, dense = line_deviation(kin, res.path, t0[:3, 3], np.array([1.0, 0.0, 0.0]))
    assert dev <= 0.005
    assert np.max(rotation_angle(t0[:3, :3], kin.fk(dense)[:, :3, :3])) <= 0.01
    assert np.max(np.abs(np.diff(res.path, axis=0))) <= cart.max_joint_step
    assert scene.calls[-1][0] == 11  # one batched validity query for the whole line


def test_longer_diagonal_line_within_5mm(robot, kin):
    q = np.array([0.3, 0.2, -0.1, -2.0, 0.1, 2.2, 0.5])
    cart, _ = planner(robot, kin)
    direction = np.array([-1.0, 1.0, 1.0]) / np.sqrt(3)
    res = cart.line(q, direction, 0.25)
    assert res.reason is StopReason.COMPLETE
    assert len(res.path) == 26
    dev, _ = line_deviation(kin, res.path, kin.fk(q)[:3, 3], direction)
    assert dev <= 0.005


def test_stops_at_an_obstacle_with_reason_and_distance(robot, kin):
    z0 = kin.fk(robot.home)[2, 3]
    cart, _ = planner(robot, kin, z_min=0.1)
    res = cart.line(robot.home, [0.0, 0.0, -1.0], 0.5, ctx=CollisionContext(), fingers=(0.04, 0.04))
    assert res.reason is StopReason.COLLISION
    expected = np.floor((z0 - 0.1) / 0.01) * 0.01  # the last 1 cm step above z = 0.1
    assert res.distance == pytest.approx(expected, abs=1e-9)
    assert len(res.path) == round(expected / 0.01) + 1
    assert kin.fk(res.path[-1])[2, 3] >= 0.1
    assert "panda_grasptarget-floor" in res.message
    assert res.requested == 0.5


def test_context_and_fingers_reach_the_scene(robot, kin):
    cart, scene = planner(robot, kin)
    ctx = CollisionContext(allowed=frozenset({("cup", "panda_hand")}))
    cart.line(robot.home, [0, 0, 1], 0.02, ctx=ctx, fingers=(0.01, 0.01))
    assert scene.calls[-1][1] is ctx and scene.calls[-1][2] == (0.01, 0.01)


def test_anchor_in_collision_gives_an_empty_path(robot, kin):
    cart, _ = planner(robot, kin, z_min=1.0)
    res = cart.line(robot.home, [0, 0, 1], 0.1)
    assert res.reason is StopReason.COLLISION and res.path.shape == (0, 7) and res.distance == 0.0
    assert "the anchor" in res.message


def test_an_anchor_touching_by_less_than_anchor_contact_may_move_away(robot, kin):
    z = float(kin.fk(robot.home)[2, 3])
    cart, _ = planner(robot, kin, z_min=z + 0.001)  # the start 1 mm into the floor
    assert cart.line(robot.home, [0, 0, 1], 0.05).reason is StopReason.COLLISION  # the default: no contact
    up = cart.line(robot.home, [0, 0, 1], 0.05, anchor_contact=0.002)
    assert up.reason is StopReason.COMPLETE and up.distance == pytest.approx(0.05)
    assert np.array_equal(up.path[0], robot.home)
    sideways = cart.line(robot.home, [1, 0, 0], 0.05, anchor_contact=0.002)  # not moving away: stays in contact
    assert sideways.reason is StopReason.COLLISION and sideways.path.shape == (0, 7)
    deep, _ = planner(robot, kin, z_min=z + 0.005)  # 5 mm into it: beyond the tolerance
    res = deep.line(robot.home, [0, 0, 1], 0.05, anchor_contact=0.002)
    assert res.reason is StopReason.COLLISION and "the anchor" in res.message


def test_hand_frame_direction_and_reverse(robot, kin):
    cart, _ = planner(robot, kin)
    t0 = kin.fk(robot.home)
    approach = np.array(robot.hand.hand_approach_direction)
    fwd = cart.line(robot.home, approach, 0.08, frame="hand")
    back = cart.line(robot.home, approach, 0.08, frame="hand", reverse=True)
    assert fwd.reason is back.reason is StopReason.COMPLETE
    assert np.allclose(fwd.poses[-1].p, t0[:3, 3] + 0.08 * (t0[:3, :3] @ approach), atol=1e-3)
    assert np.array_equal(back.path, fwd.path[::-1])
    assert np.array_equal(back.path[-1], robot.home)  # reversed: ends at the anchor
    assert back.poses[0] == fwd.poses[-1] and back.distance == fwd.distance


def test_joint_limits_stop_out_of_reach(robot, kin):
    tight = dataclasses.replace(robot, lower=robot.home - 0.05, upper=robot.home + 0.05)
    tkin = TorchKinematics(tight)
    cart = InterpolatedIK(tight, tkin, FloorScene(tkin, -10.0))
    res = cart.line(tight.home, [0.0, 0.0, -1.0], 0.3)
    assert res.reason is StopReason.OUT_OF_REACH
    assert 0.0 < res.distance < 0.3 and "joint limit of" in res.message
    assert tight.within_limits(res.path)
    outside = cart.line(tight.home + 0.1, [0, 0, 1], 0.1)
    assert outside.reason is StopReason.OUT_OF_REACH and len(outside.path) == 0


def test_inconsistent_jump_is_unfeasible(robot, kin):
    cart, _ = planner(robot, kin, max_joint_step=1e-4)
    res = cart.line(robot.home, [1, 0, 0], 0.05)
    assert res.reason is StopReason.UNFEASIBLE and "would jump" in res.message
    assert len(res.path) == 1 and res.distance == 0.0


def test_beyond_the_workspace_stops_short(robot, kin):
    cart, _ = planner(robot, kin)
    res = cart.line(robot.home, [1, 0, 0], 1.0)
    assert res.reason in (StopReason.UNFEASIBLE, StopReason.OUT_OF_REACH)
    assert 0.2 < res.distance < 0.6  # the Panda reaches ~0.85 m from its base
    assert res.message


def test_zero_distance_and_bad_arguments(robot, kin):
    cart, _ = planner(robot, kin)
    res = cart.line(robot.home, [0, 0, 1], 0.0)
    assert res.reason is StopReason.COMPLETE and len(res.path) == 1 and res.distance == 0.0
    with pytest.raises(ServiceError, match="non-zero 3-vector"):
        cart.line(robot.home, [0, 0, 0], 0.1)
    with pytest.raises(ServiceError, match="distance must be a finite number >= 0"):
        cart.line(robot.home, [0, 0, 1], -0.1)
    with pytest.raises(ServiceError, match="frame must be one of 'robot', 'hand', got 'world'"):
        cart.line(robot.home, [0, 0, 1], 0.1, frame="world")
    with pytest.raises(ServiceError, match=r"finite \(7,\) joint vector"):
        cart.line(robot.home[:6], [0, 0, 1], 0.1)


def test_with_the_pybullet_planning_scene(robot, kin):
    from bt_manip.geometry import Pose
    from bt_manip.msgs import CollisionObject
    from bt_manip.services.collision import PybulletPlanningScene

    scene = PybulletPlanningScene(robot)
    try:
        hand = kin.fk(robot.home)[:3, 3]
        scene.add_object(CollisionObject("block", "box", (0.2, 0.2, 0.1), Pose.of((hand[0], hand[1], 0.2))))
        cart = InterpolatedIK(robot, kin, scene)
        res = cart.line(robot.home, [0.0, 0.0, -1.0], 0.3)
        assert res.reason is StopReason.COLLISION and "block" in res.message
        # the block's top is at z = 0.25, 0.235 m below the hand frame; the fingers and padding stop it earlier
        assert 0.1 < res.distance < 0.235
        assert np.all(scene.valid(res.path))
        nxt = kin.ik([res.poses[-1].translated([0, 0, -0.01])], q_near=res.path[-1])
        assert not scene.valid(nxt.solutions[0])
    finally:
        scene.close()


# --------------------------------------------------------------------------- batched lines
def assert_same(b, s):
    assert b.reason is s.reason and b.message == s.message
    assert b.distance == pytest.approx(s.distance, abs=1e-12) and b.requested == s.requested
    assert b.path.shape == s.path.shape and np.allclose(b.path, s.path, atol=1e-9)
    assert b.poses == s.poses


def test_lines_equal_single_lines(robot, kin):
    cart, scene = planner(robot, kin, z_min=0.1)
    q2 = np.array([0.3, 0.2, -0.1, -2.0, 0.1, 2.2, 0.5])
    anchors = np.stack([robot.home, q2, robot.home, q2, robot.home])
    directions = np.array([[1.0, 0.0, 0.0], [-1.0, 1.0, 1.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    distances = np.array([0.1, 0.25, 0.5, 0.0, 1.0])  # complete, complete, collision, zero, beyond reach
    scene.calls.clear()
    batch = cart.lines(anchors, directions, distances, ctx=CollisionContext(), fingers=(0.04, 0.04))
    assert len(scene.calls) == 1 and scene.calls[0][0] > sum(len(b.path) for b in batch)  # one query for all
    single = [cart.line(q, d, float(x), ctx=CollisionContext(), fingers=(0.04, 0.04))
              for q, d, x in zip(anchors, directions, distances, strict=True)]
    assert [b.reason for b in batch] == [StopReason.COMPLETE, StopReason.COMPLETE, StopReason.COLLISION,
                                         StopReason.COMPLETE, single[4].reason]
    assert single[4].reason in (StopReason.UNFEASIBLE, StopReason.OUT_OF_REACH)
    for b, s in zip(batch, single, strict=True):
        assert_same(b, s)
    for q, d, b in zip(anchors[:2], directions[:2], batch[:2], strict=True):  # the 5 mm line tolerance
        d = d / np.linalg.norm(d)
        assert line_deviation(kin, b.path, kin.fk(q)[:3, 3], d)[0] <= 0.005


def test_lines_in_the_hand_frame_reversed(robot, kin):
    cart, scene = planner(robot, kin)
    q2 = np.array([0.3, 0.2, -0.1, -2.0, 0.1, 2.2, 0.5])
    approach = np.array(robot.hand.hand_approach_direction)
    batch = cart.lines(np.stack([robot.home, q2]), approach, 0.08, frame="hand", reverse=True)
    for q, b in zip([robot.home, q2], batch, strict=True):
        assert_same(b, cart.line(q, approach, 0.08, frame="hand", reverse=True))
        assert np.array_equal(b.path[-1], q)
        t0 = kin.fk(q)
        assert np.allclose(b.poses[0].p, t0[:3, 3] + 0.08 * (t0[:3, :3] @ approach), atol=1e-3)


def test_lines_stop_at_joint_limits_independently(robot):
    tight = dataclasses.replace(robot, lower=robot.home - 0.05, upper=robot.home + 0.05)
    tkin = TorchKinematics(tight)
    cart = InterpolatedIK(tight, tkin, FloorScene(tkin, -10.0))
    anchors = np.stack([tight.home, tight.home + 0.1, tight.home])
    batch = cart.lines(anchors, np.array([[0, 0, -1.0], [0, 0, 1.0], [0, 0, 1.0]]), [0.3, 0.1, 0.02])
    assert batch[0].reason is StopReason.OUT_OF_REACH and 0.0 < batch[0].distance < 0.3
    assert batch[1].reason is StopReason.OUT_OF_REACH and len(batch[1].path) == 0
    for b, q, d, x in zip(batch, anchors, [[0, 0, -1.0], [0, 0, 1.0], [0, 0, 1.0]], [0.3, 0.1, 0.02], strict=True):
        assert_same(b, cart.line(q, d, x))


def test_lines_bad_arguments(robot, kin):
    cart, _ = planner(robot, kin)
    two = np.stack([robot.home, robot.home])
    assert cart.lines(np.zeros((0, 7)), [0, 0, 1], 0.1) == []
    with pytest.raises(ServiceError, match=r"finite \(N, 7\) joint vectors"):
        cart.lines(robot.home, [0, 0, 1], 0.1)
    with pytest.raises(ServiceError, match="non-zero 3-vector or"):
        cart.lines(two, [[0, 0, 1], [0, 0, 0]], 0.1)
    with pytest.raises(ServiceError, match="non-zero 3-vector or"):
        cart.lines(two, [[0, 0, 1]] * 3, 0.1)
    with pytest.raises(ServiceError, match="distances must be a finite number >= 0"):
        cart.lines(two, [0, 0, 1], [0.1, -0.1])
    with pytest.raises(ServiceError, match="frame must be one of"):
        cart.lines(two, [0, 0, 1], 0.1, frame="world")


def test_anchor_a_hair_beyond_a_limit_is_taken_as_on_it(robot, kin):
    """A measured configuration that overshoots a joint limit by a few mrad still anchors a line."""
    cart, _ = planner(robot, kin)
    q = robot.home.copy()
    q[6] = robot.upper[6] + 0.003
    res = cart.line(q, [0.0, 0.0, 1.0], 0.05)
    assert res.reason is StopReason.COMPLETE and res.distance == pytest.approx(0.05)
    assert robot.within_limits(res.path) and res.path[0][6] == pytest.approx(robot.upper[6])
    q[6] = robot.upper[6] + 0.06
    assert cart.line(q, [0.0, 0.0, 1.0], 0.05).reason is StopReason.OUT_OF_REACH


def test_a_result_copies_and_pickles_with_its_poses_and_without_its_planner(robot, kin):
    import copy
    import pickle

    cart, _ = planner(robot, kin)
    res = cart.line(robot.home, [0.0, 0.0, 1.0], 0.05)
    for twin in (copy.deepcopy(res), pickle.loads(pickle.dumps(res))):
        assert twin.pose_fn is None and np.array_equal(twin.path, res.path)
        assert len(twin.poses) == len(res.poses) == len(res.path)
        assert all(np.allclose(a.matrix(), b.matrix()) for a, b in zip(twin.poses, res.poses, strict=True))
