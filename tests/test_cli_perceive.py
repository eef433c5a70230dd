"""``bt-manip perceive``: clusters, recognised models with poses and scores, unknown objects; its errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bt_manip.cli import run
from sim_world.perception import model_id_of


def test_perceive_reports_clusters_recognised_and_unknown(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sub" / "perception.json"
    assert run(["perceive", "--scene", "clutter", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    report = json.loads(out.read_text())
    assert report["scene"] == "clutter"
    assert {c["name"] for c in report["clusters"]} == {"box1", "box2", "can", "can2", "ball", "block", "duck"}
    assert all(c["points"] > 100 and c["frame"] == "panda_link0" for c in report["clusters"])
    rec = {r["name"]: r for r in report["recognised"]}
    assert set(rec) == {"can", "block"}  # the scene's known objects, recognised from their clusters
    assert rec["can"]["model_id"] == model_id_of("cylinder r=0.0300 h=0.1200")
    assert rec["block"]["model"] == "box 0.0600 0.0300 0.0500"
    # the block stands at (0.40, 0.14), yaw 0.8 (a box: modulo pi)
    assert np.allclose(rec["block"]["pose"]["position"][:2], [0.40, 0.14], atol=3e-3)
    assert abs((rec["block"]["yaw"] - 0.8 + np.pi / 2) % np.pi - np.pi / 2) < 0.03
    assert all(0.9 < r["score"] <= 1.0 and r["coverage"] > 0.9 for r in rec.values())
    unknown = {u["name"]: u for u in report["unknown"]}
    assert set(unknown) == {"box1", "box2", "can2", "ball", "duck"}
    assert all(u["reason"] for u in unknown.values())
    # round clusters (the second can, the ball) get an upright cylinder, the others their box
    assert {n: u["collision_object"]["shape"] for n, u in unknown.items()} == {
        "box1": "box", "box2": "box", "can2": "cylinder", "ball": "cylinder", "duck": "box"}
    assert "recognised block: model 662722" in text and "unknown can2:" in text and f"wrote {out}" in text


def test_perceive_without_a_database_uses_the_scenes_known_shapes(tmp_path: Path) -> None:
    out = tmp_path / "p.json"
    assert run(["perceive", "--scene", "tabletop_mixed", "--grasp-db", "none", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert [r["name"] for r in report["recognised"]] == ["can"]
    assert len(report["models_known"]) == 1


def test_perceive_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["perceive", "--scene", "nosuch"]) == 2
    assert "unknown scene 'nosuch'" in capsys.readouterr().err
    assert run(["perceive", "--scene", "tabletop", "--grasp-db", str(tmp_path / "missing.sqlite")]) == 2
    assert "missing.sqlite" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert run(["perceive", "--scene", "tabletop", "--json", str(blocker / "x.json")]) == 2
    assert "cannot write it" in capsys.readouterr().err
