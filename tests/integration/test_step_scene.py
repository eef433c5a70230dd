"""``bt-manip step`` on the pickup tree in a scene: a breakpoint before the hand closes, the blackboard."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_step_pickup_in_a_scene_stops_before_the_grasp_closes() -> None:
    commands = "break close_hand\ncontinue\nbb current_grasp\nbb total_grasps\ncontinue\nquit\n"
    proc = subprocess.run([sys.executable, "-m", "bt_manip", "step", str(ROOT / "trees" / "pickup.yaml"),
                           "--scene", "tabletop", "--goal", str(ROOT / "config" / "goals" / "pickup_box1.yaml")],
                          input=commands, text=True, capture_output=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "paused before 'pickup/pickup_main/plan_and_try/execute_unless_testing/try_grasps/grasp_attempt/" \
           "execute_grasp/execute_grasp/grasp/open_loop_grasp/close_hand'" in out
    assert "--> approach (InterpolatedMove) [✓]" in out and "--> close_hand (SetHandPosture) [-]" in out
    assert "current_grasp = 1" in out
    assert "tree finished: SUCCESS" in out
