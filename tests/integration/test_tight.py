"""Pickups in tight spaces (hand-made scenes): a block 3 cm from a 28 cm wall, a flat mesh 4 cm
behind a 20 cm tower. Every candidate used to be GRASP_IN_COLLISION: the arm's 2 cm padding at the
grasp (the wrist stands 1 cm from the wall), IK that did not look for a collision-free wrist, the
cluster planner taking the top face of a block whose sides the wall hides for the whole object,
and no candidate leaning away from the tower."""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from bt_manip.geometry import quat_to_matrix
from bt_manip.msgs import GraspResultCode as G
from tests.integration.conftest import LIFT, SCENES, run_task

PICKUP = {"lift": LIFT, "allow_gripper_support_collision": True}


def lifted(run, name: str) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Asserts the pickup succeeded and lifted ``name``; the executed grasp's closing axis."""
    result = run.outcome.results["pickup"]
    codes = [r.result_code.name for r in result.attempted_grasp_results]
    assert run.outcome.status is Status.SUCCESS, codes
    assert result.attempted_grasp_results[-1].result_code is G.SUCCESS
    rise = run.outcome.objects[name].position[2] - run.start_poses[name].position[2]
    assert rise >= LIFT["min_distance"], f"{name} rose only {rise:.3f} m"
    assert run.fingers[0] > 0.004, "the hand should be holding the object"
    return quat_to_matrix(result.grasp.grasp_pose.orientation)[:, 1]


@pytest.mark.parametrize("scene, normal", [("tight_wall.yaml", (1, 0, 0)), ("tight_wall_side.yaml", (0, 1, 0))])
def test_block_3cm_from_a_28cm_wall_is_picked_closing_parallel_to_it(scene: str, normal: tuple[int, ...]) -> None:
    run = run_task("pickup", SCENES / scene, {"pickup": {"target": "block", **PICKUP}})
    closing = lifted(run, "block")
    assert abs(float(closing @ np.array(normal))) < 0.2, f"closing {closing} toward the wall"


def test_flat_mesh_4cm_behind_a_20cm_tower_is_picked_leaving_the_tower() -> None:
    run = run_task("pickup", SCENES / "tight_tower.yaml", {"pickup": {"target": "flat", **PICKUP}})
    lifted(run, "flat")
    assert run.moved("tower") < 0.01
    # the grasp leans away from the tower (the wrist would stand on it otherwise)
    approach = quat_to_matrix(run.outcome.results["pickup"].grasp.grasp_pose.orientation)[:, 2]
    assert approach[2] < -0.8 and approach[0] < -0.2
