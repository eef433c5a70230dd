"""``bt-manip demo``: the files it writes, and bad scene files through the CLI (exit 2, located, no traceback)."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from bt_manip.cli import run
from bt_manip.commands.demo import run_demo, write_png

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures" / "scenes"


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    w, h = struct.unpack(">II", data[16:24])
    return w, h


def test_demo_picks_and_places_and_writes_its_files(tmp_path: Path) -> None:
    summary = run_demo(tmp_path / "out", seed=0)
    out = tmp_path / "out"
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "SUCCESS", result
    assert result["pickup"]["manipulation_result"] == "SUCCESS"
    assert result["place"]["manipulation_result"] == "SUCCESS"
    placed = result["place"]["place_location"]["position"]
    final = result["objects"]["box1"]["position"]
    assert abs(final[0] - placed[0]) < 0.02 and abs(final[1] - placed[1]) < 0.02
    assert result["executed_motion_s"] > 0 and result["planning_ms_by_stage"]["motion_plan"] > 0
    data = json.loads((out / "perception.json").read_text())
    assert data["scene"] == "tabletop" and data["support_surface"] == "table"
    assert [o["collision_name"] for o in data["objects"]] == ["box1"]
    assert data["objects"][0]["point_count"] > 100
    for name in ("before.png", "after.png"):
        assert png_size(out / name) == (640, 480)
    assert png_size(out / "trajectories.png")[0] > 500
    assert summary["files"]["trajectories.png"].endswith("trajectories.png")


def test_write_png_round_trips_through_matplotlib(tmp_path: Path) -> None:
    import numpy as np

    img = (np.arange(4 * 5 * 3).reshape(4, 5, 3) * 3).astype(np.uint8)
    write_png(tmp_path / "x.png", img)
    from matplotlib import image as mpimg

    back = mpimg.imread(tmp_path / "x.png")
    assert back.shape[:2] == (4, 5)
    assert np.allclose(back[:, :, :3] * 255, img, atol=0.51)


def test_demo_with_a_bad_scene_exits_2_with_the_located_message(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    bad = FIXTURES / "bad_shape.yaml"
    assert run(["demo", "--scene", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:3:18: objects[0].shape: unknown value 'cube'" in err
    assert "Traceback" not in err
    assert not (tmp_path / "result.json").exists()


def test_console_exit_status_for_a_bad_scene(tmp_path: Path) -> None:
    bad = FIXTURES / "wrong_types.yaml"
    proc = subprocess.run([sys.executable, "-m", "bt_manip", "demo", "--scene", str(bad), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "wrong_types.yaml:1:48: table.top_z: expected a number, got a string" in proc.stderr
    assert proc.stderr.count("wrong_types.yaml:") == 4  # every problem
    assert "Traceback" not in proc.stderr
