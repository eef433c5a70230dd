"""The disk cache of compiled tables (the planning scene's self-collision grids): hit, miss,
corrupt, stale and disabled entries."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from bt_manip.services import disk_cache
from bt_manip.services.collision import PybulletPlanningScene


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty cache folder of this test, caching on."""
    folder = tmp_path / "cache"
    monkeypatch.setenv(disk_cache.ENV_DIR, str(folder))
    monkeypatch.delenv(disk_cache.ENV_DISABLE, raising=False)
    return folder


def entries(folder: Path, kind: str) -> list[Path]:
    return sorted(folder.glob(f"{kind}-*.npz"))


def test_cache_dir_follows_xdg(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv(disk_cache.ENV_DIR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert disk_cache.cache_dir() == tmp_path / "xdg" / "bt_manip"
    monkeypatch.setenv(disk_cache.ENV_DIR, str(tmp_path / "mine"))
    assert disk_cache.cache_dir() == tmp_path / "mine"


KEY = {"urdf": "digest", "joints": ["a", "b"], "limits": np.array([0.5, 1.5])}
TABLES = {"static": np.arange(24.0).reshape(2, 3, 4), "names": np.array(["x", "y"])}


def test_entry_miss_then_hit(cache: Path) -> None:
    assert disk_cache.load("table", KEY, ("static",)) is None
    disk_cache.store("table", KEY, TABLES)
    assert len(entries(cache, "table")) == 1
    got = disk_cache.load("table", KEY, ("static", "names"))
    assert got is not None and got.keys() == TABLES.keys()
    for name, value in TABLES.items():
        np.testing.assert_array_equal(got[name], value)


def test_corrupt_entry_is_a_logged_miss(cache: Path, caplog: pytest.LogCaptureFixture) -> None:
    disk_cache.store("table", KEY, TABLES)
    (entry,) = entries(cache, "table")
    entry.write_bytes(b"PK\x03\x04 not a zip file at all")
    with caplog.at_level(logging.WARNING, logger="bt_manip.services.disk_cache"):
        assert disk_cache.load("table", KEY) is None
    assert "unreadable" in caplog.text and "rebuilding" in caplog.text


def test_stale_and_incomplete_entries_are_logged_misses(cache: Path, caplog: pytest.LogCaptureFixture) -> None:
    disk_cache.store("table", KEY, TABLES)
    (entry,) = entries(cache, "table")
    # an entry at this key's file written for another key (a digest collision or a hand-copied file)
    other = disk_cache.store("table", {**KEY, "urdf": "elsewhere"}, TABLES)
    assert other is not None
    shutil.copy(other, entry)
    with caplog.at_level(logging.WARNING):
        assert disk_cache.load("table", KEY) is None
    assert "written for another key" in caplog.text
    caplog.clear()
    disk_cache.store("table", KEY, {"static": TABLES["static"]})
    with caplog.at_level(logging.WARNING):
        assert disk_cache.load("table", KEY, ("static", "names")) is None
    assert "lacks names" in caplog.text


def test_an_edited_urdf_or_mesh_changes_the_digest(robot, tmp_path: Path) -> None:
    copy = tmp_path / "robot" / robot.urdf_path.name
    shutil.copytree(robot.urdf_path.parent, copy.parent)
    before = disk_cache.urdf_digest(copy)
    assert before == disk_cache.urdf_digest(robot.urdf_path)
    copy.write_text(copy.read_text() + "\n<!-- edited -->\n")
    edited = disk_cache.urdf_digest(copy)
    assert edited != before
    # a collision mesh is part of the URDF's digest too
    mesh = next((copy.parent / "meshes" / "collision").glob("*.obj"))
    mesh.write_text(mesh.read_text() + "\n# edited\n")
    assert disk_cache.urdf_digest(copy) != edited


def test_disabled_cache_neither_reads_nor_writes(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(disk_cache.ENV_DISABLE, "1")
    assert disk_cache.store("table", KEY, TABLES) is None
    assert not cache.exists()
    monkeypatch.setenv(disk_cache.ENV_DISABLE, "0")
    disk_cache.store("table", KEY, TABLES)
    monkeypatch.setenv(disk_cache.ENV_DISABLE, "1")
    assert disk_cache.load("table", KEY) is None
    assert len(entries(cache, "table")) == 1


def test_unwritable_cache_folder_is_logged(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           caplog: pytest.LogCaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file where the folder should be")
    monkeypatch.setenv(disk_cache.ENV_DIR, str(blocker / "cache"))
    monkeypatch.delenv(disk_cache.ENV_DISABLE, raising=False)
    with caplog.at_level(logging.WARNING):
        assert disk_cache.store("table", KEY, TABLES) is None
    assert "cannot write the cache entry" in caplog.text


def test_self_grids_miss_then_hit(cache: Path, robot, monkeypatch: pytest.MonkeyPatch) -> None:
    built = PybulletPlanningScene(robot)
    try:
        assert len(entries(cache, "self_grids")) == 1

        def no_grids(*args: object) -> None:
            raise AssertionError("the self-collision grids were recomputed although they are cached")

        monkeypatch.setattr(PybulletPlanningScene, "_self_grids", no_grids)
        loaded = PybulletPlanningScene(robot)
        try:
            assert loaded._grids.keys() == built._grids.keys() and built._grids
            for k, g in built._grids.items():
                h = loaded._grids[k]
                assert (h.j1, h.j2) == (g.j1, g.j2)
                np.testing.assert_array_equal(h.lo, g.lo)
                np.testing.assert_array_equal(h.width, g.width)
                np.testing.assert_array_equal(h.maybe, g.maybe)
            q = np.random.default_rng(3).uniform(robot.lower, robot.upper, size=(300, robot.dof))
            assert [loaded.valid(x) for x in q] == [built.valid(x) for x in q]
        finally:
            loaded.close()
    finally:
        built.close()


def test_corrupt_grid_entry_is_rebuilt(cache: Path, robot, caplog: pytest.LogCaptureFixture) -> None:
    PybulletPlanningScene(robot).close()
    (entry,) = entries(cache, "self_grids")
    entry.write_bytes(entry.read_bytes()[:200])  # torn
    with caplog.at_level(logging.WARNING):
        scene = PybulletPlanningScene(robot)
    scene.close()
    assert "unreadable" in caplog.text
    assert disk_cache.load("self_grids", _grid_key_of(entry), ("pairs", "joints")) is not None  # whole again


def _grid_key_of(entry: Path) -> dict[str, object]:
    with np.load(entry) as npz:
        key = json.loads(str(npz["__key__"]))
    key.pop("format")
    return key
