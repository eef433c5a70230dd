"""FeasibilityTester.test_grasps with the real services on a small scene: codes in the original's order."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import pytest

from bt_manip.geometry import Pose
from bt_manip.msgs import (
    CollisionObject,
    Grasp,
    GraspableObject,
    GraspResultCode,
    GripperTranslation,
    PickupGoal,
    PlaceGoal,
    PlaceLocationResultCode,
    Vector3Stamped,
)
from bt_manip.services.base import CollisionContext
from bt_manip.services.cartesian import InterpolatedIK
from bt_manip.services.collision import PybulletPlanningScene
from bt_manip.services.contexts import stage_context
from bt_manip.services.feasibility import FeasibilityTester, hand_offset
from bt_manip.services.kinematics import rotation_angle

#: The checks of each test, in order (each timed under its name).
PICKUP_STAGES = ("floating_hand_grasp", "floating_hand_lift", "floating_hand_pregrasp", "ik", "arm_at_grasp",
                 "approach", "lift", "pregrasp_configuration", "lift_configuration")
PLACE_STAGES = ("floating_hand_place", "floating_hand_preplace", "floating_hand_retreat", "ik", "arm_at_place",
                "descent", "retreat", "preplace_configuration", "retreat_configuration")

C = GraspResultCode
#: Overhead grasp of the box (hand z, the approach, pointing down), fingers across the box.
TOP = Pose.of((0.5, 0.0, 0.067), (1.0, 0.0, 0.0, 0.0))
#: Side grasp of the box: approach along +x (robot frame), fingers closing along y.
SIDE = Pose.of((0.5, 0.0, 0.07), (0.0, np.sqrt(0.5), 0.0, np.sqrt(0.5)))


@pytest.fixture(scope="module")
def scene(robot):
    s = PybulletPlanningScene(robot)
    s.add_object(CollisionObject("table", "box", (0.8, 1.2, 0.04), Pose.of((0.55, 0.0, -0.02)), is_support=True))
    s.add_object(CollisionObject("box1", "box", (0.05, 0.05, 0.10), Pose.of((0.5, 0.0, 0.05))))
    yield s
    s.close()


@pytest.fixture(scope="module")
def tester(robot, kin, scene):
    return FeasibilityTester(robot, kin, scene, InterpolatedIK(robot, kin, scene))


@contextlib.contextmanager
def obstacles(scene: PybulletPlanningScene, *objs: CollisionObject) -> Iterator[None]:
    for o in objs:
        scene.add_object(o)
    try:
        yield
    finally:
        for o in objs:
            scene.remove_object(o.name)


def goal(robot, desired: float = 0.10, minimum: float = 0.05) -> PickupGoal:
    return PickupGoal(target=GraspableObject(collision_name="box1"), collision_support_surface_name="table",
                      allow_gripper_support_collision=True,
                      lift=GripperTranslation(Vector3Stamped(robot.hand.robot_frame, (0.0, 0.0, 1.0)), desired, minimum))


def grasp(pose: Pose, desired: float = 0.10, minimum: float = 0.05) -> Grasp:
    return Grasp(grasp_pose=pose, desired_approach_distance=desired, min_approach_distance=minimum)


def codes(tester, robot, grasps, g=None):
    rep = tester.test_grasps(g or goal(robot), grasps, q_near=robot.home, rng=np.random.default_rng(0))
    assert len(rep.results) == len(grasps)
    assert all(r.continuation_possible for r in rep.results)
    return [r.result_code for r in rep.results], rep


def assert_pose(kin, q, pose: Pose, tol: float = 1.5e-3) -> None:
    t = kin.fk(q)
    assert np.linalg.norm(t[:3, 3] - pose.p) <= tol
    assert float(rotation_angle(pose.matrix()[:3, :3], t[:3, :3])) <= 0.012


def test_reachable_overhead_grasp_succeeds_with_a_consistent_plan(tester, robot, kin):
    got, rep = codes(tester, robot, [grasp(TOP)])
    assert got == [C.SUCCESS] and len(rep.plans) == 1
    plan = rep.plans[0]
    assert plan.grasp.grasp_pose == TOP
    assert plan.approach_distance == pytest.approx(0.10) and plan.lift_distance == pytest.approx(0.10)
    assert_pose(kin, plan.grasp_q, TOP)
    # the pregrasp is the grasp backed off along the approach by the achieved distance
    assert_pose(kin, plan.pregrasp_q, hand_offset(TOP, [0, 0, -1], plan.approach_distance))
    assert kin.fk(plan.pregrasp_q)[2, 3] == pytest.approx(TOP.p[2] + 0.10, abs=1.5e-3)
    assert_pose(kin, plan.lift_q, TOP.translated([0.0, 0.0, plan.lift_distance]))
    assert robot.within_limits(np.stack([plan.grasp_q, plan.pregrasp_q, plan.lift_q]))
    assert set(rep.timings) == {*PICKUP_STAGES, "reasons"}


def test_grasp_inside_an_obstacle(tester, robot, scene):
    inside = Pose.of((0.45, 0.25, 0.067), (1.0, 0.0, 0.0, 0.0))
    with obstacles(scene, CollisionObject("post", "box", (0.06, 0.06, 0.12), Pose.of((0.45, 0.25, 0.06)))):
        assert not scene.hand_valid(inside, robot.hand_posture("open"), stage_context(robot, goal(robot), "grasp"))
        got, rep = codes(tester, robot, [grasp(inside), grasp(TOP)])
    assert got == [C.GRASP_IN_COLLISION, C.SUCCESS]
    assert [p.grasp.grasp_pose for p in rep.plans] == [TOP]


def test_the_hand_is_unpadded_beside_the_object(tester, robot, scene):
    # a post whose side is about 5 mm from the open hand's palm: clear unpadded (the original's
    # gripperPadding(arm, 0.0) at the grasp, lift and place stages), in collision with the 2 cm
    # default padding (the move stage keeps 2 mm on the hand: clear too)
    g = goal(robot)
    with obstacles(scene, CollisionObject("post", "box", (0.04, 0.04, 0.12), Pose.of((0.5, 0.13, 0.06)))):
        for stage in ("grasp", "lift", "place", "retreat"):
            assert all((link, 0.0) in stage_context(robot, g, stage).link_padding for link in robot.hand.hand_touch_links)
        assert scene.hand_valid(TOP, robot.hand_posture("open"), stage_context(robot, g, "grasp"))
        assert not scene.hand_valid(TOP, robot.hand_posture("open"), CollisionContext())
        assert scene.hand_valid(TOP, robot.hand_posture("open"), stage_context(robot, g, "move"))
        assert codes(tester, robot, [grasp(TOP)])[0] == [C.SUCCESS]


def test_grasp_far_out_of_reach(tester, robot):
    got, rep = codes(tester, robot, [grasp(Pose.of((1.5, 0.0, 0.067), (1.0, 0.0, 0.0, 0.0)))])
    assert got == [C.GRASP_OUT_OF_REACH] and rep.plans == []


def test_lift_pose_inside_an_overhanging_box_is_lift_in_collision(tester, robot, scene):
    g = goal(robot, 0.25, 0.10)
    lift_pose = SIDE.translated([0.0, 0.0, 0.25])
    with obstacles(scene, CollisionObject("overhang", "box", (0.12, 0.3, 0.04), Pose.of((0.5, 0.0, 0.32)))):
        # the floating hand at the lift pose already collides: step 2, before any IK
        assert not scene.hand_valid(lift_pose, robot.hand_posture("closed"), stage_context(robot, g, "lift"))
        assert codes(tester, robot, [grasp(SIDE)], g)[0] == [C.LIFT_IN_COLLISION]
    assert codes(tester, robot, [grasp(SIDE)], g)[0] == [C.SUCCESS]  # without it the lift is fine


def test_lift_line_blocked_by_a_plate_is_lift_in_collision(tester, robot, scene):
    g = goal(robot, 0.25, 0.10)
    plate = CollisionObject("plate", "box", (0.14, 0.24, 0.01), Pose.of((0.49, 0.0, 0.155)))
    with obstacles(scene, plate):
        # every floating-hand check passes: the code comes from the interpolated lift (step 6)
        assert scene.hand_valid(SIDE, robot.hand_posture("open"), stage_context(robot, g, "grasp"))
        assert scene.hand_valid(SIDE.translated([0, 0, 0.25]), robot.hand_posture("closed"),
                                stage_context(robot, g, "lift"))
        assert scene.hand_valid(hand_offset(SIDE, [0, 0, -1], 0.10), robot.hand_posture("open"),
                                stage_context(robot, g, "pregrasp"))
        got, _ = codes(tester, robot, [grasp(SIDE)], g)
    assert got == [C.LIFT_IN_COLLISION]


def test_lift_beyond_the_workspace_is_lift_unfeasible(tester, robot):
    got, _ = codes(tester, robot, [grasp(TOP)], goal(robot, 1.2, 1.0))
    assert got[0] in (C.LIFT_UNFEASIBLE, C.LIFT_OUT_OF_REACH)


def test_pregrasp_inside_a_box_above(tester, robot, scene):
    g = goal(robot, 0.02, 0.01)  # a short lift, so only the pregrasp (0.2 m up) reaches the box
    with obstacles(scene, CollisionObject("cap", "box", (0.1, 0.1, 0.1), Pose.of((0.5, 0.0, 0.33)))):
        got, _ = codes(tester, robot, [grasp(TOP, 0.20, 0.05)], g)
    assert got == [C.PREGRASP_IN_COLLISION]
    assert codes(tester, robot, [grasp(TOP, 0.20, 0.05)], g)[0] == [C.SUCCESS]


def test_codes_do_not_depend_on_the_batch(tester, robot, scene):
    """Each candidate tested alone gets the code and plan it gets in a batch, in candidate order."""
    g = goal(robot, 0.25, 0.10)
    far = Pose.of((1.5, 0.0, 0.067), (1.0, 0.0, 0.0, 0.0))
    turned = Pose.of((0.5, 0.0, 0.067), (np.cos(0.3), np.sin(0.3), 0.0, 0.0))
    cands = [grasp(far), grasp(SIDE), grasp(TOP), grasp(turned), grasp(TOP.translated([0.0, 0.0, -0.2])),
             grasp(SIDE.translated([0.0, 0.25, 0.0]))]
    with obstacles(scene, CollisionObject("plate", "box", (0.14, 0.24, 0.01), Pose.of((0.49, 0.0, 0.155)))):
        batch, rep = codes(tester, robot, cands, g)
        alone = [codes(tester, robot, [c], g) for c in cands]
    assert batch == [a[0][0] for a in alone]
    # the arm above the overhead grasp crosses the plate (step 4); the second side grasp is clear of it
    assert batch[:3] == [C.GRASP_OUT_OF_REACH, C.LIFT_IN_COLLISION, C.GRASP_IN_COLLISION]
    # sunk 13 cm into the table (the hand may touch the support): its lift pose is in the plate
    assert batch[4:] == [C.LIFT_IN_COLLISION, C.SUCCESS]
    assert [p.grasp for p in rep.plans] == [c for c, code in zip(cands, batch, strict=True) if code is C.SUCCESS]
    singles = [a[1].plans[0] for a in alone if a[1].plans]
    for p, s in zip(rep.plans, singles, strict=True):
        assert np.allclose(p.grasp_q, s.grasp_q) and np.allclose(p.lift_q, s.lift_q)


def test_batched_lines_equal_single_lines_in_the_scene(robot, kin, scene):
    cart = InterpolatedIK(robot, kin, scene)
    anchors = kin.ik([TOP, SIDE, TOP.translated([0.0, 0.1, 0.1])], q_near=robot.home).solutions
    anchors = np.vstack([anchors, robot.home])
    dists = np.array([0.1, 0.25, 0.6, 0.0])
    with obstacles(scene, CollisionObject("plate", "box", (0.14, 0.24, 0.01), Pose.of((0.49, 0.0, 0.155)))):
        batch = cart.lines(anchors, [0.0, 0.0, 1.0], dists, ctx=stage_context(robot, goal(robot), "lift"),
                           fingers=robot.hand_posture("closed"))
        single = [cart.line(q, [0.0, 0.0, 1.0], float(d), ctx=stage_context(robot, goal(robot), "lift"),
                            fingers=robot.hand_posture("closed")) for q, d in zip(anchors, dists, strict=True)]
    assert len({b.reason for b in batch}) >= 2  # the batch mixes stop reasons
    for b, s in zip(batch, single, strict=True):
        assert b.reason is s.reason and b.message == s.message
        assert b.distance == pytest.approx(s.distance) and b.requested == s.requested
        assert b.path.shape == s.path.shape and np.allclose(b.path, s.path, atol=1e-9)
        assert b.poses == s.poses


# --------------------------------------------------------------------------- place
def place_goal(robot) -> PlaceGoal:
    return PlaceGoal(collision_object_name="box1", collision_support_surface_name="table",
                     approach=GripperTranslation(Vector3Stamped(robot.hand.robot_frame, (0.0, 0.0, -1.0)), 0.10, 0.05))


@contextlib.contextmanager
def holding_the_box(kin, robot, scene) -> Iterator[tuple[Pose, np.ndarray]]:
    """box1 attached to the hand of an overhead grasp; yields (object in hand, grasp q); restores it."""
    start = scene.object_pose("box1")
    q = kin.ik([TOP], q_near=robot.home).solutions[0]
    scene.attach("box1", q)
    try:
        yield TOP.inverse() @ start, q
    finally:
        scene.detach("box1", q)
        scene.move_object("box1", start)


def test_places_in_order_with_consistent_plans(tester, robot, kin, scene):
    free = Pose.of((0.45, 0.25, 0.05))
    far = Pose.of((1.5, 0.0, 0.05))
    blocked = Pose.of((0.45, -0.25, 0.05))
    with obstacles(scene, CollisionObject("post", "box", (0.06, 0.06, 0.12), Pose.of((0.45, -0.25, 0.06)))), \
            holding_the_box(kin, robot, scene) as (in_hand, q):
        rep = tester.test_places(place_goal(robot), [far, free, blocked], in_hand, robot.hand_posture("closed"),
                                 q_near=q, rng=np.random.default_rng(0))
    assert [r.result_code for r in rep.results] == [PlaceLocationResultCode.PLACE_OUT_OF_REACH,
                                                    PlaceLocationResultCode.SUCCESS,
                                                    PlaceLocationResultCode.PLACE_IN_COLLISION]
    assert set(rep.timings) == {*PLACE_STAGES, "reasons"}
    (plan,) = rep.plans
    assert plan.location == free
    hand = free @ in_hand.inverse()
    assert_pose(kin, plan.place_q, hand)
    # the preplace is above the place (the descent ends at it), the retreat backs off along the approach
    assert plan.approach_distance == pytest.approx(0.10) and plan.retreat_distance == pytest.approx(0.10)
    assert_pose(kin, plan.preplace_q, hand.translated([0.0, 0.0, plan.approach_distance]))
    assert_pose(kin, plan.retreat_q, hand_offset(hand, [0, 0, -1], plan.retreat_distance))


# ---------------------------------------------------------------------- reasons
def test_reason_of_a_floating_hand_collision_names_the_pairs_with_their_depth(tester, robot, scene):
    inside = Pose.of((0.45, 0.25, 0.067), (1.0, 0.0, 0.0, 0.0))
    with obstacles(scene, CollisionObject("post", "box", (0.06, 0.06, 0.12), Pose.of((0.45, 0.25, 0.06)))):
        got, rep = codes(tester, robot, [grasp(inside), grasp(TOP)])
    assert got == [C.GRASP_IN_COLLISION, C.SUCCESS]
    reason = rep.results[0].reason
    assert reason is not None and reason.stage == "floating_hand_grasp"
    assert reason.contacts and all(c.object == "post" for c in reason.contacts)
    assert {c.link for c in reason.contacts} <= set(robot.hand.hand_touch_links)
    # the palm sits inside the 6 cm post: centimetres deep, deepest first
    depths = [c.depth_mm for c in reason.contacts]
    assert depths == sorted(depths, reverse=True) and depths[0] > 10.0
    assert rep.results[1].reason is None  # feasible: no reason


def test_reason_of_an_unreachable_grasp_is_the_best_ik_residual(tester, robot):
    far = Pose.of((1.5, 0.0, 0.067), (1.0, 0.0, 0.0, 0.0))
    got, rep = codes(tester, robot, [grasp(far)])
    reason = rep.results[0].reason
    assert got == [C.GRASP_OUT_OF_REACH] and reason is not None and reason.stage == "ik"
    # the Panda reaches about 0.86 m from its shoulder (0.333 m up): 1.5 m away is ~0.6 m short
    assert 0.4 < reason.ik_position_error_m < 1.0
    assert reason.ik_angle_error_rad is not None and reason.ik_angle_error_rad >= 0.0


def test_reason_of_a_blocked_lift_is_the_fraction_and_what_stopped_it(tester, robot, scene):
    g = goal(robot, 0.25, 0.10)
    plate = CollisionObject("plate", "box", (0.14, 0.24, 0.01), Pose.of((0.49, 0.0, 0.155)))
    with obstacles(scene, plate):
        got, rep = codes(tester, robot, [grasp(SIDE)], g)
    reason = rep.results[0].reason
    assert got == [C.LIFT_IN_COLLISION] and reason is not None and reason.stage == "lift"
    assert reason.stop == "collision" and reason.contacts[0].object == "plate"
    # the hand's top (~4 cm above the grasp frame at z 0.07) meets the plate's underside at 0.15
    assert 0.0 < reason.fraction < 0.4
    assert "plate" in reason.message


def test_reasons_off_leaves_them_empty_with_the_same_codes(robot, kin, scene):
    quiet = FeasibilityTester(robot, kin, scene, InterpolatedIK(robot, kin, scene), reasons=False)
    far = Pose.of((1.5, 0.0, 0.067), (1.0, 0.0, 0.0, 0.0))
    got, rep = codes(quiet, robot, [grasp(far), grasp(TOP)])
    assert got == [C.GRASP_OUT_OF_REACH, C.SUCCESS]
    assert all(r.reason is None for r in rep.results) and rep.timings["reasons"] < 1e-3


def test_a_colliding_ik_solution_is_solved_again_for_a_free_wrist(robot, kin, scene):
    # the wall_beside class: a 28 cm wall 3 cm beside the box; the IK solution nearest home puts
    # the forearm into it, random seeds find the wrist turned away
    wall = CollisionObject("wall", "box", (0.4, 0.02, 0.28), Pose.of((0.5, 0.065, 0.14)))
    along_x = Pose.of((0.5, 0.0, 0.067), (np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0))  # fingers close along x
    with obstacles(scene, wall):
        g = goal(robot)
        ctx = stage_context(robot, g, "grasp")
        first = FeasibilityTester(robot, kin, scene, InterpolatedIK(robot, kin, scene), collision_seeds=0)
        got, rep = codes(first, robot, [grasp(along_x)])
        assert got == [C.GRASP_IN_COLLISION] and rep.results[0].reason.stage == "arm_at_grasp"
        assert any(c.object == "wall" for c in rep.results[0].reason.contacts)
        full = FeasibilityTester(robot, kin, scene, InterpolatedIK(robot, kin, scene))
        got, rep = codes(full, robot, [grasp(along_x)])
        assert got == [C.SUCCESS]
        assert scene.valid(rep.plans[0].grasp_q, ctx, robot.hand_posture("open"))
