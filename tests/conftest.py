"""Suite-wide settings: the disk cache of compiled tables lives in a folder of this test session, and
every test's worlds plan deterministically (motion plans bounded by checked states, not by time, so
that a loaded machine gives the same answers as a quiet one); and the fixtures many modules share:
the panda robot model (``robot``) and its kinematics (``kin``), built once per session (neither
changes after construction)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest

from bt_manip.robot import RobotModel, load_robot

if TYPE_CHECKING:
    from bt_manip.services.kinematics import TorchKinematics

#: Checked states per motion plan in tests (about a second's worth on a quiet machine, the trees'
#: default time budget).
PLANNER_CHECK_BUDGET = 100_000


@pytest.fixture(scope="session", autouse=True)
def _session_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """The suite neither reads nor fills the user's cache (``BT_MANIP_CACHE_DIR``, inherited by subprocesses)."""
    old = os.environ.get("BT_MANIP_CACHE_DIR")
    os.environ["BT_MANIP_CACHE_DIR"] = str(tmp_path_factory.mktemp("bt_manip_cache"))
    yield
    if old is None:
        os.environ.pop("BT_MANIP_CACHE_DIR", None)
    else:
        os.environ["BT_MANIP_CACHE_DIR"] = old


@pytest.fixture(scope="session", autouse=True)
def _deterministic_planning() -> Iterator[None]:
    """In this process and in the command-line processes tests start (they inherit the variable)."""
    from sim_world import backend

    old = os.environ.get(backend.CHECK_BUDGET_ENV)
    os.environ[backend.CHECK_BUDGET_ENV] = str(PLANNER_CHECK_BUDGET)
    yield
    if old is None:
        os.environ.pop(backend.CHECK_BUDGET_ENV, None)
    else:
        os.environ[backend.CHECK_BUDGET_ENV] = old


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    """The panda robot model."""
    return load_robot("panda")


@pytest.fixture(scope="session")
def kin(robot: RobotModel) -> TorchKinematics:
    """The panda's kinematics (pytorch-kinematics)."""
    from bt_manip.services.kinematics import TorchKinematics

    return TorchKinematics(robot)
