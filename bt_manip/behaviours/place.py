"""Place nodes: place locations (written or generated in a region), feasibility, PlaceResult bookkeeping."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
from py_trees.common import Status

from bt_manip.behaviours.outcome import code_counts
from bt_manip.behaviours.pickup import feasibility_tester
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
from bt_manip.services.contexts import object_name
from bt_manip.services.place_locations import footprint_radius, region_locations, resting_location, top_z


@register_node
class PlanPlaceLocations(BtNode):
    """Place locations of the goal (poses, or xy + yaw resting on the support), or generated in its region."""

    PORTS = (
        Port.input("place", "any", required=True, description="the place section (PlaceGoalSpec or PlaceGoal)"),
        Port.input("pickup", "PickupGoal", required=True, description="the pickup goal (object and support names)"),
        Port.input("grasp", "any", default=None, description="the grasp holding the object (from the PickupResult)"),
        Port.input("object_pose", "pose", required=True, description="the object's pose when it was picked up"),
        Port.input("release_height", "float", default=0.003, description="height above resting to release at (m)"),
        Port.output("goal", "PlaceGoal", description="the resolved PlaceGoal"),
        Port.output("locations", "list", description="place locations (object poses), in order"),
    )

    def update(self) -> Status:
        s = self.services
        assert s is not None, f"{self.name}: needs the robot's services"
        spec = self.read("place")
        if isinstance(spec, PlaceGoal):
            spec = PlaceGoalSpec(goal=spec)
        pickup: PickupGoal = self.read("pickup")
        name = object_name(pickup)
        start_support = pickup.collision_support_surface_name
        support = spec.goal.collision_support_surface_name or start_support
        start_pose = self.read("object_pose")
        lift = float(self.read("release_height"))
        t0 = time.perf_counter()
        try:
            start_top = top_z(s.scene.object(start_support))
            top = top_z(s.scene.object(support))
        except Exception as exc:  # noqa: BLE001 - unknown support or one without a top: a planning failure
            self.feedback_message = f"cannot use support surface: {exc}"
            return Status.FAILURE
        locations = list(spec.goal.place_locations)
        for loc in spec.locations:
            if loc.pose is not None:
                locations.append(loc.pose)
            else:
                assert loc.xy is not None
                locations.append(resting_location(loc.xy, loc.yaw, start_pose, start_top, top, lift))
        if spec.region is not None:
            region = spec.region
            surface = region.surface or support
            others = []
            for other in s.scene.object_names():
                if other in (name, surface, start_support) or other in s.scene.attached_objects():
                    continue
                p = s.scene.object_pose(other)
                others.append((p.position[0], p.position[1], footprint_radius(s.scene.object(other))))
            locations += region_locations(s.scene.object(surface), s.scene.object(name), start_pose, start_top,
                                          others, lo=region.min, hi=region.max, yaws=region.yaws,
                                          spacing=region.spacing, max_locations=region.max_locations, lift=lift)
        s.record("place_locations", time.perf_counter() - t0)
        grasp = self.read("grasp")
        goal = replace(spec.goal, place_locations=tuple(locations), collision_object_name=name,
                       collision_support_surface_name=support,
                       **({"grasp": grasp} if grasp is not None else {}))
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
        s = self.services
        assert s is not None, f"{self.name}: needs the robot's services"
        goal: PlaceGoal = self.read("goal")
        t0 = time.perf_counter()
        report = feasibility_tester(s).test_places(goal, goal.place_locations, self.read("object_in_hand"),
                                                   s.hand.finger_positions(),
                                                   q_near=np.asarray(s.arm.joint_positions()), rng=s.rng)
        s.record("feasibility", time.perf_counter() - t0)
        self.write("plans", report.plans)
        self.write("tested", list(zip(goal.place_locations, report.results, strict=True)))
        self.feedback_message = f"{len(report.plans)} of {len(goal.place_locations)} feasible {code_counts(report.results)}"
        return Status.SUCCESS


def place_result(goal: PlaceGoal, tested: list[tuple[Any, PlaceLocationResult]],
                 attempts: list[tuple[Any, PlaceLocationResult]]) -> PlaceResult:
    """The PlaceResult: infeasible locations (in order) then the executed attempts, the successful one last."""
    if goal.only_perform_feasibility_test:
        ok = [loc for loc, r in tested if r.result_code is PlaceLocationResultCode.SUCCESS]
        return PlaceResult(ManipulationResult.SUCCESS if ok else ManipulationResult.UNFEASIBLE, ok[0] if ok else None,
                           tuple(loc for loc, _ in tested), tuple(r for _, r in tested))
    infeasible = [(loc, r) for loc, r in tested if r.result_code is not PlaceLocationResultCode.SUCCESS]
    executed = [(getattr(item, "location", item), r) for item, r in attempts]
    tried = infeasible + executed
    locs, results = tuple(loc for loc, _ in tried), tuple(r for _, r in tried)
    if executed and executed[-1][1].result_code is PlaceLocationResultCode.SUCCESS:
        return PlaceResult(ManipulationResult.SUCCESS, executed[-1][0], locs, results)
    if executed and not executed[-1][1].continuation_possible:
        code = executed[-1][1].result_code
        final = (ManipulationResult.RETREAT_FAILED if code is PlaceLocationResultCode.RETREAT_FAILED
                 else ManipulationResult.FAILED)
        return PlaceResult(final, executed[-1][0] if code is PlaceLocationResultCode.RETREAT_FAILED else None,
                           locs, results)
    return PlaceResult(ManipulationResult.UNFEASIBLE, None, locs, results)


@register_node
class MakePlaceResult(BtNode):
    """Builds the PlaceResult; succeeds when it is SUCCESS."""

    PORTS = (
        Port.input("goal", "PlaceGoal", required=True, description="the resolved place goal"),
        Port.input("tested", "list", default=None, description="(location, result) from TestPlaceLocations"),
        Port.input("attempts", "list", default=None, description="(plan, result) from Attempt"),
        Port.output("result", "PlaceResult", description="the PlaceResult"),
    )

    def update(self) -> Status:
        result = place_result(self.read("goal"), list(self.read("tested") or []), list(self.read("attempts") or []))
        self.write("result", result)
        self.feedback_message = result.manipulation_result.name
        return Status.SUCCESS if result.manipulation_result is ManipulationResult.SUCCESS else Status.FAILURE
