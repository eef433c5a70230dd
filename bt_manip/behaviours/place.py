"""Place nodes: place locations (written or generated in a region), feasibility, PlaceResult bookkeeping."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
from py_trees.common import Status

from bt_manip.behaviours.outcome import attempt_history
from bt_manip.behaviours.pickup import feasibility_tester
from bt_manip.errors import ServiceError
from bt_manip.goals import PlaceGoalSpec
from bt_manip.language import BtNode, Port, register_node
from bt_manip.msgs import (
    ManipulationResult,
    PickupGoal,
    PlaceGoal,
    PlaceLocationResult,
    PlaceLocationResultCode,
    PlaceResult,
)
from bt_manip.reasons import summarise_results
from bt_manip.services.contexts import object_name
from bt_manip.services.place_locations import resolve_locations


def resolve_place_goal(scene: Any, place: Any, pickup: PickupGoal, grasp: Any, object_pose: Any,
                       release_height: float) -> PlaceGoal:
    """The PlaceGoal of a place section (PlaceGoalSpec or PlaceGoal) for the object of ``pickup``,
    resting at ``object_pose`` before it is picked up: its locations resolved (see
    :func:`~bt_manip.services.place_locations.resolve_locations`), the grasp set when given.

    Raises:
        ServiceError: an unknown support, or one without a top.
    """
    spec = PlaceGoalSpec(goal=place) if isinstance(place, PlaceGoal) else place
    name = object_name(pickup)
    start_support = pickup.collision_support_surface_name
    support = spec.goal.collision_support_surface_name or start_support
    locations = resolve_locations(scene, spec, name, start_support, support, object_pose, release_height)
    return replace(spec.goal, place_locations=tuple(locations), collision_object_name=name,
                   collision_support_surface_name=support, **({"grasp": grasp} if grasp is not None else {}))


@register_node
class PlanPlaceLocations(BtNode):
    """Place locations of the goal (poses, or xy + yaw resting on the support), or generated in its region."""

    PORTS = (
        Port.input("place", "any", required=True, description="the place section (PlaceGoalSpec or PlaceGoal)"),
        Port.input("pickup", "PickupGoal", required=True, description="the pickup goal (object and support names)"),
        Port.input("grasp", "any", default=None, description="the grasp holding the object (from the PickupResult)"),
        Port.input("object_pose", "pose", required=True, description="the object's pose when it was picked up"),
        Port.input("release_height", "float", default=0.003, minimum=0.0, description="height above resting to release at (m)"),
        Port.output("goal", "PlaceGoal", description="the resolved PlaceGoal"),
        Port.output("locations", "list", description="place locations (object poses), in order"),
    )

    def update(self) -> Status:
        s = self.need_services()
        t0 = time.perf_counter()
        try:
            goal = resolve_place_goal(s.scene, self.read("place"), self.read("pickup"), self.read("grasp"),
                                      self.read("object_pose"), float(self.read("release_height")))
        except ServiceError as exc:  # an unknown support, or one without a top: a planning failure
            self.feedback_message = f"cannot resolve the place locations: {exc}"
            return Status.FAILURE
        s.record("place_locations", time.perf_counter() - t0)
        locations = list(goal.place_locations)
        self.write("goal", goal)
        self.write("locations", locations)
        self.feedback_message = f"{len(locations)} place locations"
        return Status.SUCCESS


@register_node
class TestPlaceLocations(BtNode):
    """Feasibility of every place location in the original's order; writes results and feasible plans."""

    PORTS = (
        Port.input("goal", "PlaceGoal", required=True, description="the resolved place goal"),
        Port.input("object_in_hand", "pose", required=True, description="the object's pose in the hand frame"),
        Port.output("plans", "list", description="feasible PlacePlans, in location order"),
        Port.output("tested", "list", description="(location, PlaceLocationResult) for every location"),
    )

    def update(self) -> Status:
        s = self.need_services()
        goal: PlaceGoal = self.read("goal")
        t0 = time.perf_counter()
        report = feasibility_tester(s).test_places(goal, goal.place_locations, self.read("object_in_hand"),
                                                   s.hand.finger_positions(),
                                                   q_near=np.asarray(s.arm.joint_positions()), rng=s.rng)
        s.record("feasibility", time.perf_counter() - t0)
        self.write("plans", report.plans)
        self.write("tested", list(zip(goal.place_locations, report.results, strict=True)))
        self.feedback_message = f"{len(report.plans)} feasible; {summarise_results(report.results)}"
        return Status.SUCCESS


def place_result(goal: PlaceGoal, tested: list[tuple[Any, PlaceLocationResult]],
                 attempts: list[tuple[Any, PlaceLocationResult]], error: str | None = None) -> PlaceResult:
    """The PlaceResult: locations in order up to the executed attempt that ended the action, each with
    its feasibility code or execution result, the successful one last (see ``AttemptHistory``); ERROR
    when the goal could not be served (``error``)."""
    if error:
        return PlaceResult(ManipulationResult.ERROR)
    h = attempt_history(tested, attempts, goal.only_perform_feasibility_test, "location")
    if goal.only_perform_feasibility_test:
        ok = h.first_feasible is not None
        return PlaceResult(ManipulationResult.SUCCESS if ok else ManipulationResult.UNFEASIBLE, h.first_feasible,
                           h.candidates, h.results, h.counts)
    if h.last is not None and h.last[1].result_code is PlaceLocationResultCode.SUCCESS:
        return PlaceResult(ManipulationResult.SUCCESS, h.last[0], h.candidates, h.results, h.counts)
    if h.last is not None and not h.last[1].continuation_possible:
        if h.last[1].result_code is PlaceLocationResultCode.RETREAT_FAILED:  # placed, but the retreat fell short
            return PlaceResult(ManipulationResult.RETREAT_FAILED, h.last[0], h.candidates, h.results, h.counts)
        return PlaceResult(ManipulationResult.FAILED, None, h.candidates, h.results, h.counts)
    return PlaceResult(ManipulationResult.UNFEASIBLE, None, h.candidates, h.results, h.counts)


@register_node
class MakePlaceResult(BtNode):
    """Builds the PlaceResult; succeeds when it is SUCCESS."""

    PORTS = (
        Port.input("goal", "PlaceGoal", required=True, description="the resolved place goal"),
        Port.input("tested", "list", default=None, description="(location, result) from TestPlaceLocations"),
        Port.input("attempts", "list", default=None, description="(plan, result) from Attempt"),
        Port.input("error", "str", default="", description="set when the goal could not be served"),
        Port.output("result", "PlaceResult", description="the PlaceResult"),
    )

    def update(self) -> Status:
        result = place_result(self.read("goal"), list(self.read("tested") or []), list(self.read("attempts") or []),
                              self.read("error") or None)
        self.write("result", result)
        self.feedback_message = result.manipulation_result.name
        self.failure_code = result.manipulation_result.name  # read by Executive.failure()
        return Status.SUCCESS if result.manipulation_result is ManipulationResult.SUCCESS else Status.FAILURE
