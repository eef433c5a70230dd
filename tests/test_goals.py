"""Goal files: conversion, located errors, resolution against perceived objects."""

from __future__ import annotations

import pytest

from bt_manip import msgs
from bt_manip.errors import GoalError
from bt_manip.goals import parse_goal, resolve_pickup

GOAL = """\
pickup:
  target: box1
  lift: {direction: [0, 0, 1], desired_distance: 0.10, min_distance: 0.05}
  allow_gripper_support_collision: true
  max_contact_force: 40.0
place:
  locations:
    - {xy: [0.45, -0.25], yaw: 0.0}
    - {position: [0.5, -0.2, 0.05], orientation: [0, 0, 0, 1]}
  approach: {direction: [0, 0, -1], desired_distance: 0.10, min_distance: 0.05}
  desired_retreat_distance: 0.10
  min_retreat_distance: 0.05
  place_padding: 0.0
"""


def test_goal_file_converts_to_messages() -> None:
    g = parse_goal(GOAL, "base", "goal.yaml")
    assert g.pickup is not None and g.place is not None
    assert g.pickup.collision_object_name == "box1"
    assert g.pickup.lift == msgs.GripperTranslation(msgs.Vector3Stamped("base", (0.0, 0.0, 1.0)), 0.10, 0.05)
    assert g.pickup.allow_gripper_support_collision and g.pickup.max_contact_force == 40.0
    assert g.place.locations[0].xy == (0.45, -0.25) and g.place.locations[1].pose is not None
    assert g.place.goal.approach.direction.vector == (0.0, 0.0, -1.0)
    assert set(g.inputs()) == {"pickup", "place"}


@pytest.mark.parametrize("text, message", [
    ("pickup:\n  target: box1\n  lfit: {}\n", "goal.yaml:3:3: pickup.lfit: unknown key 'lfit' (did you mean 'lift'?)"),
    ("pickup:\n  lift: {direction: [0, 0, 1]}\n", "goal.yaml:1:1: pickup: missing required key 'target'"),
    ("pickup:\n  target: box1\n  lift: {direction: [0, 0]}\n", "goal.yaml:3:10: pickup.lift.direction: expected a list of 3"),
    ("pickup:\n  target: box1\n  max_contact_force: lots\n", "goal.yaml:3:3: pickup.max_contact_force: expected a number"),
    ("pickup:\n  target: box1\n  lift: {direction: [0, 0, 1], desired_distance: 0.05, min_distance: 0.1}\n",
     "pickup.lift.min_distance: min_distance (0.1) exceeds desired_distance (0.05)"),
    ("pick:\n  target: box1\n", "goal.yaml:1:1: pick: unknown key 'pick' (did you mean 'pickup'?)"),
    ("place:\n  approach: {direction: [0, 0, -1]}\n", "goal.yaml:1:1: place: give 'locations'"),
    ("place:\n  locations:\n    - {xy: [0.4, 0.1], position: [0, 0, 0]}\n", "place.locations[0]: give either xy"),
    ("place:\n  locations: [{xy: [0.4, 0.1]}]\n  yaw_order: least\n",
     "goal.yaml:3:3: place.yaw_order: expected one of 'given', 'least_turn', got 'least'"),
    ("pickup: [1, 2\n", "goal.yaml:2:1: YAML syntax error"),
])
def test_bad_goal_files_are_located(text: str, message: str) -> None:
    with pytest.raises(GoalError) as info:
        parse_goal(text, "base", "goal.yaml")
    assert any(message in str(p) for p in info.value.problems), [str(p) for p in info.value.problems]


def test_unknown_target_names_the_line_and_the_objects() -> None:
    g = parse_goal("pickup:\n  target: bx1\n", "base", "goal.yaml")
    objects = {"box1": msgs.GraspableObject("base", collision_name="box1"), "can": msgs.GraspableObject()}
    with pytest.raises(GoalError, match=r"goal.yaml:2:3: pickup.target: perception saw no object 'bx1' "
                                        r"\(did you mean 'box1'\?\); objects seen: 'box1', 'can'"):
        resolve_pickup(g, objects, "table")
    seen = msgs.GraspableObject("base", cluster=msgs.PointCluster("base", ((0.5, 0.0, 0.05),)), collision_name="box1")
    goal = resolve_pickup(parse_goal("pickup:\n  target: box1\n", "base"), {"box1": seen}, "table")
    assert goal.target == seen and goal.collision_support_surface_name == "table"


def test_resolving_the_pickup_of_a_goal_file_without_one_is_a_located_goal_error() -> None:
    gf = parse_goal("place:\n  locations: [{xy: [0.4, 0.2]}]\n", "base", "only_place.yaml")
    with pytest.raises(GoalError, match=r"only_place.yaml.*no 'pickup' section: there is no pickup goal to resolve"):
        resolve_pickup(gf, {}, "table")
