"""Pickup nodes: grasp planning, feasibility testing, and the PickupResult bookkeeping."""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np
from py_trees.common import Status

from bt_manip.behaviours.outcome import attempt_history
from bt_manip.behaviours.reactive import sensing_problem
from bt_manip.language import BtNode, Port, register_node
from bt_manip.msgs import Grasp, GraspResult, GraspResultCode, ManipulationResult, PickupGoal, PickupResult
from bt_manip.reasons import summarise_results
from bt_manip.services.base import FeasibilityTesting, Services
from bt_manip.services.feasibility import FeasibilityTester
from bt_manip.services.grasp_surroundings import support_height, surroundings_points

log = logging.getLogger(__name__)


def feasibility_tester(s: Services) -> FeasibilityTesting:
    """The services' feasibility tester (built once per Services bundle)."""
    tester = s.feasibility
    if tester is None:
        tester = FeasibilityTester(s.robot, s.kinematics, s.scene, s.cartesian)
        s.feasibility = tester
    return tester


def _support_z(s: Services, goal: PickupGoal) -> float | None:
    """The top of the goal's support surface in the planning scene (robot_frame), when known."""
    name = goal.collision_support_surface_name
    scene = getattr(s, "scene", None)
    if not name or scene is None or name not in scene.object_names():
        return None
    return support_height(scene.object(name), s.robot.base_pose)


def _surroundings(s: Services, goal: PickupGoal) -> np.ndarray | None:
    """The surfaces (robot_frame points) of the planning scene's objects around the target: every
    object but the target, the support and what the hand holds (the cluster planner's
    ``surroundings``); None without a scene or a cluster."""
    scene = getattr(s, "scene", None)
    pts = np.asarray(goal.target.cluster.points, dtype=float).reshape(-1, 3)
    if scene is None or not len(pts):
        return None
    skip = {goal.target.collision_name, goal.collision_object_name, goal.collision_support_surface_name,
            *scene.attached_objects()}
    objects = [scene.object(n) for n in scene.object_names() if n not in skip]
    return surroundings_points(objects, s.robot.base_pose, pts.mean(axis=0))


@register_node
class PlanGrasps(BtNode):
    """Grasp candidates: the goal's desired_grasps, else the database planner, else the cluster planner.

    With ``planner: cluster`` it asks the cluster planner only (the tree's second pass when no
    database grasp is feasible): it fails, without an error, when the target has no point cluster.
    """

    PLANNERS = ("auto", "cluster")

    PORTS = (
        Port.input("goal", "PickupGoal", required=True, description="the pickup goal"),
        Port.input("planner", "str", default="auto", choices=PLANNERS, literal_only=True,
                   description="auto: desired_grasps, else database, else cluster; cluster: the cluster planner only"),
        Port.output("grasps", "list", description="grasp candidates, best first"),
        Port.output("source", "str", description="where they came from: desired_grasps, database, cluster or none"),
        Port.output("error", "str", description="set when the goal cannot be served (the result is ERROR)"),
    )

    def _error(self, message: str) -> Status:
        self.write("error", message)
        self.feedback_message = message
        return Status.FAILURE

    def _cluster_only(self, goal: PickupGoal) -> Status:
        s = self.need_services()
        target = goal.target
        if not target.cluster.points or s.cluster_planner is None:
            self.feedback_message = (f"'{target.collision_name}' has no point cluster" if s.cluster_planner is not None
                                     else "no cluster grasp planner is configured")
            return Status.FAILURE
        t0 = time.perf_counter()
        grasps = s.cluster_planner.plan(target, support_z=_support_z(s, goal), surroundings=_surroundings(s, goal))
        s.record("grasp_planning", time.perf_counter() - t0)
        log.info("cluster planner for '%s': %d grasps", target.collision_name, len(grasps))
        self.write("grasps", grasps)
        self.write("source", "cluster")
        self.feedback_message = f"{len(grasps)} grasps (cluster)"
        return Status.SUCCESS

    def update(self) -> Status:
        s = self.services
        goal: PickupGoal = self.read("goal")
        asked = [n for n in ("use_reactive_execution", "use_reactive_lift") if getattr(goal, n)]
        why = sensing_problem(s) if asked else ""
        if why:  # a reactive option on a hand without sensors: ERROR, with the reason
            return self._error(f"{' and '.join(asked)} requested, but {why}")
        if self.read("planner") == "cluster":
            return self._cluster_only(goal)
        if goal.desired_grasps:
            grasps = list(goal.desired_grasps)
            source = "desired_grasps"
        else:
            s = self.need_services()
            t0 = time.perf_counter()
            target = goal.target
            grasps, source = [], ""
            if target.potential_models:
                if s.database_planner is not None:
                    grasps, source = s.database_planner.plan(target), "database"
                    if not grasps and target.cluster.points:
                        log.info("model %d has no grasps in the database; using the cluster planner",
                                 target.potential_models[0].model_id)
                elif not target.cluster.points:
                    return self._error("the target is a recognised model but no database planner is configured")
                else:
                    log.info("no database planner configured; using the cluster planner for '%s'",
                             target.collision_name)
            if not grasps and target.cluster.points:
                if s.cluster_planner is None:
                    return self._error("no cluster grasp planner is configured")
                grasps = s.cluster_planner.plan(target, support_z=_support_z(s, goal), surroundings=_surroundings(s, goal))
                source = "cluster"
            s.record("grasp_planning", time.perf_counter() - t0)
        self.write("grasps", grasps)
        self.write("source", source or "none")
        self.feedback_message = f"{len(grasps)} grasps ({source or 'none'})"
        return Status.SUCCESS


