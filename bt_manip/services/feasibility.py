"""Feasibility testing of grasps and place locations, cheapest checks first.

The original object_manipulator's grasp tester, in its order, each failure with its code:

1. floating hand at the grasp, open ........................ GRASP_IN_COLLISION
2. floating hand at the lift pose, closed ................... LIFT_IN_COLLISION
3. floating hand at the pregrasp, open, object not allowed .. PREGRASP_IN_COLLISION
4. IK at the grasp (and the arm there collision-free) ....... GRASP_OUT_OF_REACH / GRASP_IN_COLLISION
5. interpolated IK grasp -> pregrasp (reversed) ............. PREGRASP_{IN_COLLISION,OUT_OF_REACH,UNFEASIBLE}
6. interpolated IK grasp -> lift ............................ LIFT_{IN_COLLISION,OUT_OF_REACH,UNFEASIBLE}
7. the pregrasp configuration with default padding .......... PREGRASP_OUT_OF_REACH
8. the last lift configuration, closed ...................... LIFT_OUT_OF_REACH

Place locations mirror it (PLACE / PREPLACE / RETREAT codes). Every stage is batched over the
candidates still alive, so the cheap floating-hand checks prune before IK and Cartesian paths.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from bt_manip.geometry import FloatArray, Pose
from bt_manip.msgs import (
    Grasp,
    GraspResult,
    GraspResultCode,
    GripperTranslation,
    PickupGoal,
    PlaceGoal,
    PlaceLocationResult,
    PlaceLocationResultCode,
)
from bt_manip.robot import RobotModel
from bt_manip.services.base import CartesianPlanner, Kinematics, PlanningScene, StopReason
from bt_manip.services.contexts import stage_context

log = logging.getLogger(__name__)


def hand_offset(pose: Pose, vector: Sequence[float], distance: float) -> Pose:
    """``pose`` moved by ``distance`` along ``vector`` given in the pose's own (hand) frame."""
    v = np.asarray(vector, dtype=float)
    v = v / np.linalg.norm(v)
    return pose @ Pose.of(v * distance)


def translation_pose(robot: RobotModel, pose: Pose, translation: GripperTranslation, distance: float) -> Pose:
    """``pose`` moved along a GripperTranslation's direction: in the hand frame when its ``frame_id``
    is the hand frame (post-multiplied), else in the robot frame (pre-multiplied)."""
    v = np.asarray(translation.direction.vector, dtype=float)
    v = v / np.linalg.norm(v)
    if translation.direction.frame_id == robot.hand.hand_frame:
        return pose @ Pose.of(v * distance)
    return pose.translated(v * distance)


def translation_frame(robot: RobotModel, translation: GripperTranslation) -> str:
    """``"hand"`` or ``"robot"``: the frame a Cartesian planner should read the direction in."""
    return "hand" if translation.direction.frame_id == robot.hand.hand_frame else "robot"


@dataclass(frozen=True, eq=False)
class GraspPlan:
    """A feasible grasp with the configurations found while testing it (arm joint order).

    Attributes:
        grasp: The candidate.
        grasp_q: Arm at the grasp.
        pregrasp_q: Arm at the pregrasp (the start of the approach).
        lift_q: Arm at the end of the lift.
        approach_distance: Approach length achieved (m), between min and desired.
        lift_distance: Lift length achieved (m).
    """

    grasp: Grasp
    grasp_q: FloatArray
    pregrasp_q: FloatArray
    lift_q: FloatArray
    approach_distance: float
    lift_distance: float


@dataclass(frozen=True, eq=False)
class PlacePlan:
    """A feasible place location with its configurations.

    Attributes:
        location: The object's pose at the place (robot frame).
        hand_pose: The hand at the place (location composed with the grasp).
        place_q, preplace_q, retreat_q: Arm configurations.
        approach_distance: Descent length achieved (m).
        retreat_distance: Retreat length achieved (m).
    """

    location: Pose
    hand_pose: Pose
    place_q: FloatArray
    preplace_q: FloatArray
    retreat_q: FloatArray
    approach_distance: float
    retreat_distance: float


@dataclass
class FeasibilityReport:
    """Per-candidate results in candidate order, the feasible plans in order, and stage timings (s)."""

    results: list[GraspResult | PlaceLocationResult] = field(default_factory=list)
    plans: list[GraspPlan | PlacePlan] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


_REASON_SUFFIX = {StopReason.COLLISION: "IN_COLLISION", StopReason.OUT_OF_REACH: "OUT_OF_REACH",
                  StopReason.UNFEASIBLE: "UNFEASIBLE"}


