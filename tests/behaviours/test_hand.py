"""SetHandPosture and CheckGrasp against a scripted hand; a node run without services fails with code ERROR."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from py_trees.common import Status

from bt_manip.behaviours.hand import CheckGrasp, SetHandPosture
from bt_manip.executive import Executive
from bt_manip.language.loader import loads_tree
from bt_manip.language.node import Bindings
from bt_manip.robot import load_robot
from bt_manip.services.base import ExecStatus, HandPosture

ROBOT = load_robot("panda")
ROOT = Path(__file__).resolve().parents[2]


class ScriptedHand:
    """A hand whose status() answers come from a script (then the last answer again)."""

    def __init__(self, statuses: list[tuple[ExecStatus, str]], occupied: bool = False,
                 fingers: tuple[float, ...] = (0.02, 0.02)) -> None:
        self.statuses = list(statuses)
        self.occupied = occupied
        self.fingers = fingers
        self.commands: list[tuple[HandPosture, float]] = []

    def set_posture(self, posture: HandPosture, max_effort: float) -> None:
        self.commands.append((posture, max_effort))

    def status(self) -> tuple[ExecStatus, str]:
        return self.statuses.pop(0) if len(self.statuses) > 1 else self.statuses[0]

    def is_occupied(self) -> bool:
        return self.occupied

    def finger_positions(self) -> tuple[float, ...]:
        return self.fingers


def services(hand: ScriptedHand) -> Any:
    return SimpleNamespace(robot=ROBOT, hand=hand)


def run(node: Any, ticks: int = 10) -> list[Status]:
    """Tick ``node`` as a tree would until it ends (at most ``ticks`` times); the statuses seen."""
    seen = []
    for _ in range(ticks):
        node.tick_once()
        seen.append(node.status)
        if node.status is not Status.RUNNING:
            break
    return seen


@pytest.mark.parametrize(("asked", "sent"), [(0.0, ROBOT.gripper.max_effort), (5.0, 5.0),
                                             (1e6, ROBOT.gripper.max_effort)])
def test_set_hand_posture_runs_until_the_hand_is_done_with_the_effort_capped(asked: float, sent: float) -> None:
    hand = ScriptedHand([(ExecStatus.RUNNING, ""), (ExecStatus.RUNNING, ""), (ExecStatus.SUCCEEDED, "")])
    node = SetHandPosture("close", Bindings.of(posture="GRASP", max_effort=asked), services(hand))
    assert run(node) == [Status.RUNNING, Status.RUNNING, Status.SUCCESS]
    assert hand.commands == [(HandPosture.GRASP, sent)]  # commanded once, on entry
    assert node.feedback_message == f"GRASP (max effort {sent:.0f} N)"


def test_set_hand_posture_reports_the_hands_failure_with_its_code() -> None:
    hand = ScriptedHand([(ExecStatus.FAILED, "finger stalled")])
    node = SetHandPosture("open", Bindings.of(posture="PRE_GRASP", failure_code="GRASP_FAILED"), services(hand))
    assert run(node) == [Status.FAILURE]
    assert hand.commands == [(HandPosture.PRE_GRASP, ROBOT.gripper.max_effort)]
    assert node.feedback_message == "hand failed: finger stalled" and node.failure_code == "GRASP_FAILED"


def test_check_grasp_succeeds_when_holding_and_fails_when_empty() -> None:
    held = CheckGrasp("check", Bindings.of(), services(ScriptedHand([(ExecStatus.IDLE, "")], occupied=True)))
    assert run(held) == [Status.SUCCESS] and held.feedback_message == "holding (fingers at 0.020, 0.020 m)"
    empty = CheckGrasp("check", Bindings.of(failure_code="LIFT_FAILED"),
                       services(ScriptedHand([(ExecStatus.IDLE, "")], fingers=(0.0, 0.0))))
    assert run(empty) == [Status.FAILURE] and empty.failure_code == "LIFT_FAILED"
    assert empty.feedback_message == "the hand is empty (fingers at 0.000, 0.000 m)"


NO_SERVICES = """
root:
  Sequence:
    children:
      - CheckGrasp: {name: check}
"""


def test_a_domain_node_without_services_fails_with_code_error_naming_what_is_missing() -> None:
    with Executive(loads_tree(NO_SERVICES, "t.yaml")) as ex:
        assert ex.run() is Status.FAILURE
        f = ex.failure()
    assert f is not None and f.code == "ERROR" and f.node == "check"
    assert "ServiceError: check: CheckGrasp needs the robot's services" in f.message


def test_the_missing_services_check_holds_under_python_O() -> None:
    """The check is not an assert (``python -O`` strips those)."""
    code = ("from bt_manip.executive import Executive; from bt_manip.language.loader import loads_tree; "
            f"ex = Executive(loads_tree({NO_SERVICES!r}, 't.yaml')); ex.run(); f = ex.failure(); "
            "print(f.code, f.message)")
    out = subprocess.run([sys.executable, "-O", "-c", code], capture_output=True, text=True, check=True,
                         cwd=ROOT, timeout=120)
    assert out.stdout.startswith("ERROR ServiceError: check: CheckGrasp needs the robot's services"), out.stderr
