"""Reasons of rejected and failed candidates, end to end: in the result, in the tick log, and in
``bt-manip run -v``'s summary."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from py_trees.common import Status

from bt_manip.cli import run
from bt_manip.msgs import FailureReason, GraspResult
from bt_manip.msgs import GraspResultCode as G
from bt_manip.reasons import format_reason, summarise_results
from tests.integration.conftest import LIFT, SCENES, run_task


def overhead(x: float, y: float, z: float) -> dict:
    return {"grasp_pose": {"position": [x, y, z], "orientation": [1, 0, 0, 0]},
            "desired_approach_distance": 0.10, "min_approach_distance": 0.05}


def test_an_executed_failure_carries_the_failing_node_and_its_message() -> None:
    run_ = run_task("pickup", "tabletop", {"pickup": {"target": "box1", "lift": LIFT,
                                                      "desired_grasps": [overhead(0.5, 0.2, 0.06)]}})
    last = run_.outcome.results["pickup"].attempted_grasp_results[-1]
    assert run_.outcome.status is Status.FAILURE and last.result_code is G.GRASP_FAILED
    assert last.reason == FailureReason(stage="grasp_failed", message="the hand closed on nothing")


def test_wall_beside_rejections_name_the_fingers_and_the_wall_in_result_log_and_console(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # grasps closing across y first (the cluster planner ranks those last: it sees the wall), then
    # one closing across x
    across_x = {**overhead(0.5, 0.0, 0.07), "grasp_pose": {"position": [0.5, 0.0, 0.07],
                                                           "orientation": [0.7071068, 0.7071068, 0, 0]}}
    goal = tmp_path / "goal.yaml"
    goal.write_text(yaml.safe_dump({"pickup": {"target": "box1", "lift": LIFT, "desired_grasps": [
        overhead(0.5, 0.0, 0.07), overhead(0.5, 0.005, 0.07), across_x]}}))
    out, log = tmp_path / "r.json", tmp_path / "run.jsonl"
    assert run(["-v", "run", "pickup", "--scene", str(SCENES / "wall_beside.yaml"), "--goal", str(goal),
                "--json", str(out), "--log", str(log)]) == 0
    results = json.loads(out.read_text())["pickup"]["attempted_grasp_results"]
    rejected = [r for r in results if r["result_code"] == "GRASP_IN_COLLISION"]
    assert rejected and results[-1]["result_code"] == "SUCCESS" and results[-1]["reason"] is None
    for r in rejected:  # the wall is 1.5 cm beside the box: the open fingers stand in it
        pairs = r["reason"]["contacts"]
        assert pairs and pairs[0]["object"] == "wall" and pairs[0]["depth_mm"] > 0
        assert pairs[0]["link"] in ("panda_hand", "panda_leftfinger", "panda_rightfinger")
    console = capsys.readouterr().out
    line = next(ln for ln in console.splitlines() if ln.startswith("pickup:") and "candidate" in ln)
    assert f"{len(rejected)} GRASP_IN_COLLISION (" in line and "-wall " in line and " mm \u00d7" in line
    # the tick log: TestGrasps' feedback is the same summary
    feedback = [ch["feedback"] for rec in map(json.loads, log.read_text().splitlines()) if rec.get("type") == "tick"
                for ch in rec["changes"] if ch["type"] == "TestGrasps" and ch["status"] == "SUCCESS"]
    assert feedback and "GRASP_IN_COLLISION (" in feedback[0] and "-wall " in feedback[0]


def test_summary_groups_by_code_and_by_the_deepest_pair() -> None:
    from bt_manip.msgs import ContactPair

    def hit(link: str, depth: float) -> GraspResult:
        return GraspResult(G.GRASP_IN_COLLISION, True, FailureReason("floating_hand_grasp",
                                                                     (ContactPair(link, "wall", depth),)))

    ik = GraspResult(G.GRASP_OUT_OF_REACH, True, FailureReason("ik", ik_position_error_m=0.041, ik_angle_error_rad=0.12))
    results = [hit("panda_leftfinger", 7.0)] * 5 + [hit("panda_leftfinger", 6.2)] + [hit("panda_hand", 3.0)] * 3 \
        + [ik, GraspResult(G.SUCCESS, True)]
    assert summarise_results(results) == (
        "11 candidates: 9 GRASP_IN_COLLISION (panda_leftfinger-wall 7 mm \u00d76, panda_hand-wall 3 mm \u00d73), "
        "1 GRASP_OUT_OF_REACH (IK residual 41 mm / 0.12 rad \u00d71), 1 SUCCESS")
    # the plain-data form (the result JSON) gives the same
    from bt_manip.msgs import to_dict
    assert summarise_results([to_dict(r) for r in results]) == summarise_results(results)
    assert format_reason(ik.reason) == "ik: IK residual 41.0 mm / 0.120 rad"