class FeasibilityTester:
    """Tests grasps (pickup) and place locations (place) against the planning scene.

    Args:
        robot: The robot description.
        kinematics: IK/FK.
        scene: The planning scene (the robot's belief).
        cartesian: Interpolated-IK paths.
        num_seeds: IK seeds per target.
    """

    def __init__(self, robot: RobotModel, kinematics: Kinematics, scene: PlanningScene,
                 cartesian: CartesianPlanner, num_seeds: int = 8) -> None:
        self.robot = robot
        self.kinematics = kinematics
        self.scene = scene
        self.cartesian = cartesian
        self.num_seeds = num_seeds

    # ------------------------------------------------------------------ pickup
    def test_grasps(self, goal: PickupGoal, grasps: Sequence[Grasp], q_near: FloatArray | None = None,
                    rng: np.random.Generator | None = None) -> FeasibilityReport:
        """Test every grasp in order; results[i] is grasp i's GraspResult.

        Feasibility failures are ``continuation_possible=True`` (the next grasp may work).
        """
        r = self.robot
        n = len(grasps)
        codes: list[GraspResultCode | None] = [None] * n
        report = FeasibilityReport()
        opened, closed = r.hand_posture("open"), r.hand_posture("closed")
        approach = r.hand.hand_approach_direction
        grasp_ctx = stage_context(r, goal, "grasp")
        lift_ctx = stage_context(r, goal, "lift")
        pre_ctx = stage_context(r, goal, "pregrasp")
        move_ctx = stage_context(r, goal, "move")
        t0 = time.perf_counter()

        def alive() -> list[int]:
            return [i for i in range(n) if codes[i] is None]

        for i, g in enumerate(grasps):
            pose = g.grasp_pose
            if not self.scene.hand_valid(pose, opened, grasp_ctx):
                codes[i] = GraspResultCode.GRASP_IN_COLLISION
            elif not self.scene.hand_valid(translation_pose(r, pose, goal.lift, goal.lift.desired_distance),
                                           closed, lift_ctx):
                codes[i] = GraspResultCode.LIFT_IN_COLLISION
            elif not self.scene.hand_valid(hand_offset(pose, -np.asarray(approach), g.desired_approach_distance),
                                           opened, pre_ctx):
                codes[i] = GraspResultCode.PREGRASP_IN_COLLISION
        t1 = time.perf_counter()
        report.timings["floating_hand"] = t1 - t0

        idx = alive()
        grasp_q: dict[int, FloatArray] = {}
        if idx:
            ik = self.kinematics.ik([grasps[i].grasp_pose for i in idx], q_near=q_near, num_seeds=self.num_seeds,
                                    rng=rng)
            for k, i in enumerate(idx):
                if not ik.converged[k]:
                    codes[i] = GraspResultCode.GRASP_OUT_OF_REACH
                elif not bool(self.scene.valid(ik.solutions[k], grasp_ctx, opened)):
                    codes[i] = GraspResultCode.GRASP_IN_COLLISION
                else:
                    grasp_q[i] = ik.solutions[k]
        t2 = time.perf_counter()
        report.timings["ik"] = t2 - t1

        paths: dict[int, tuple[FloatArray, float, FloatArray, float]] = {}
        for i in alive():
            g = grasps[i]
            app = self.cartesian.line(grasp_q[i], -np.asarray(approach), g.desired_approach_distance,
                                      frame="hand", reverse=True, ctx=grasp_ctx, fingers=opened)
            if app.distance < g.min_approach_distance - 1e-6:
                codes[i] = GraspResultCode[f"PREGRASP_{_REASON_SUFFIX.get(app.reason, 'UNFEASIBLE')}"]
                continue
            lift = self.cartesian.line(grasp_q[i], goal.lift.direction.vector, goal.lift.desired_distance,
                                       frame=translation_frame(r, goal.lift), ctx=lift_ctx, fingers=closed)
            if lift.distance < goal.lift.min_distance - 1e-6:
                codes[i] = GraspResultCode[f"LIFT_{_REASON_SUFFIX.get(lift.reason, 'UNFEASIBLE')}"]
                continue
            paths[i] = (app.path[0], app.distance, lift.path[-1], lift.distance)
        t3 = time.perf_counter()
        report.timings["cartesian"] = t3 - t2

        for i in alive():
            pre_q, app_d, lift_q, lift_d = paths[i]
            if not bool(self.scene.valid(pre_q, move_ctx, opened)):
                codes[i] = GraspResultCode.PREGRASP_OUT_OF_REACH
            elif not bool(self.scene.valid(lift_q, lift_ctx, closed)):
                codes[i] = GraspResultCode.LIFT_OUT_OF_REACH
            else:
                report.plans.append(GraspPlan(grasps[i], grasp_q[i], pre_q, lift_q, app_d, lift_d))
        report.timings["end_configurations"] = time.perf_counter() - t3
        report.results = [GraspResult(c if c is not None else GraspResultCode.SUCCESS, True) for c in codes]
        log.info("tested %d grasps: %d feasible in %.1f ms", n, len(report.plans),
                 1e3 * (time.perf_counter() - t0))
        return report

    # ------------------------------------------------------------------ place
    def test_places(self, goal: PlaceGoal, locations: Sequence[Pose], object_in_hand: Pose,
                    held: Sequence[float], q_near: FloatArray | None = None,
                    rng: np.random.Generator | None = None) -> FeasibilityReport:
        """Test place locations (object poses, robot frame) in order.

        Args:
            goal: The place goal (approach, retreat distances, names, padding).
            locations: Object poses where it may go.
            object_in_hand: The object's pose in the hand frame (how it is held).
            held: The finger joint positions while holding it.
        """
        r = self.robot
        n = len(locations)
        codes: list[PlaceLocationResultCode | None] = [None] * n
        report = FeasibilityReport()
        opened = r.hand_posture("open")
        held = tuple(held)
        approach = r.hand.hand_approach_direction
        place_ctx = stage_context(r, goal, "place")
        move_ctx = stage_context(r, goal, "move")
        retreat_ctx = stage_context(r, goal, "retreat")
        hand_at = [loc @ object_in_hand.inverse() for loc in locations]
        t0 = time.perf_counter()
        for i, hp in enumerate(hand_at):
            pre = translation_pose(r, hp, goal.approach, -goal.approach.desired_distance)
            ret = hand_offset(hp, -np.asarray(approach), goal.desired_retreat_distance)
            if not self.scene.hand_valid(hp, held, place_ctx):
                codes[i] = PlaceLocationResultCode.PLACE_IN_COLLISION
            elif not self.scene.hand_valid(pre, held, move_ctx):
                codes[i] = PlaceLocationResultCode.PREPLACE_IN_COLLISION
            elif not self.scene.hand_valid(ret, opened, retreat_ctx):
                codes[i] = PlaceLocationResultCode.RETREAT_IN_COLLISION
        t1 = time.perf_counter()
        report.timings["floating_hand"] = t1 - t0
        idx = [i for i in range(n) if codes[i] is None]
        place_q: dict[int, FloatArray] = {}
        if idx:
            ik = self.kinematics.ik([hand_at[i] for i in idx], q_near=q_near, num_seeds=self.num_seeds, rng=rng)
            for k, i in enumerate(idx):
                if not ik.converged[k]:
                    codes[i] = PlaceLocationResultCode.PLACE_OUT_OF_REACH
                elif not bool(self.scene.valid(ik.solutions[k], place_ctx, held)):
                    codes[i] = PlaceLocationResultCode.PLACE_IN_COLLISION
                else:
                    place_q[i] = ik.solutions[k]
        t2 = time.perf_counter()
        report.timings["ik"] = t2 - t1
        for i in [i for i in range(n) if codes[i] is None]:
            descent = self.cartesian.line(place_q[i], goal.approach.direction.vector, goal.approach.desired_distance,
                                          frame=translation_frame(r, goal.approach), reverse=True, ctx=place_ctx,
                                          fingers=held)
            if descent.distance < goal.approach.min_distance - 1e-6:
                codes[i] = PlaceLocationResultCode.PLACE_UNFEASIBLE
                continue
            retreat = self.cartesian.line(place_q[i], -np.asarray(approach), goal.desired_retreat_distance,
                                          frame="hand", ctx=retreat_ctx, fingers=opened)
            if retreat.distance < goal.min_retreat_distance - 1e-6:
                codes[i] = PlaceLocationResultCode.RETREAT_UNFEASIBLE
                continue
            pre_q, ret_q = descent.path[0], retreat.path[-1]
            if not bool(self.scene.valid(pre_q, move_ctx, held)):
                codes[i] = PlaceLocationResultCode.PREPLACE_OUT_OF_REACH
            elif not bool(self.scene.valid(ret_q, move_ctx, opened)):
                codes[i] = PlaceLocationResultCode.RETREAT_OUT_OF_REACH
            else:
                report.plans.append(PlacePlan(locations[i], hand_at[i], place_q[i], pre_q, ret_q,
                                              descent.distance, retreat.distance))
        report.timings["cartesian"] = time.perf_counter() - t2
        report.results = [PlaceLocationResult(c if c is not None else PlaceLocationResultCode.SUCCESS, True)
                          for c in codes]
        return report
