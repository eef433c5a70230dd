"""End-to-end pickups in the simulated world (trees/pickup.yaml with the default services)."""

from __future__ import annotations

import pytest
from py_trees.common import Status

from bt_manip.msgs import GraspResultCode as G
from bt_manip.msgs import ManipulationResult as M
from tests.integration.conftest import LIFT, SCENES, run_task


def codes(run) -> list[str]:  # type: ignore[no-untyped-def]
    return [r.result_code.name for r in run.outcome.results["pickup"].attempted_grasp_results]


def assert_lifted(run, name: str) -> None:  # type: ignore[no-untyped-def]
    result = run.outcome.results["pickup"]
    assert run.outcome.status is Status.SUCCESS, codes(run)
    assert result.manipulation_result is M.SUCCESS
    assert result.attempted_grasp_results[-1].result_code is G.SUCCESS
    assert result.attempted_grasps[-1] == result.grasp
    rise = run.outcome.objects[name].position[2] - run.start_poses[name].position[2]
    assert rise >= LIFT["min_distance"], f"{name} rose only {rise:.3f} m"
    assert run.fingers[0] > 0.004, "the hand should be holding the object"


@pytest.mark.parametrize("name", ["box1", "can", "duck"])
def test_unknown_objects_of_the_mixed_scene_are_picked(name: str) -> None:
    run = run_task("pickup", "tabletop_mixed", {"pickup": {"target": name, "lift": LIFT,
                                                           "allow_gripper_support_collision": True}})
    assert_lifted(run, name)


def test_wall_beside_the_object_fails_first_grasps_then_one_succeeds() -> None:
    run = run_task("pickup", SCENES / "wall_beside.yaml", {"pickup": {"target": "box1", "lift": LIFT}})
    assert_lifted(run, "box1")
    c = codes(run)
    assert c[0] == "GRASP_IN_COLLISION" and c[-1] == "SUCCESS"
    tested = run.blackboard["tested"]
    assert tested[0][1].result_code is G.GRASP_IN_COLLISION
    assert any(r.result_code is G.SUCCESS for _, r in tested[1:])


def test_unreachable_object_is_unfeasible_with_every_attempt_listed_and_unmoved() -> None:
    run = run_task("pickup", SCENES / "unreachable.yaml", {"pickup": {"target": "far_box", "lift": LIFT}})
    result = run.outcome.results["pickup"]
    assert run.outcome.status is Status.FAILURE
    assert result.manipulation_result is M.UNFEASIBLE
    assert len(result.attempted_grasps) == len(run.blackboard["grasps"]) > 0
    assert "GRASP_OUT_OF_REACH" in codes(run)
    assert set(codes(run)) <= {c.name for c in G if c.value <= G.LIFT_UNFEASIBLE}, "feasibility codes only"
    assert all(r.continuation_possible for r in result.attempted_grasp_results)
    assert run.moved("far_box") < 1e-3


def test_box_too_wide_for_the_hand_is_unfeasible() -> None:
    run = run_task("pickup", SCENES / "too_wide.yaml", {"pickup": {"target": "wide_box", "lift": LIFT}})
    assert run.outcome.results["pickup"].manipulation_result is M.UNFEASIBLE
    assert run.blackboard["grasps"] == [] and codes(run) == []
    assert run.moved("wide_box") < 1e-3


def test_feasibility_only_reports_every_candidate_and_moves_nothing() -> None:
    run = run_task("pickup", "tabletop", {"pickup": {"target": "box1", "lift": LIFT,
                                                     "only_perform_feasibility_test": True}})
    result = run.outcome.results["pickup"]
    assert result.manipulation_result is M.SUCCESS
    assert len(result.attempted_grasps) == len(run.blackboard["grasps"])
    assert any(c == "SUCCESS" for c in codes(run)) and result.grasp is not None
    assert abs(run.arm_q - run.home).max() < 0.02, "the arm must not move"
    assert run.moved("box1") < 1e-3


def overhead(x: float, y: float, z: float) -> dict:
    return {"grasp_pose": {"position": [x, y, z], "orientation": [1, 0, 0, 0]},
            "desired_approach_distance": 0.10, "min_approach_distance": 0.05}


def test_caller_supplied_grasp_is_used() -> None:
    run = run_task("pickup", "tabletop", {"pickup": {"target": "box1", "lift": LIFT,
                                                     "desired_grasps": [overhead(0.5, 0.0, 0.065)]}})
    assert_lifted(run, "box1")
    assert len(run.blackboard["grasps"]) == 1
    assert run.outcome.results["pickup"].grasp.grasp_pose.position == pytest.approx((0.5, 0.0, 0.065))


def test_grasp_closing_on_nothing_ends_grasp_failed() -> None:
    run = run_task("pickup", "tabletop", {"pickup": {"target": "box1", "lift": LIFT,
                                                     "desired_grasps": [overhead(0.5, 0.2, 0.06),
                                                                        overhead(0.5, 0.0, 0.065)]}})
    result = run.outcome.results["pickup"]
    assert run.outcome.status is Status.FAILURE
    assert result.manipulation_result is M.FAILED
    assert codes(run) == ["GRASP_FAILED"], "no continuation after the hand closed on nothing"
    assert result.attempted_grasp_results[-1].continuation_possible is False
    assert run.fingers[0] > 0.03, "the hand is open again after the failed grasp"
    assert run.moved("box1") < 0.01


def test_reactive_execution_is_refused_with_error() -> None:
    run = run_task("pickup", "tabletop", {"pickup": {"target": "box1", "use_reactive_execution": True}})
    assert run.outcome.results["pickup"].manipulation_result is M.ERROR
    assert "reactive grasping is not implemented" in run.blackboard["error"]
