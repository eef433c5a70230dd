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


def test_demo_writes_perception_json_and_scene_png(tmp_path: Path) -> None:
    summary = run_demo(tmp_path / "out", scene="tabletop_mixed", seed=0)
    data = json.loads((tmp_path / "out" / "perception.json").read_text())
    assert data["scene"] == "tabletop_mixed" and data["support_surface"] == "table"
    names = {o["collision_name"] for o in data["objects"]}
    assert names == {"box1", "can", "ball", "duck"}
    for o in data["objects"]:
        assert o["point_count"] > 100 and len(o["centroid"]) == 3
        assert o["collision_object"]["name"] == o["collision_name"]
    can = next(o for o in data["objects"] if o["collision_name"] == "can")
    assert can["models"] and can["collision_object"]["shape"] == "cylinder"
    assert {"open_session_s", "perceive_s", "render_s"} <= set(data["timing"])
    assert png_size(tmp_path / "out" / "scene.png") == (640, 480)
    assert summary["files"]["image"].endswith("scene.png")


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
    assert not (tmp_path / "perception.json").exists()


def test_console_exit_status_for_a_bad_scene(tmp_path: Path) -> None:
    bad = FIXTURES / "wrong_types.yaml"
    proc = subprocess.run([sys.executable, "-m", "bt_manip", "demo", "--scene", str(bad), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "wrong_types.yaml:1:48: table.top_z: expected a number, got a string" in proc.stderr
    assert proc.stderr.count("wrong_types.yaml:") == 4  # every problem
    assert "Traceback" not in proc.stderr
