"""End-to-end pick and place (trees/pick_and_place.yaml) and the clear_table example task."""

from __future__ import annotations

import math

import numpy as np
import pytest
from py_trees.common import Status

from bt_manip import api
from bt_manip.bench.pick_place import orientation_error
from bt_manip.msgs import ManipulationResult as M
from bt_manip.msgs import PlaceLocationResultCode as P
from tests.integration.conftest import LIFT, run_task

APPROACH = {"direction": [0, 0, -1], "desired_distance": 0.10, "min_distance": 0.05}


def goal(*locations: dict) -> dict:
    return {"pickup": {"target": "box1", "lift": LIFT, "allow_gripper_support_collision": True},
            "place": {"locations": list(locations), "approach": APPROACH,
                      "desired_retreat_distance": 0.10, "min_retreat_distance": 0.05}}


def place_codes(run) -> list[str]:  # type: ignore[no-untyped-def]
    return [r.result_code.name for r in run.outcome.results["place"].attempted_location_results]


def test_pick_and_place_puts_the_box_where_asked() -> None:
    run = run_task("pick_and_place", "tabletop", goal({"xy": [0.45, -0.25], "yaw": 0.3}))
    assert run.outcome.status is Status.SUCCESS, place_codes(run)
    place = run.outcome.results["place"]
    assert place.manipulation_result is M.SUCCESS and place.attempted_location_results[-1].result_code is P.SUCCESS
    final = run.outcome.objects["box1"]
    assert math.hypot(final.position[0] - 0.45, final.position[1] + 0.25) < 0.02
    assert abs(final.position[2] - run.start_poses["box1"].position[2]) < 0.01, "resting on the table"
    assert orientation_error(place.place_location, final, math.pi / 2) < 0.1
    assert run.fingers[0] > 0.03, "the hand let go"


def test_first_location_unfeasible_second_works_both_listed() -> None:
    run = run_task("pick_and_place", "tabletop", goal({"xy": [1.3, 0.0]}, {"xy": [0.5, 0.25], "yaw": 0.0}))
    place = run.outcome.results["place"]
    assert place.manipulation_result is M.SUCCESS, place_codes(run)
    codes = place_codes(run)
    assert codes[0] in ("PLACE_OUT_OF_REACH", "PREPLACE_OUT_OF_REACH", "RETREAT_OUT_OF_REACH") and codes[-1] == "SUCCESS"
    assert len(place.attempted_locations) == 2
    assert place.place_location.position[:2] == pytest.approx((0.5, 0.25))
    assert math.hypot(run.outcome.objects["box1"].position[0] - 0.5, run.outcome.objects["box1"].position[1] - 0.25) < 0.02


def test_every_location_unfeasible_keeps_the_object_held() -> None:
    run = run_task("pick_and_place", "tabletop", goal({"xy": [1.3, 0.0]}, {"xy": [0.0, 0.0]}))
    place = run.outcome.results["place"]
    assert run.outcome.status is Status.FAILURE
    assert place.manipulation_result is M.UNFEASIBLE and place.place_location is None
    assert len(place.attempted_locations) == 2 and all(r.continuation_possible for r in place.attempted_location_results)
    assert run.outcome.objects["box1"].position[2] > run.start_poses["box1"].position[2] + 0.04, "still lifted"
    assert run.fingers[0] > 0.004, "still holding"


def test_workcell_picks_then_places_and_refuses_place_with_an_empty_hand() -> None:
    with api.Workcell("tabletop", seed=1) as cell:
        picked = cell.pickup("box1", lift=LIFT, allow_gripper_support_collision=True)
        assert picked.manipulation_result is M.SUCCESS
        placed = cell.place(locations=[{"xy": [0.55, 0.2]}], approach=APPROACH)
        assert placed.manipulation_result is M.SUCCESS
        pos = cell.session.object_poses()["box1"].position
        assert math.hypot(pos[0] - 0.55, pos[1] - 0.2) < 0.02
        with pytest.raises(Exception, match="the hand holds nothing"):
            cell.place(locations=[{"xy": [0.5, 0.0]}])


def test_clear_table_example_moves_every_object_onto_the_tray() -> None:
    from pathlib import Path

    goal_file = Path(__file__).resolve().parents[2] / "config" / "goals" / "clear_table.yaml"
    with api.open_task("trees/examples/clear_table.yaml", "clear_table", goal_file, seed=0) as task:
        out = task.run()
        names = task.executive.get("names")
        tray = task.session.services.scene.object("tray")
    assert out.status is Status.SUCCESS, task.executive.get("failed")
    assert sorted(names) == ["block", "box1", "can"]
    cx, cy = tray.pose.position[0], tray.pose.position[1]
    for name in names:
        p = out.objects[name].position
        assert abs(p[0] - cx) < tray.dimensions[0] / 2 and abs(p[1] - cy) < tray.dimensions[1] / 2, name
        assert p[2] > 0.01, f"{name} rests on the tray"
    xy = np.array([out.objects[n].position[:2] for n in names])
    assert min(np.linalg.norm(xy[i] - xy[j]) for i in range(3) for j in range(i)) > 0.04, "no two on top of each other"
