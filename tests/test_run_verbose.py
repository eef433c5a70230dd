"""``bt-manip run -v``: a line as each task-level node finishes, in tick order."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from bt_manip.cli import run

ROOT = Path(__file__).resolve().parent.parent


def test_run_verbose_prints_each_finished_task_node(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["run", "pickup", "--scene", "tabletop", "--goal", str(ROOT / "config" / "goals" / "pickup_box1.yaml"),
                "-v"]) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("tick ")]
    names = [re.search(r"/(\w+) \((\w+)\) (SUCCESS|FAILURE)", ln).groups() for ln in lines]
    done = [n for n, _, _ in names]
    for name in ("PlanGrasps", "TestGrasps", "move_to_pregrasp", "approach", "close_hand", "lift", "MakePickupResult"):
        assert name in done, (name, lines)
    assert done.index("approach") < done.index("lift") < done.index("MakePickupResult")
    ticks = [int(ln.split()[1]) for ln in lines]
    assert ticks == sorted(ticks)
    assert not any(t in ("Sequence", "Selector", "Inverter") for _, t, _ in names)  # generic nodes stay quiet
    assert "TestGrasps (TestGrasps) SUCCESS -- " in out  # with the feedback message
    assert out.rstrip().splitlines()[-2].startswith("status: SUCCESS")


def test_run_without_verbose_prints_only_the_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["run", "pickup", "--scene", "tabletop", "--goal", str(ROOT / "config" / "goals" / "pickup_box1.yaml"),
                "--max-ticks", "3"]) == 1
    assert not [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("tick ")]
