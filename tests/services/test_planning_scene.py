"""Tests of the pybullet planning scene (headless, seeded)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bt_manip.errors import ServiceError
from bt_manip.geometry import Pose, quat_from_axis_angle
from bt_manip.msgs import CollisionObject, PickupGoal
from bt_manip.services.base import ALL, CollisionContext, PlanningScene
from bt_manip.services.collision import PybulletPlanningScene
from bt_manip.services.contexts import stage_context

# The arm folded down through the table top (hand at about (0.56, -0.13, -0.09)), free of self-collision.
FOLDED = np.array([0.0, 1.71, -0.74, -0.94, 1.61, 0.87, -0.74])
# The hand driven into the base (panda_link0) / the first link (panda_link1).
HAND_IN_LINK0 = np.array([2.072, 0.997, 0.079, -2.517, 1.131, 2.048, 1.329])
HAND_IN_LINK1 = np.array([2.843, -0.396, 1.827, -2.998, 0.766, 0.991, -2.367])
TABLE = CollisionObject("table", "box", (0.8, 1.2, 0.04), Pose.of((0.55, 0.0, -0.02)), is_support=True)


@pytest.fixture
def scene(robot):
    s = PybulletPlanningScene(robot)
    yield s
    s.close()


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


def test_protocol_and_home_free(scene, robot):
    assert isinstance(scene, PlanningScene)
    assert scene.valid(robot.home) is True
    assert scene.contacts(robot.home) == []
    clutter(scene)
    assert scene.valid(robot.home)
    assert scene.contacts(robot.home) == []
    # closed fingers touch each other by design: not a self-collision
    assert scene.valid(robot.home, fingers=robot.hand_posture("closed"))


def test_arm_folded_into_table(scene, robot):
    assert scene.valid(FOLDED)  # free of self-collision
    scene.add_object(TABLE)
    assert not scene.valid(FOLDED)
    names = {(c.a, c.b) for c in scene.contacts(FOLDED)}
    assert ("panda_hand", "table") in names
    assert all(b == "table" for _, b in names)
    # allowing the table with everything makes it valid again
    assert scene.valid(FOLDED, CollisionContext(allowed=frozenset({("table", ALL)})))
    assert scene.valid(FOLDED, CollisionContext(ignore_all=True))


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


def plate_under_hand(scene: PybulletPlanningScene, robot, gap: float) -> None:
    """A plate below the hand at home, moved so that its closest robot link is ``gap`` away."""
    plate = CollisionObject("plate", "box", (0.12, 0.12, 0.02), Pose.of((0.307, 0.0, 0.3)))
    scene.add_object(plate)
    far = CollisionContext(default_padding=0.5)
    d = min(c.distance for c in scene.contacts(robot.home, far))
    scene.move_object("plate", Pose.of((0.307, 0.0, 0.3 + d - gap)))
    d2 = min(c.distance for c in scene.contacts(robot.home, far))
    assert d2 == pytest.approx(gap, abs=1e-3)


def test_padding(scene, robot):
    plate_under_hand(scene, robot, 0.01)
    assert not scene.valid(robot.home)  # default 2 cm padding
    assert not scene.valid(robot.home, CollisionContext(default_padding=0.02))
    assert scene.valid(robot.home, CollisionContext(default_padding=0.0))
    assert scene.valid(robot.home, CollisionContext(default_padding=0.009))
    near = {c.a for c in scene.contacts(robot.home)}
    assert near <= {"panda_leftfinger", "panda_rightfinger", "panda_hand"}
    # unpadded fingertips (the approach rule), the other links keep 2 cm
    pads = tuple((link, 0.0) for link in robot.hand.hand_fingertip_links)
    ok = scene.valid(robot.home, CollisionContext(link_padding=pads))
    assert ok == (near <= set(robot.hand.hand_fingertip_links))
    # the grasp stage's context: the plate may touch the touch links, the hand is unpadded
    assert scene.valid(robot.home, stage_context(robot, PickupGoal(collision_object_name="plate"), "grasp"))


def test_allowed_pairs(scene, robot):
    plate_under_hand(scene, robot, -0.01)  # the fingertips 1 cm inside the plate
    zero = CollisionContext(default_padding=0.0)
    assert not scene.valid(robot.home, zero)
    links = {c.a for c in scene.contacts(robot.home, zero)}
    assert links and links <= set(robot.hand.hand_touch_links)
    assert scene.valid(robot.home, zero.with_allowed(*[("plate", link) for link in links]))
    assert scene.valid(robot.home, zero.with_allowed(*[(link, "plate") for link in links]))  # order-free
    assert scene.valid(robot.home, zero.with_allowed(("plate", ALL)))
    assert scene.valid(robot.home, zero.with_allowed((ALL, "panda_leftfinger"), (ALL, "panda_rightfinger"),
                                                     (ALL, "panda_hand")))
    partial = zero.with_allowed(("plate", sorted(links)[0]))
    assert scene.valid(robot.home, partial) == (len(links) == 1)
    assert scene.valid(robot.home, stage_context(robot, PickupGoal(collision_object_name="plate"), "grasp"))


def held_object(scene: PybulletPlanningScene, robot) -> CollisionObject:
    """A 3 x 3 x 16 cm bar between the open fingers at home, reaching 8 cm below the grasp frame."""
    gt = scene.link_poses(robot.home)["panda_grasptarget"]
    obj = CollisionObject("bar", "box", (0.03, 0.03, 0.16), Pose.of(gt.p - (0, 0, 0.05)))
    scene.add_object(obj)
    return obj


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


def test_fk_matches_pybullet(scene, robot):
    import pybullet as pb

    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper)
        scene.valid_reference(q)  # sets the joints in the scene's client
        poses = scene.link_poses(q)
        body = scene._robot.body
        for i in range(pb.getNumJoints(body, physicsClientId=scene.cid)):
            name = pb.getJointInfo(body, i, physicsClientId=scene.cid)[12].decode()
            st = pb.getLinkState(body, i, computeForwardKinematics=1, physicsClientId=scene.cid)
            assert np.allclose(st[4], poses[name].p, atol=1e-5), name


def test_floating_hand(scene, robot):
    scene.add_object(TABLE)
    opened, closed = robot.hand_posture("open"), robot.hand_posture("closed")
    down = Pose.of((0.5, 0.0, 0.2), (1.0, 0.0, 0.0, 0.0))  # approach axis (z of hand_frame) pointing down
    assert scene.hand_valid(down, opened)
    into = Pose.of((0.5, 0.0, 0.0), down.orientation)  # grasp frame at the table top: fingers inside
    assert not scene.hand_valid(into, opened)
    assert scene.hand_valid(into, opened, CollisionContext(allowed=frozenset({("table", ALL)})))
    # far from everything, any posture
    assert scene.hand_valid(Pose.of((0.0, 2.0, 1.0)), closed)
    # the arm is not part of the floating hand: a pose the arm could never reach is still checked alone
    assert scene.hand_valid(Pose.of((0.55, 0.0, 0.5), down.orientation), opened)
    # padding: grasp frame 2.5 cm above the table -> fingertips about 1 cm above it (finger length ~5 cm)
    near = Pose.of((0.5, 0.0, 0.025 + 0.01), down.orientation)
    assert scene.hand_valid(near, opened, CollisionContext(default_padding=0.0))
    assert not scene.hand_valid(near, opened, CollisionContext(default_padding=0.05))


def test_floating_hand_with_attached_object(scene, robot):
    held_object(scene, robot)
    scene.attach("bar", robot.home)
    gt = scene.link_poses(robot.home)["panda_grasptarget"]
    held = robot.hand_posture("open")
    free = Pose.of((0.5, 0.0, 0.5), gt.orientation)
    assert scene.hand_valid(free, held)
    # a post under the bar's lower end (7 cm below the bar centre, which is 5 cm below the grasp frame)
    scene.add_object(CollisionObject("post", "box", (0.04, 0.04, 0.04), Pose.of((0.5, 0.0, 0.5 - 0.12 - 0.01))))
    assert not scene.hand_valid(free, held)
    assert scene.hand_valid(free, held, CollisionContext(allowed=frozenset({("bar", "post")})))
    assert scene.hand_valid(Pose.of((0.5, 0.0, 0.7), gt.orientation), held)


def test_errors_list_known_names(scene, robot):
    scene.add_object(TABLE)
    with pytest.raises(ServiceError, match=r"unknown object 'tabel' \(did you mean 'table'\?\); known: 'table'"):
        scene.remove_object("tabel")
    with pytest.raises(ServiceError, match="known: 'table'"):
        scene.object_pose("nope")
    with pytest.raises(ServiceError, match="unknown attached object 'table'"):
        scene.detach("table", robot.home)
    with pytest.raises(ServiceError, match="reserved"):
        scene.add_object(CollisionObject("panda_hand", "sphere", (0.1,)))
    with pytest.raises(ServiceError, match="unknown shape 'bx'"):
        scene.add_object(CollisionObject("x", "bx", (0.1, 0.1, 0.1)))
    with pytest.raises(ServiceError, match="3 positive dimensions"):
        scene.add_object(CollisionObject("x", "box", (0.1, 0.1)))
    with pytest.raises(ServiceError, match="not found"):
        scene.add_object(CollisionObject("x", "mesh", (), mesh="no/such/file.urdf"))
    with pytest.raises(ServiceError, match=r"shape \(7,\) or \(N, 7\)"):
        scene.valid(np.zeros(6))
    with pytest.raises(ServiceError, match="2 finger positions"):
        scene.valid(robot.home, fingers=(0.01,))
    scene.attach("table", robot.home)
    with pytest.raises(ServiceError, match="already attached"):
        scene.attach("table", robot.home)
    with pytest.raises(ServiceError, match="detach it first"):
        scene.move_object("table", Pose())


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


def test_separate_clients_and_close(robot):
    a, b = PybulletPlanningScene(robot), PybulletPlanningScene(robot)
    try:
        assert a.cid != b.cid
        a.add_object(TABLE)
        assert not a.valid(FOLDED) and b.valid(FOLDED)
    finally:
        a.close()
        b.close()
    a.close()  # idempotent
    with pytest.raises(ServiceError, match="closed"):
        a.valid(robot.home)
    with PybulletPlanningScene(robot) as c:
        assert c.valid(robot.home)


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


def test_motion_free_is_all_valid(scene, robot):
    """motion_free(Q) == valid(Q).all() over straight motions, colliding and free, any coarse split."""
    clutter(scene)
    rng = np.random.default_rng(33)
    t = np.linspace(0.0, 1.0, 30)[:, None]
    outcomes = set()
    for k in range(40):
        a = rng.uniform(robot.lower, robot.upper) if k % 2 else robot.home
        b = a + rng.normal(0.0, 0.4, robot.dof)
        Q = a + t * (b - a)
        expect = bool(scene.valid(Q).all())
        assert scene.motion_free(Q, coarse=int(rng.integers(1, 31))) == expect
        outcomes.add(expect)
    assert outcomes == {True, False}
    with pytest.raises(ServiceError):
        scene.motion_free(robot.home)


def test_hand_valid_many_equals_one_by_one_and_keeps_the_contacts(robot):
    """hand_valid_many (one compiled broad phase for every pose) answers as hand_valid pose by pose,
    on the compiled and the numpy paths; the contacts it keeps for the rejected poses (proven ones
    included) are hand_contacts' for those poses, and the free poses get none."""
    rng = np.random.default_rng(5)
    down = np.array([1.0, 0.0, 0.0, 0.0])
    poses = []
    for _ in range(60):
        yaw = Pose.of((0, 0, 0), (0.0, 0.0, np.sin(rng.uniform(-1.5, 1.5)), 1.0))
        poses.append(Pose.of(rng.uniform((0.35, -0.35, 0.0), (0.8, 0.35, 0.2)), (yaw @ Pose.of((0, 0, 0), down)).q))
    opened = robot.hand_posture("open")
    for compiled in (True, False):
        s = PybulletPlanningScene(robot, compiled=compiled)
        try:
            clutter(s)
            for ctx in (CollisionContext(), CollisionContext(default_padding=0.02),
                        CollisionContext(allowed=frozenset({("table", ALL)}))):
                one = [s.hand_valid(p, opened, ctx) for p in poses]
                assert 10 < sum(one) < 50
                assert s.hand_valid_many(poses, opened, ctx).tolist() == one
                found: dict[int, list] = {}
                assert s.hand_valid_many(poses, opened, ctx, found).tolist() == one
                assert sorted(found) == [i for i, ok in enumerate(one) if not ok]
                for i, contacts in found.items():
                    ref = s.hand_contacts(poses[i], opened, ctx)
                    assert [(c.a, c.b) for c in contacts] == [(c.a, c.b) for c in ref]
                    assert np.allclose([c.distance for c in contacts], [c.distance for c in ref], atol=1e-9)
            assert s.hand_valid_many([], opened).shape == (0,)
        finally:
            s.close()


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
