"""MoveArmTo against stub services: what it asks the motion planner."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from bt_manip.behaviours.motion import MoveArmTo
from bt_manip.language.node import Bindings
from bt_manip.robot import load_robot
from bt_manip.services.base import PlanCode, PlanResult
from bt_manip.services.contexts import StageRules
from bt_manip.services.recorder import Recorder

ROBOT = load_robot("panda")


class RecordingPlanner:
    def __init__(self) -> None:
        self.starts: list[np.ndarray] = []

    def plan(self, start: Any, goals: Any, ctx: Any = None, time_budget: float = 1.0, seed: int | None = None) -> PlanResult:
        self.starts.append(np.asarray(start, dtype=float).copy())
        return PlanResult(PlanCode.PLANNING_FAILED, "stub", np.zeros((0, ROBOT.dof)))


def planned_start(measured: np.ndarray) -> np.ndarray:
    planner = RecordingPlanner()
    services = SimpleNamespace(robot=ROBOT, motion_planner=planner, rec=Recorder(), collision_rules=StageRules(ROBOT),
                               arm=SimpleNamespace(joint_positions=lambda: measured))
    node = MoveArmTo("move", Bindings.of(joints=list(ROBOT.home)), services)  # type: ignore[arg-type]
    path, why = node.plan_path(services)  # type: ignore[arg-type]
    assert path is None and "stub" in why
    return planner.starts[0]


def test_a_measured_start_just_beyond_a_limit_is_planned_from_the_limit() -> None:
    measured = np.array(ROBOT.home, dtype=float)
    measured[6] = ROBOT.upper[6] + 3e-4   # the wrist tracking at its limit overshoots it a little
    measured[3] = ROBOT.lower[3] - 1e-3
    start = planned_start(measured)
    assert start[6] == ROBOT.upper[6] and start[3] == ROBOT.lower[3]
    assert np.array_equal(start[[0, 1, 2, 4, 5]], measured[[0, 1, 2, 4, 5]])


def test_a_start_far_beyond_a_limit_is_left_for_the_planner_to_refuse() -> None:
    measured = np.array(ROBOT.home, dtype=float)
    measured[6] = ROBOT.upper[6] + 0.2
    assert planned_start(measured)[6] == measured[6]
