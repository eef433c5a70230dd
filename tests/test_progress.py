"""Progress bars of long commands: an ETA on a terminal, nothing when standard error is not one."""

from __future__ import annotations

import io
import re
import sys
from pathlib import Path

import pytest

from bt_manip import cli
from bt_manip.bench.console import progress_bar

TREE = Path(__file__).resolve().parent / "fixtures" / "trees" / "valid" / "pick_and_place.yaml"


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_bar_shows_counts_and_eta_on_a_terminal() -> None:
    out = Terminal()
    with progress_bar(4, "runs", "run", out) as bar:
        for _ in range(4):
            bar.update()
    text = out.getvalue()
    assert "runs" in text and "4/4" in text
    assert re.search(r"\d\d:\d\d<\d\d:\d\d", text), text  # elapsed<remaining


def test_bar_is_quiet_when_not_a_terminal() -> None:
    out = io.StringIO()
    with progress_bar(4, "runs", "run", out) as bar:
        bar.update(4)
    assert out.getvalue() == ""


@pytest.mark.parametrize("terminal", [True, False])
def test_bench_tick_progress(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, terminal: bool) -> None:
    err = Terminal() if terminal else io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    assert cli.run(["bench", "tick", "--tree", str(TREE), "--services", "none", "--runs", "2",
                    "--json", str(tmp_path / "tick.json")]) == 0
    text = err.getvalue()
    assert ("2/2" in text and re.search(r"<\d\d:\d\d", text)) if terminal else ("run/s" not in text and "\r" not in text)


def test_grasp_db_build_progress_on_a_terminal(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    err = Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    assert cli.run(["grasp-db", "build", "--db", str(tmp_path / "g.sqlite"), "--model", "box:0.06x0.03x0.05",
                    "--samples", "10", "--seed", "1"]) == 0
    text = err.getvalue()
    assert "candidates" in text and "10/10" in text and re.search(r"<\d\d:\d\d", text)
    assert "grasps held" in text  # the step lines still show, above the bar
