"""The tick benchmark with recorded services: a real run is recorded, then replayed from copies of
its tape (every recorded answer must survive the copy, e.g. Cartesian results and their poses)."""

from __future__ import annotations

import json
from pathlib import Path

from bt_manip import cli


def test_bench_tick_replays_a_recorded_pick_and_place(tmp_path: Path) -> None:
    out = tmp_path / "tick.json"
    assert cli.run(["bench", "tick", "--runs", "1", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures["services"] == "recorded" and figures["status"] == "SUCCESS"
    assert figures["recorded_calls"] > 100 and figures["ticks"] > 100 and figures["runs"] == 1
    assert set(figures["variants"]) == {"py_trees", "py_trees_root", "executive", "executive_log"}
