"""Helpers for end-to-end runs in the simulated world."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bt_manip.api import TaskOutcome, open_task

SCENES = Path(__file__).resolve().parent.parent / "fixtures" / "scenes" / "pickup"
LIFT = {"direction": [0, 0, 1], "desired_distance": 0.10, "min_distance": 0.05}


@dataclass
class Run:
    """A finished run: its outcome, the first ground-truth poses, the arm and fingers at the end."""

    outcome: TaskOutcome
    start_poses: dict[str, Any]
    arm_q: np.ndarray
    fingers: tuple[float, ...]
    home: np.ndarray
    blackboard: dict[str, Any]

    def moved(self, name: str) -> float:
        """How far (m) an object moved from where it started."""
        return float(np.linalg.norm(np.subtract(self.outcome.objects[name].position,
                                                self.start_poses[name].position)))


def run_task(tree: str, scene: str | Path, goal: dict[str, Any], seed: int = 0) -> Run:
    """Run ``tree`` to the end in ``scene`` with a goal given as plain data."""
    with open_task(tree, scene, goal, seed=seed) as task:
        start = task.session.object_poses()
        out = task.run()
        s = task.session.services
        return Run(out, start, np.asarray(s.arm.joint_positions()), tuple(s.hand.finger_positions()),
                   s.robot.home, dict(task.executive.blackboard.items()))


@pytest.fixture
def scenes() -> Path:
    return SCENES