@register_node
class TestGrasps(BtNode):
    """Feasibility of every candidate in the original's order; writes results and the feasible plans."""

    PORTS = (
        Port.input("goal", "PickupGoal", required=True, description="the pickup goal"),
        Port.input("grasps", "list", required=True, description="grasp candidates"),
        Port.input("append", "bool", default=False,
                   description="add to the tested list already there (a second pass with other candidates)"),
        Port.output("plans", "list", description="feasible GraspPlans, in candidate order"),
        Port.output("tested", "list", description="(grasp, GraspResult) for every candidate"),
        Port.output("feasible", "int", description="number of feasible candidates (of this pass)"),
    )

    def update(self) -> Status:
        s = self.need_services()
        goal: PickupGoal = self.read("goal")
        grasps: list[Grasp] = list(self.read("grasps") or [])
        t0 = time.perf_counter()
        report = feasibility_tester(s).test_grasps(goal, grasps, q_near=np.asarray(s.arm.joint_positions()),
                                                   rng=s.rng)
        s.record("feasibility", time.perf_counter() - t0)
        key = self.bound_key("tested")
        before = list(self.blackboard.get(key, []) or []) if key and self.read("append") else []
        self.write("plans", report.plans)
        self.write("tested", before + list(zip(grasps, report.results, strict=True)))
        self.write("feasible", len(report.plans))
        # the tick log's record of why each candidate was rejected
        self.feedback_message = f"{len(report.plans)} feasible; {summarise_results(report.results)}"
        return Status.SUCCESS


def pickup_result(goal: PickupGoal, tested: list[tuple[Grasp, GraspResult]],
                  attempts: list[tuple[Any, GraspResult]], error: str | None) -> PickupResult:
    """The PickupResult from what the tree recorded.

    Attempted grasps are the candidates in candidate order up to the executed attempt that ended
    the action, each with its feasibility code or its execution result (the original's order; see
    :class:`~bt_manip.behaviours.outcome.AttemptHistory`): the successful one, if any, is last. A
    feasibility-only goal reports every candidate with its feasibility code.
    """
    if error:
        return PickupResult(ManipulationResult.ERROR)
    h = attempt_history(tested, attempts, goal.only_perform_feasibility_test, "grasp")
    if goal.only_perform_feasibility_test:
        ok = h.first_feasible is not None
        return PickupResult(ManipulationResult.SUCCESS if ok else ManipulationResult.UNFEASIBLE, h.first_feasible,
                            h.candidates, h.results, h.counts)
    if h.last is not None and h.last[1].result_code is GraspResultCode.SUCCESS:
        return PickupResult(ManipulationResult.SUCCESS, h.last[0], h.candidates, h.results, h.counts)
    if h.last is not None and not h.last[1].continuation_possible:
        lift_failed = h.last[1].result_code is GraspResultCode.LIFT_FAILED
        final = ManipulationResult.LIFT_FAILED if lift_failed else ManipulationResult.FAILED
        return PickupResult(final, None, h.candidates, h.results, h.counts)
    return PickupResult(ManipulationResult.UNFEASIBLE, None, h.candidates, h.results, h.counts)


@register_node
class MakePickupResult(BtNode):
    """Builds the PickupResult; succeeds when it is SUCCESS."""

    PORTS = (
        Port.input("goal", "PickupGoal", required=True, description="the pickup goal"),
        Port.input("tested", "list", default=None, description="(grasp, GraspResult) from TestGrasps"),
        Port.input("attempts", "list", default=None, description="(plan, GraspResult) from Attempt"),
        Port.input("error", "str", default="", description="set when the goal could not be served"),
        Port.output("result", "PickupResult", description="the PickupResult"),
    )

    def update(self) -> Status:
        result = pickup_result(self.read("goal"), list(self.read("tested") or []),
                               list(self.read("attempts") or []), self.read("error") or None)
        self.write("result", result)
        self.feedback_message = result.manipulation_result.name
        self.failure_code = result.manipulation_result.name  # read by Executive.failure()
        return Status.SUCCESS if result.manipulation_result is ManipulationResult.SUCCESS else Status.FAILURE
