"""The planning scene of the panda, fresh per test."""

from __future__ import annotations

import pytest

from bt_manip.services.collision import PybulletPlanningScene


@pytest.fixture
def scene(robot):
    s = PybulletPlanningScene(robot)
    yield s
    s.close()
