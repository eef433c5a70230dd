"""The compiled broad phase (services/collision/kernel.py) against the numpy path and pybullet's answers."""

from __future__ import annotations

import numpy as np
import pytest

from bt_manip.geometry import Pose
from bt_manip.msgs import CollisionObject
from bt_manip.services.base import ALL, CollisionContext
from bt_manip.services.collision import PybulletPlanningScene
from bt_manip.services.collision import kernel as ck

OBJECTS = (
    CollisionObject("table", "box", (0.8, 1.2, 0.04), Pose.of((0.55, 0.0, -0.02)), is_support=True),
    CollisionObject("shelf", "box", (0.3, 0.6, 0.02), Pose.of((0.5, 0.0, 0.45), (0.0, 0.0, 0.38, 0.92))),
    CollisionObject("post", "cylinder", (0.03, 0.5), Pose.of((0.45, 0.25, 0.25))),
    CollisionObject("lying", "cylinder", (0.04, 0.4), Pose.of((0.35, -0.3, 0.3), (0.7071, 0.0, 0.0, 0.7071))),
    CollisionObject("ball", "sphere", (0.08,), Pose.of((0.3, 0.3, 0.5))),
    CollisionObject("wall", "box", (0.04, 1.2, 0.8), Pose.of((0.9, 0.0, 0.4))),
)
CONTEXTS = (
    CollisionContext(),
    CollisionContext(default_padding=0.0),
    CollisionContext(default_padding=0.03, allowed=frozenset({("table", ALL), ("panda_link7", "panda_hand")})),
)


@pytest.fixture(scope="module")
def scenes(robot):
    fast, ref = PybulletPlanningScene(robot), PybulletPlanningScene(robot, compiled=False)
    assert fast.compiled and not ref.compiled
    for s in (fast, ref):
        for o in OBJECTS:
            s.add_object(o)
    yield fast, ref
    fast.close()
    ref.close()


def test_kernel_matches_numpy_and_pybullet(scenes, robot):
    fast, ref = scenes
    rng = np.random.default_rng(41)
    Q = rng.uniform(robot.lower, robot.upper, (300, robot.dof))
    for ctx in CONTEXTS:
        for fingers in (None, (0.065, 0.065), (0.0, 0.0)):
            a, b = fast.valid(Q, ctx, fingers), ref.valid(Q, ctx, fingers)
            assert np.array_equal(a, b), (ctx, fingers)
            assert 0.05 < a.mean() < 0.95  # both classes present
            truth = [ref.valid_reference(q, ctx, fingers) for q in Q[:60]]
            assert np.array_equal(a[:60], truth)
            assert [fast.valid(q, ctx, fingers) for q in Q[:20]] == list(a[:20])


def test_verdicts_are_proofs(scenes, robot):
    """FREE and CONTACT verdicts agree with pybullet asked about every pair; most are decided."""
    fast, _ = scenes
    rng = np.random.default_rng(42)
    Q = rng.uniform(robot.lower, robot.upper, (200, robot.dof))
    ctx = CollisionContext(default_padding=0.0)
    pairs, fr = fast._pairs("arm", ctx), fast._frame("arm")
    f = np.asarray(fast.fingers)
    status, cand, worst = ck.classify(Q, f, False, *_args(fast, fr, pairs))
    assert worst == ck.CONTACT
    truth = np.array([fast.valid_reference(q, ctx) for q in Q])
    assert set(np.unique(status)) <= {ck.FREE, ck.CONTACT, ck.UNDECIDED}
    assert truth[status == ck.FREE].all()
    assert not truth[status == ck.CONTACT].any()
    assert (status != ck.UNDECIDED).mean() > 0.5
    assert not cand[status != ck.UNDECIDED].any() and cand[status == ck.UNDECIDED].any(axis=1).all()
    # stop: nothing is looked at after the first contact
    status_s, _, _ = ck.classify(Q, f, True, *_args(fast, fr, pairs))
    free = np.flatnonzero(status == ck.FREE)
    assert ck.classify(Q[free], f, False, *_args(fast, fr, pairs))[2] == ck.FREE
    first = int(np.flatnonzero(status == ck.CONTACT)[0])
    assert status_s[first] == ck.CONTACT and (status_s[first + 1:] == ck.UNCHECKED).all()
    assert np.array_equal(status_s[:first], status[:first])


