"""ListObjects, MakePickupGoal and MakePlaceGoal against a scripted perception.

MakePickupGoal on a real world (a name and an object as seen) is driven in
``tests/test_robustness.py::test_make_pickup_goal_takes_an_object_by_name_or_as_seen``.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from py_trees.common import Status

from bt_manip.behaviours.task import ListObjects, MakePickupGoal, MakePlaceGoal
from bt_manip.goals import PlaceGoalSpec
from bt_manip.language.node import Bindings
from bt_manip.msgs import GraspableObject, PickupGoal, PointCluster
from bt_manip.robot import load_robot

ROBOT = load_robot("panda")


def seen(name: str, *points: tuple[float, float, float]) -> GraspableObject:
    return GraspableObject(cluster=PointCluster("base", points), collision_name=name)


FAR = seen("far", (0.7, 0.3, 0.05), (0.7, 0.3, 0.07))
NEAR = seen("near", (0.4, 0.0, 0.05), (0.42, 0.0, 0.05))
MIDDLE = seen("middle", (0.5, -0.1, 0.05))
HIDDEN = GraspableObject(collision_name="hidden")  # no points: perception lists it but there is nothing to grasp


class ScriptedPerception:
    def __init__(self, objects: list[GraspableObject]) -> None:
        self.objects = objects
        self.calls = 0

    def perceive(self) -> Any:
        self.calls += 1
        return SimpleNamespace(objects=list(self.objects), support_surface="table")


def services(objects: list[GraspableObject]) -> Any:
    return SimpleNamespace(robot=ROBOT, perception=ScriptedPerception(objects))


def test_list_objects_nearest_first_without_the_excluded_and_the_empty() -> None:
    bindings = Bindings.of(exclude=["middle"], objects="$objects", names="$names")
    node = ListObjects("list", bindings, services([FAR, HIDDEN, MIDDLE, NEAR]))
    assert node.update() is Status.SUCCESS
    assert bindings.blackboard.data["objects"] == [NEAR, FAR] and bindings.blackboard.data["names"] == ["near", "far"]
    assert node.feedback_message == "2 objects: near, far"


def make_pickup(obj: Any, section: dict[str, Any], s: Any) -> tuple[Status, Any, str]:
    bindings = Bindings.of(object=obj, section=section, goal="$goal")
    node = MakePickupGoal("make", bindings, s)
    status = node.update()
    return status, bindings.blackboard.data.get("goal"), node.feedback_message


def test_make_pickup_goal_from_an_object_as_seen_takes_the_section_keys() -> None:
    s = services([FAR])
    status, goal, msg = make_pickup(NEAR, {"allow_gripper_support_collision": True}, s)
    assert status is Status.SUCCESS and msg == "pick up 'near'" and isinstance(goal, PickupGoal)
    assert goal.target == NEAR and goal.collision_object_name == "near" and goal.allow_gripper_support_collision
    assert goal.collision_support_surface_name == "table" and s.perception.calls == 0  # as seen: no new look


def test_make_pickup_goal_by_name_asks_perception_and_fails_on_an_unseen_name() -> None:
    s = services([NEAR, FAR])
    status, goal, _ = make_pickup("far", {}, s)
    assert status is Status.SUCCESS and goal.target == FAR and s.perception.calls == 1
    status, goal, msg = make_pickup("cup", {}, s)
    assert status is Status.FAILURE and goal is None
    assert msg.startswith("perception saw no object 'cup'") and "near" in msg and "far" in msg


def test_make_pickup_goal_with_a_bad_section_fails_saying_what_is_wrong() -> None:
    status, goal, msg = make_pickup(NEAR, {"lift": "up"}, services([]))
    assert status is Status.FAILURE and goal is None and msg.startswith("pickup.lift: ")


def test_make_place_goal_from_a_section_and_a_bad_one() -> None:
    bindings = Bindings.of(section={"locations": [{"xy": [0.4, 0.2], "yaw": 0.5}]}, goal="$goal")
    node = MakePlaceGoal("make", bindings, services([]))
    assert node.update() is Status.SUCCESS and node.feedback_message == "place goal ready"
    spec = bindings.blackboard.data["goal"]
    assert isinstance(spec, PlaceGoalSpec) and [(loc.xy, loc.yaw) for loc in spec.locations] == [((0.4, 0.2), 0.5)]
    bad = MakePlaceGoal("bad", Bindings.of(section={"locations": [{"xy": [0.4]}]}, goal="$goal"), services([]))
    assert bad.update() is Status.FAILURE and bad.feedback_message.startswith("place.locations[0].xy: ")
