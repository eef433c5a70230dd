"""Shared fixtures of the simulation tests: the robot model and worlds of the fixture scenes."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from bt_manip.robot import RobotModel
from sim_world.scene import load_scene
from sim_world.world import SimWorld

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures" / "scenes"


@pytest.fixture(scope="session")
def panda(robot: RobotModel) -> RobotModel:
    """The suite's robot model (``tests/conftest.py``), by this folder's name."""
    return robot


@pytest.fixture(scope="module")
def good_world(panda: RobotModel) -> Iterator[SimWorld]:
    with SimWorld(load_scene(FIXTURES / "good.yaml"), panda, seed=0) as world:
        yield world


@pytest.fixture()
def tabletop_world(panda: RobotModel) -> Iterator[SimWorld]:
    with SimWorld(load_scene("tabletop"), panda, seed=0) as world:
        yield world
