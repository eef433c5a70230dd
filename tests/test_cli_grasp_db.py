"""``bt-manip grasp-db build|list|show|migrate`` end to end: a small build, its listing and drawing,
a migration, and the errors (missing, corrupt, unknown model, bad model text) without tracebacks."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest

from bt_manip.cli import run
from bt_manip.robot import load_robot
from bt_manip.services.grasp_database import MIGRATIONS, SCHEMA_VERSION, GraspDatabase

ROBOT = load_robot("panda")


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A database of one block model, built by the command (10 samples)."""
    path = tmp_path_factory.mktemp("cli_gdb") / "g.sqlite"
    assert run(["grasp-db", "build", "--db", str(path), "--model", "box:0.06x0.03x0.05", "--samples", "10",
                "--seed", "3"]) == 0
    return path


def test_build_writes_the_model_and_its_grasps(built: Path) -> None:
    with GraspDatabase.open(built) as db:
        (model,) = db.models()
        grasps = db.grasps(model.model_id, ROBOT.hand.hand_database_name)
        (build,) = db.conn.execute("SELECT arguments FROM builds").fetchall()
    assert model.key == "box 0.0600 0.0300 0.0500" and model.name == "box_60x30x50"
    assert grasps and all("clutter" in g.evaluation for g in grasps)
    assert json.loads(build[0])["models"] == ["box:0.06x0.03x0.05"] and json.loads(build[0])["samples"] == 10


def test_list_and_show_with_a_drawing(built: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert run(["grasp-db", "list", "--db", str(built)]) == 0
    out = capsys.readouterr().out
    assert f"schema version {SCHEMA_VERSION}, 1 models, hands: franka_hand" in out
    assert "box_60x30x50" in out and "cluster reps" in out
    png = tmp_path / "block.png"
    assert run(["grasp-db", "show", "box_60x30x50", "--db", str(built), "--top", "3", "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert "   1. quality" in out and "clear among neighbours" in out and f"wrote {png}" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    pictures = tmp_path / "pictures"  # a directory: the picture goes inside it, named after the model
    pictures.mkdir()
    assert run(["grasp-db", "show", "box_60x30x50", "--db", str(built), "--top", "1", "--png", str(pictures)]) == 0
    written = pictures / "box_60x30x50.png"
    assert f"wrote {written}" in capsys.readouterr().out and written.read_bytes()[:4] == b"\x89PNG"
    assert not (tmp_path / "pictures.png").exists()


def test_migrate_brings_a_version_1_file_up_to_date(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "v1.sqlite"
    conn = sqlite3.connect(path)
    for stmt in MIGRATIONS[0]:
        conn.execute(stmt)
    conn.execute("PRAGMA user_version = 1")
    conn.commit()
    conn.close()
    assert run(["grasp-db", "list", "--db", str(path)]) == 2
    assert "schema version 1" in capsys.readouterr().err
    assert run(["grasp-db", "migrate", "--db", str(path)]) == 0
    assert f"schema version {SCHEMA_VERSION}" in capsys.readouterr().out
    assert run(["grasp-db", "list", "--db", str(path)]) == 0


def test_errors_name_the_file_or_the_model_without_a_traceback(built: Path, tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "none.sqlite"
    corrupt = tmp_path / "bad.sqlite"
    corrupt.write_bytes(b"not a database at all" * 10)
    cases = [(["list", "--db", str(missing)], f"grasp database '{missing}' does not exist"),
             (["show", "block", "--db", str(corrupt)], f"grasp database '{corrupt}' is not a readable SQLite"),
             (["show", "mug", "--db", str(built)], "no model 'mug'"),
             (["build", "--db", str(tmp_path / "x.sqlite"), "--model", "cone:0.1"], "bad model 'cone:0.1'"),
             (["build", "--db", str(tmp_path / "x.sqlite"), "--model", "box:0.05x0.05x0.05", "--samples", "0"],
              "--samples must be at least 1")]
    for argv, message in cases:
        capsys.readouterr()
        assert run(["grasp-db", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, (argv, err)
    assert not missing.exists() and not (tmp_path / "x.sqlite").exists()
