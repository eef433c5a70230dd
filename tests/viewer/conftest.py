"""A real recorded run for the viewer tests: the shipped pickup in the tabletop scene, logged."""

from __future__ import annotations

from pathlib import Path

import pytest

from bt_manip.cli import run

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def pickup_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log = tmp_path_factory.mktemp("viewer") / "pickup.jsonl"
    assert run(["run", "pickup", "--scene", "tabletop", "--goal", str(ROOT / "config" / "goals" / "pickup_box1.yaml"),
                "--log", str(log)]) == 0
    return log