def _args(scene, fr, pairs):
    return scene._kernel_args(fr, pairs)


def test_attached_object_matches_numpy(robot):
    scenes = [PybulletPlanningScene(robot), PybulletPlanningScene(robot, compiled=False)]
    try:
        for s in scenes:
            for o in OBJECTS[:3]:
                s.add_object(o)
            T = s.link_poses(robot.home)[robot.hand.attach_link]
            bar = CollisionObject("bar", "box", (0.04, 0.3, 0.04), Pose.of(T.position, T.orientation))
            s.add_object(bar)
            s.attach("bar", robot.home)
        rng = np.random.default_rng(43)
        Q = rng.uniform(robot.lower, robot.upper, (200, robot.dof))
        ctx = CollisionContext(attached_padding=0.01)
        a, b = scenes[0].valid(Q, ctx), scenes[1].valid(Q, ctx)
        assert np.array_equal(a, b)
        assert np.array_equal(a[:50], [scenes[1].valid_reference(q, ctx) for q in Q[:50]])
    finally:
        for s in scenes:
            s.close()


def test_motion_checker_follows_the_scene(robot):
    scene = PybulletPlanningScene(robot)
    try:
        for o in OBJECTS:
            scene.add_object(o)
        ctx = CollisionContext(default_padding=0.0)
        check = scene.motion_checker(ctx)
        rng = np.random.default_rng(44)
        t = np.linspace(0.0, 1.0, 20)[:, None]
        motions = []
        for _ in range(40):
            a = rng.uniform(robot.lower, robot.upper)
            motions.append(a + t * (rng.normal(0.0, 0.3, robot.dof)))
        verdicts = [check(Q) for Q in motions]
        assert verdicts == [scene.motion_free(Q, ctx) for Q in motions]
        assert set(verdicts) == {True, False}
        # moved and removed objects: the checker still answers for the scene as it is now
        scene.move_object("wall", Pose.of((0.3, 0.0, 0.4)))
        scene.valid(robot.home, ctx)  # rebuilds the caches the checker was made with
        moved = [check(Q) for Q in motions]
        assert moved == [scene.motion_free(Q, ctx) for Q in motions]
        assert moved != verdicts
        for name in scene.object_names():
            scene.remove_object(name)
        assert all(check(Q) == bool(scene.valid(Q, ctx).all()) for Q in motions)
        assert scene.motion_checker(CollisionContext(ignore_all=True))(motions[0])
    finally:
        scene.close()


def test_floating_hand_matches_numpy(robot):
    """hand_valid through the kernel: the same answers as the numpy path, with and without a held object."""
    scenes = [PybulletPlanningScene(robot), PybulletPlanningScene(robot, compiled=False)]
    try:
        rng = np.random.default_rng(45)
        poses = [Pose.of(rng.uniform((0.2, -0.4, 0.0), (0.8, 0.4, 0.6)), q / np.linalg.norm(q))
                 for q in rng.normal(size=(300, 4))]
        for s in scenes:
            for o in OBJECTS:
                s.add_object(o)
        fingers = [robot.hand_posture("open"), robot.hand_posture("closed")]
        ctx = CollisionContext(default_padding=0.01)
        got = [[s.hand_valid(p, f, ctx) for p in poses for f in fingers] for s in scenes]
        assert got[0] == got[1]
        assert 0.1 < np.mean(got[0]) < 0.9
        for s in scenes:
            T = s.link_poses(robot.home)[robot.hand.attach_link]
            s.add_object(CollisionObject("bar", "box", (0.04, 0.3, 0.04), Pose.of(T.position, T.orientation)))
            s.attach("bar", robot.home)
        held = [[s.hand_valid(p, fingers[1], ctx) for p in poses] for s in scenes]
        assert held[0] == held[1]
        assert np.mean(held[0]) < np.mean(got[0][1::2])  # the bar takes room
    finally:
        for s in scenes:
            s.close()
