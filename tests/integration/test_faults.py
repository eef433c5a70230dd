"""Every fault kind end to end in the simulated world: the result code, the continuation and the
campaign's invariants (``bt_manip.bench.faults.invariants``) after each."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from bt_manip.bench.faults import CAMPAIGN, Episode, episode_plan, run_episode

ROOT = Path(__file__).resolve().parent.parent.parent
PICKUP = yaml.safe_load((ROOT / "config" / "goals" / "pickup_box1.yaml").read_text())
PICK_AND_PLACE = yaml.safe_load((ROOT / "config" / "goals" / "pick_and_place_box1.yaml").read_text())


def episode(entry: dict[str, Any], tree: str = "pickup", scene: str = "tabletop",
            goal: dict[str, Any] | None = None, tmp: Path | None = None) -> Episode:
    goal = goal or (PICKUP if tree == "pickup" else PICK_AND_PLACE)
    result = tmp / "result.json" if tmp is not None else None
    ep, bad = run_episode(scene, goal, tree, entry, seed=0, result_path=result)
    assert bad == [], bad
    assert ep.fired, f"the fault never fired: {entry}"
    if result is not None:
        assert result.exists()
    return ep


def test_planner_failure_at_the_pregrasp_continues_with_the_next_grasp(tmp_path: Path) -> None:
    ep = episode({"service": "motion_planner", "call": 1, "fail": True}, tmp=tmp_path)
    assert ep.executed[:2] == [("MOVE_ARM_FAILED", True), ("SUCCESS", True)]
    assert ep.result() == "SUCCESS" and ep.truth["held"] == ["box1"] == ep.attached
    assert ep.injected[0]["node"] == "move_to_pregrasp" and ep.injected[0]["kind"] == "motion_planner.fail"


def test_ik_failing_everywhere_makes_every_grasp_unfeasible() -> None:
    ep = episode({"service": "kinematics", "call": "all", "fail": True})
    assert ep.result() == "UNFEASIBLE" and ep.executed == []
    assert {r["result_code"] for r in ep.pickup["attempted_grasp_results"]} == {"GRASP_OUT_OF_REACH"}
    assert all(r["continuation_possible"] for r in ep.pickup["attempted_grasp_results"])


def test_approach_stopping_short_ends_the_pickup_without_continuation() -> None:
    ep = episode({"service": "cartesian", "call": 1, "fraction": 0.3})
    assert ep.executed == [("MOVE_ARM_FAILED", False)] and ep.result() == "FAILED"
    assert "short of the minimum" in ep.reason


def test_lift_stopping_short_is_lift_failed_with_the_object_still_held_and_attached() -> None:
    ep = episode({"service": "cartesian", "call": 2, "fraction": 0.3})
    assert ep.executed == [("LIFT_FAILED", False)] and ep.result() == "LIFT_FAILED"
    assert ep.attached == ["box1"] == ep.truth["held"]


@pytest.mark.parametrize("call, executed, result", [
    (1, [("MOVE_ARM_FAILED", True), ("SUCCESS", True)], "SUCCESS"),  # to the pregrasp: continuation
    (2, [("MOVE_ARM_FAILED", False)], "FAILED"),                     # the approach
    (3, [("LIFT_FAILED", False)], "LIFT_FAILED"),                    # the lift
])
def test_trajectory_aborting_midway(call: int, executed: list[tuple[str, bool]], result: str) -> None:
    ep = episode({"service": "arm", "call": call, "abort_at": 0.5})
    assert ep.executed == executed and ep.result() == result
    assert "aborted at 50%" in ep.injected[0]["detail"]


def test_perception_bias_is_planned_on_and_absorbed_by_the_grasp() -> None:
    ep = episode({"service": "perception", "bias": {"position": [0.015, 0.0, 0.0], "yaw": 0.1}})
    assert ep.result() == "SUCCESS" and ep.truth["held"] == ["box1"]
    assert ep.injected[0]["tick"] == 0 and ep.injected[0]["node"] is None  # the belief, before the first tick


def test_perception_bias_beyond_the_fingers_fails_the_grasp_and_never_succeeds_falsely() -> None:
    ep = episode({"service": "perception", "bias": {"position": [0.0, 0.06, 0.0], "yaw": 0.0}})
    assert ep.result() != "SUCCESS" and ep.truth["held"] == [] == ep.attached


def test_no_cluster_grasps_is_unfeasible() -> None:
    ep = episode({"service": "cluster_planner", "fail": True})
    assert ep.result() == "UNFEASIBLE" and ep.executed == []


def test_no_database_grasps_falls_back_to_the_cluster_planner() -> None:
    goal = {"pickup": {**PICKUP["pickup"], "target": "block"}}
    ep = episode({"service": "database_planner", "fail": True}, scene="clutter", goal=goal)
    assert ep.result() == "SUCCESS" and ep.truth["held"] == ["block"]


def test_forced_failure_of_the_move_to_pregrasp_reports_its_own_code_and_continues() -> None:
    ep = episode({"node": "move_to_pregrasp", "status": "FAILURE"})
    assert ep.executed[:2] == [("MOVE_ARM_FAILED", True), ("SUCCESS", True)] and ep.result() == "SUCCESS"


def test_target_vanishing_at_close_hand_is_grasp_failed_after_release_and_retreat() -> None:
    ep = episode({"node": "close_hand", "world": "remove_target"})
    assert ep.executed == [("GRASP_FAILED", False)] and ep.result() == "FAILED"
    assert ep.attached == [] and ep.reason == "the hand closed on nothing"


def test_target_dropping_during_the_lift_is_lift_failed_and_detached() -> None:
    ep = episode({"node": "lift", "world": "drop_target", "at": 0.5})
    assert ep.executed == [("LIFT_FAILED", False)] and ep.result() == "LIFT_FAILED"
    assert ep.attached == [] == ep.truth["held"]
    assert ep.reason == "the object slipped out of the hand during the lift"


def test_target_pushed_as_the_approach_starts_is_grasped_where_it_now_is() -> None:
    ep = episode({"node": "approach", "world": "push_target", "offset": [0.02, 0.0, 0.0]})
    assert ep.result() == "SUCCESS" and ep.truth["held"] == ["box1"] == ep.attached


def test_target_pushed_sideways_blocks_the_approach_without_a_false_success() -> None:
    ep = episode({"node": "approach", "world": "push_target", "offset": [0.0, 0.03, 0.0]})
    assert ep.executed == [("MOVE_ARM_FAILED", False)] and ep.result() == "FAILED"


def test_planner_failure_at_the_preplace_tries_the_next_location() -> None:
    place = {**PICK_AND_PLACE["place"], "locations": [{"xy": [0.45, -0.25], "yaw": k * 1.5708} for k in range(4)]}
    ep = episode({"service": "motion_planner", "node": "move_to_preplace", "call": 1, "fail": True}, tree="pick_and_place",
                 goal={**PICK_AND_PLACE, "place": place})
    assert ep.place_feasible >= 2
    assert ep.place_executed[:2] == [("MOVE_ARM_FAILED", True), ("SUCCESS", True)]
    assert ep.result("place") == "SUCCESS" and ep.place_error_m is not None and ep.place_error_m < 0.02


def test_descent_aborting_leaves_the_object_reported_in_the_hand_and_so_it_is() -> None:
    ep = episode({"service": "arm", "node": "descend", "abort_at": 0.5}, tree="pick_and_place")
    assert ep.place_executed == [("PLACE_FAILED", False)] and ep.result("place") == "FAILED"
    assert ep.attached == ["box1"] == ep.truth["held"]


def test_target_dropped_on_the_way_to_the_place_is_place_failed_not_a_false_success() -> None:
    ep = episode({"node": "move_to_preplace", "world": "drop_target", "at": 0.5}, tree="pick_and_place")
    assert ep.result("pickup") == "SUCCESS"
    assert ep.place_executed == [("PLACE_FAILED", False)] and ep.result("place") == "FAILED"
    assert ep.attached == [] == ep.truth["held"]
    assert ep.reason == "the object fell out of the hand on the way to the place"


def test_every_campaign_kind_draws_a_valid_entry_and_the_plan_is_reproducible() -> None:
    from bt_manip.faults import table_of

    names = list(CAMPAIGN)
    for i in range(3 * len(names)):
        plan = episode_plan(i, 5)
        assert plan["kind"] == names[i % len(names)]
        table_of([plan["entry"]])  # loads
        again = episode_plan(i, 5)
        assert again["entry"] == plan["entry"] and again["scene"].data == plan["scene"].data


@pytest.mark.slow
def test_bench_pick_place_takes_a_fault_table(tmp_path: Path) -> None:
    from bt_manip.cli import run

    table = tmp_path / "faults.yaml"
    table.write_text("faults:\n  - {service: motion_planner, call: 1, fail: true}\n")
    out = tmp_path / "pp.json"
    assert run(["bench", "pick-place", "--scenes", "1", "--faults", str(table), "--json", str(out)]) == 0
    import json

    report = json.loads(out.read_text())
    [row] = report["rows"]
    assert report["faults"] == str(table)
    assert [f["kind"] for f in row["faults_injected"]] == ["motion_planner.fail"]
    assert row["success"], row["failure"]  # the next grasp was tried


@pytest.mark.slow
def test_bench_faults_cli_writes_the_campaign_json(tmp_path: Path) -> None:
    import json

    from bt_manip.cli import run

    out = tmp_path / "faults.json"
    assert run(["bench", "faults", "--episodes", "2", "--first", "6", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert {"episodes", "violations", "tracebacks", "hangs", "by_fault", "examples"} <= set(report)
    assert report["episodes"] == 2 and report["violations"] == report["tracebacks"] == report["hangs"] == 0
    assert set(report["by_fault"]) == {"target_vanishes", "target_drops"}
    for k in report["by_fault"].values():
        assert {"episodes", "expected", "as_expected", "violations"} <= set(k) and k["as_expected"] == 1
    assert run(["bench", "faults", "--episodes", "1", "--kinds", "nope"]) == 2


def test_step_with_a_fault_table(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    import io
    import json
    import sys

    from bt_manip.cli import run

    table = tmp_path / "faults.yaml"
    table.write_text("faults:\n  - {node: close_hand, world: remove_target}\n")
    log = tmp_path / "step.jsonl"
    monkeypatch.setattr(sys, "stdin", io.StringIO("break close_hand\ncontinue\ncontinue\nquit\n"))
    assert run(["step", str(ROOT / "trees" / "pickup.yaml"), "--scene", "tabletop", "--goal",
                str(ROOT / "config" / "goals" / "pickup_box1.yaml"), "--faults", str(table), "--log", str(log)]) == 0
    out = capsys.readouterr().out
    assert "paused before" in out and "tree finished: FAILURE" in out
    events = [e for line in log.read_text().splitlines() for e in json.loads(line).get("events", [])]
    assert [(e["kind"], e["node"]) for e in events] == [("world.remove_target", "close_hand")]
