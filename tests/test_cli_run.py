"""``bt-manip run``: exit status 0 / 1 / 2, the result JSON, located goal errors without tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bt_manip.cli import run

ROOT = Path(__file__).resolve().parent.parent
GOAL = ROOT / "config" / "goals" / "pickup_box1.yaml"


def test_run_pickup_succeeds_and_writes_the_result(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    assert run(["run", "pickup", "--scene", "tabletop", "--goal", str(GOAL), "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["status"] == "SUCCESS"
    assert {"ticks", "sim_time_s", "wall_time_s", "planning_time_s", "pickup", "objects"} <= set(result)
    pick = result["pickup"]
    assert pick["manipulation_result"] == "SUCCESS"
    assert pick["attempted_grasp_results"][-1] == {"result_code": "SUCCESS", "continuation_possible": True,
                                                   "reason": None}
    assert len(pick["attempted_grasps"]) == len(pick["attempted_grasp_results"])
    assert result["objects"]["box1"]["position"][2] > 0.1
    assert "pickup: SUCCESS" in capsys.readouterr().out


def test_run_failure_exits_1_and_still_writes(tmp_path: Path) -> None:
    goal = tmp_path / "goal.yaml"
    goal.write_text("pickup:\n  target: far_box\n")
    out = tmp_path / "r.json"
    scene = ROOT / "tests" / "fixtures" / "scenes" / "pickup" / "unreachable.yaml"
    assert run(["run", "pickup", "--scene", str(scene), "--goal", str(goal), "--json", str(out)]) == 1
    assert json.loads(out.read_text())["pickup"]["manipulation_result"] == "UNFEASIBLE"


@pytest.mark.parametrize("text, message", [
    ("pickup:\n  target: boxx\n", "goal.yaml:2:3: pickup.target: scene 'tabletop' has no object 'boxx' (did you mean 'box1'?)"),
    ("pickup:\n  target: box1\n  lift: {direction: up}\n", "goal.yaml:3:10: pickup.lift.direction: expected a list of 3"),
    ("pickup:\n  target: box1\n  colour: red\n", "goal.yaml:3:3: pickup.colour: unknown key 'colour'"),
])
def test_bad_goal_exits_2_with_file_line_and_key(tmp_path: Path, text: str, message: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    goal = tmp_path / "goal.yaml"
    goal.write_text(text)
    assert run(["run", "pickup", "--scene", "tabletop", "--goal", str(goal)]) == 2
    err = capsys.readouterr().err
    assert f"{goal}:" in err and message.split("goal.yaml:", 1)[1] in err, err
    assert "Traceback" not in err


def test_invalid_tree_is_refused_before_the_world_opens(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tree = tmp_path / "t.yaml"
    tree.write_text("root:\n  Sequence:\n    children:\n      - MoveToo: {}\n")
    assert run(["run", str(tree), "--scene", "tabletop", "--goal", str(GOAL)]) == 2
    err = capsys.readouterr().err
    assert f"{tree}:4:9: root.children[0]: unknown node type 'MoveToo'" in err


def test_console_script_output_is_clean(tmp_path: Path) -> None:
    """No native chatter (pybullet's banner, OMPL, nanobind leak reports) in what a user sees."""
    proc = subprocess.run([sys.executable, "-m", "bt_manip", "run", "pickup", "--scene", "tabletop",
                           "--goal", str(GOAL)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
    assert lines[0].startswith("status: SUCCESS") and lines[1].startswith("pickup: SUCCESS"), lines
    assert len(lines) == 2, lines
